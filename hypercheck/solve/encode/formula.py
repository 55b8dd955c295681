"""Stage 2: the body of each instance as indicator logic, down to blocks of atom rows.

A subformula is requested at a set of (time, indicator) pairs; conjunctions and
``G`` pass their indicator on (no variable), disjunctions and ``F`` choose with
binaries (n - 1 of them for n alternatives, the last indicator can stay
continuous; by default exactly one is chosen, see :class:`.Formulation`), and a
(subformula, time) requested under several indicators is encoded once under a
continuous indicator that dominates them all.  What comes
out is a list of :class:`RowBlock`: linear rows over the state columns that
must reach the margin where their indicator is 1 (margins are the next stage),
and of :class:`HullBlock`: a disjunction of polytopes in the convex-hull form
(``F`` of a predicate by default; the shapes are chosen by :class:`.Formulation`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, cast

import numpy as np

from ... import core as C
from ...core.expr import Piecewise, derivative, evaluate, linear_form, piecewise_form, variables
from ...core.normal import nnf, simplify
from ...core.walk import children
from ...errors import EncodingError, Span
from ..problem import Decision, Instance
from .context import INF_BOUND, ONE, Context, NeedsLinearisation, Reference
from .dynamics import StateVars


@dataclass(frozen=True)
class RowBlock:
    """Rows ``sum vals * x[cols] + const >= margin`` where ``ind`` is 1, with their range over the bounds."""

    cols: np.ndarray  # (n, k) variable indices, -1 unused
    vals: np.ndarray  # (n, k)
    const: np.ndarray  # (n,)
    lo: np.ndarray  # (n,) lower bound of the row's value over the variable bounds
    hi: np.ndarray  # (n,)
    ind: np.ndarray  # (n,) indicator, ONE for must-hold
    equal: bool  # an equality row (its own margin in split mode)
    strict: bool = False  # the row must be > 0 (not >= 0) in the Boolean semantics


@dataclass(frozen=True)
class HullBlock:
    """A disjunction of polytopes in the convex-hull (disaggregated) form, over ``n`` requests.

    A member is a conjunction of affine rows over state columns (one step or several: a
    member of ``F[a, b] (p in A)`` is ``p in A`` at one step, of ``F (G[0, 5] p in A)`` six
    steps).  Each member ``i`` gets a copy ``xs`` of every state column ``x_v`` it uses, with
    ``x_v - sum_(i uses v) xs_iv`` within ``(1 - sum_(i uses v) lam_i)`` times the bounds of
    ``x_v``, each copy within ``lam_i`` times them, and ``sum_i lam_i = ind`` (these rows are
    added by the formula stage).  The margin stage splits the margin the same way (``r_i``
    within ``lam_i`` times its range, ``sum_i r_i`` = the margin where ``ind`` is 1) and adds
    every member row as ``vals . xs_i + const * lam_i >= r_i``.  Where ``lam_j = 1`` the other
    members' copies and margins are 0, so member ``j``'s rows read ``vals . x + const >= m``:
    exact, with no big-M, and the LP relaxation is the convex hull of the union.
    """

    ind: np.ndarray  # (n,) indicator of the disjunction, ONE for must-hold
    lam: np.ndarray  # (n, k) member indicators
    xs: np.ndarray  # (n, C) the copies of the state columns, one per (member, column it uses)
    member: np.ndarray  # (R,) the member of each row
    copy: np.ndarray  # (R, W) the copies each row reads (indices into xs's columns, -1 unused)
    vals: np.ndarray  # (R, W) and their coefficients
    const: np.ndarray  # (R,)
    strict: np.ndarray  # (R,) bool: the row must be > 0 in the Boolean semantics
    lo: np.ndarray  # (n, R) each row's range over the bounds of x at each request
    hi: np.ndarray  # (n, R)
    equal: bool = False  # never an equality (they have a margin of their own in split mode)


MAX_MEMBERS = 256  # a disjunction that flattens to more members is encoded by big-M rows


def _flatten(node: C.Formula, limit: int = MAX_MEMBERS):
    """``node`` as a disjunction of conjunctions of (atom, step offset), or None when it is not one (or too large).

    Atoms, ``|``, ``F`` flatten by union; ``&`` and ``G`` by product, ``G`` only over a
    single conjunction (a product over a window of disjunctions grows exponentially).
    """
    match node:
        case C.Atom():
            return [((node, 0),)]
        case C.Or(args) | C.And(args):
            parts = [_flatten(a, limit) for a in args]
            if any(p is None for p in parts):
                return None
            if isinstance(node, C.Or):
                out = [m for p in parts for m in p]
            else:
                out = [()]
                for p in parts:
                    if len(out) * len(p) > limit:
                        return None
                    out = [m + q for m in out for q in p]
            return out if len(out) <= limit else None
        case C.Eventually(lo, hi, a) | C.Always(lo, hi, a):
            p = _flatten(a, limit)
            if p is None:
                return None
            shifted = [[tuple((at, dt + k) for at, dt in m) for m in p] for k in range(lo, hi + 1)]
            if isinstance(node, C.Eventually):
                out = [m for q in shifted for m in q]
                return out if len(out) <= limit else None
            if len(p) != 1:
                return None
            return [tuple(x for q in shifted for x in q[0])]
        case _:
            return None


def _row_key(row: C.Expr):
    """A canonical key of an affine row (None when it is not affine)."""
    lf = linear_form(row)
    if lf is None:
        return None
    coefs, c0 = lf
    return tuple(sorted(((v.kind, v.index, v.trace), c) for v, c in coefs.items() if c != 0.0)), c0


def _negated_key(key):
    return tuple((v, -c) for v, c in key[0]), -key[1]


def _complements(order: list[C.Formula]) -> list[tuple[C.Formula, C.Formula]]:
    """Pairs (atom, node) of the DAG where the node is the atom's complement (its negation normal form)."""
    as_disjuncts: dict[frozenset, C.Formula] = {}
    for node in order:
        parts = node.args if isinstance(node, C.Or) else (node,)
        if not all(isinstance(p, C.Atom) and len(p.rows) == 1 for p in parts):
            continue
        atoms = cast("tuple[C.Atom, ...]", parts)  # just checked: every part is a one-row atom
        keys = [(_row_key(p.rows[0]), p.strict) for p in atoms]
        if all(k[0] is not None for k in keys):
            as_disjuncts.setdefault(frozenset(keys), node)
    pairs: list[tuple[C.Formula, C.Formula]]
    done: set[frozenset[int]]
    pairs, done = [], set()
    for node in order:
        if not isinstance(node, C.Atom):
            continue
        keys = [_row_key(r) for r in node.rows]
        if any(k is None for k in keys):
            continue
        other = as_disjuncts.get(frozenset((_negated_key(k), not node.strict) for k in keys))
        if other is not None and other is not node and frozenset((id(node), id(other))) not in done:
            done.add(frozenset((id(node), id(other))))
            pairs.append((node, other))
    return pairs


def _topological(root: C.Formula) -> list[C.Formula]:
    """Distinct subformulas (by value: equal subformulas are encoded once), every node before its children."""
    order: list[C.Formula] = []
    state: dict[C.Formula, int] = {}
    stack = [(root, False)]
    while stack:
        node, done = stack.pop()
        if done:
            state[node] = 2
            order.append(node)
            continue
        if node in state:
            continue
        state[node] = 1
        stack.append((node, True))
        for ch in children(node):
            if ch not in state:
                stack.append((ch, False))
    order.reverse()
    return order


class _Memo:
    """A bounded first-in-first-out memo of the encoder: at most ``entries`` entries and ``budget`` bytes.

    ``put`` is told what an entry holds (its key's bytes and its arrays); an entry of more than
    a sixteenth of the budget is not kept, so a long horizon costs recomputation, not memory.
    """

    def __init__(self, entries: int, budget: int = 32 << 20):
        self._items: dict = {}
        self._sizes: dict = {}
        self.entries, self.budget, self.nbytes = entries, budget, 0

    def get(self, key):
        return self._items.get(key)

    def put(self, key, value, nbytes: int = 0) -> None:
        if key in self._items:  # an entry replaced (an identity key whose object is gone)
            del self._items[key]
            self.nbytes -= self._sizes.pop(key)
        if nbytes > self.budget // 16:
            return
        while self._items and (len(self._items) >= self.entries or self.nbytes + nbytes > self.budget):
            oldest = next(iter(self._items))
            del self._items[oldest]
            self.nbytes -= self._sizes.pop(oldest)
        self._items[key] = value
        self._sizes[key] = nbytes
        self.nbytes += nbytes

    def values(self):
        return self._items.values()

    def clear(self) -> None:
        self._items.clear()
        self._sizes.clear()
        self.nbytes = 0

    def __len__(self) -> int:
        return len(self._items)


_PREPARED = _Memo(64)


def _prepared(body: C.Formula) -> tuple[C.Formula, list[C.Formula]]:
    """The negation normal form of ``body`` and its distinct subformulas in order, computed once per body object.

    A linearised solve encodes the same body 17-40 times; only the reference changes.
    Keyed by identity (the entry holds the body, so its id is not reused while cached):
    equal bodies with different labels keep their own atoms' labels for messages.
    """
    hit = _PREPARED.get(id(body))
    if hit is not None and hit[0] is body:
        return hit[1], hit[2]
    root = simplify(nnf(simplify(body)))
    order = _topological(root)
    _PREPARED.put(id(body), (body, root, order))
    return root, order


def add_formula(ctx: Context, body: C.Formula, instances, states: StateVars,
                reference: Reference | None, cuts: bool = False) -> list[RowBlock | HullBlock]:
    """The row blocks of every instance of ``body`` (indicator variables and choice rows added to the model).

    ``cuts``: an atom and its complement (``p in R`` and ``p not in R``, ``x >= c`` and
    ``x < c``) requested at the same step of the same instance cannot both hold; their
    indicators get ``ind_a + ind_b <= 1``.  Every plan keeps an assignment of indicators
    in which an indicator is 1 only where its subformula holds, so the cut removes no
    plan; it removes relaxed solutions that sit on an atom's boundary and claim both.
    """
    enc = _FormulaEncoder(ctx, states, reference, cuts)
    root, order = _prepared(body)
    for i, inst in enumerate(instances):
        with ctx.builder.section(("instance", i)):
            enc.instance(root, order, inst)
    return enc.blocks


def add_subformula(ctx: Context, f: C.Formula, inst: Instance, states: StateVars,
                   reference: Reference | None) -> list[RowBlock | HullBlock]:
    """The row blocks of ``f`` at time 0 of one instance, its root under the must-hold indicator.

    For an objective's ``robustness(f)``: the blocks get a margin of their own
    (:func:`.margins.add_free_margin`), free in sign, so ``f`` need not hold; the indicator
    logic is the body's, and every assignment it allows has ``margin <= rho(f)``.
    """
    enc = _FormulaEncoder(ctx, states, reference)
    root, order = _prepared(f)
    enc.instance(root, order, inst)
    return enc.blocks


_SHAPES = _Memo(4096)


def _hull_shape(node: C.Formula, form, inst: Instance):
    """The structure of ``node``'s hull form for the trace sources of ``inst``, or None (big-M); cached.

    Everything that does not depend on the requested steps or the state bounds: the members,
    the state columns they read (decision, state, step offset), the copies and the rows over
    them. A linearised solve encodes the same body 17-40 times, so this is computed once per
    node, formulation and pattern of sources (which positions are decision traces, and which),
    keyed by the node's identity (the entry holds the node, so its id is not reused while cached).
    The arrays are read-only: every encoding shares them.
    """
    sources = tuple(s.index if isinstance(s, Decision) else None for s in inst.sources)
    key = (id(node), form, sources)
    hit = _SHAPES.get(key)
    if hit is not None and hit[0] is node:
        return hit[1]
    out = _hull_shape_of(node, form, sources)
    _SHAPES.put(key, (node, out))
    return out


def _hull_shape_of(node: C.Formula, form, sources: tuple):
    members = _flatten(node)
    if members is None or len(members) < 2:
        return None
    if isinstance(node, C.Eventually):
        # Members over one step only (F of a predicate or of a union): measured, F of a G
        # window (members of many steps) gave HiGHS a larger LP for no fewer nodes.
        shape = form.eventually if all(len({dt for _, dt in m}) == 1 for m in members) else "free"
    elif all(len(m) == 1 and len(m[0][0].rows) == 1 for m in members):
        shape = form.faces
    else:
        shape = form.unions
    if shape != "hull":
        return None
    keys: dict[tuple[int, int, int], int] = {}  # (decision, state, step offset) -> column of x
    copies: dict[tuple[int, int], int] = {}  # (member, column of x) -> copy
    rows = []  # (member, {copy: coef}, const, strict)
    for j, m in enumerate(members):
        for atom, dt in m:
            if atom.kind is C.AtomKind.EQUAL:
                return None
            for row in atom.rows:
                lf = linear_form(row)
                if lf is None:
                    return None
                coefs, c0 = lf
                terms: dict[int, float] = {}
                for v, c in coefs.items():
                    if c == 0.0:
                        continue
                    assert v.trace is not None  # a formula's variables name their trace
                    d = sources[v.trace]
                    if d is None:  # a fixed trace
                        return None
                    col = keys.setdefault((d, v.index, dt), len(keys))
                    cp = copies.setdefault((j, col), len(copies))
                    terms[cp] = terms.get(cp, 0.0) + c
                rows.append((j, terms, c0, atom.strict))
    if not keys:
        return None
    k = len(members)
    order = np.array(sorted(keys, key=keys.__getitem__), dtype=np.int64).reshape(-1, 3)  # (decision, state, offset)
    W = max(1, max(len(r[1]) for r in rows))
    copy = np.full((len(rows), W), -1, dtype=np.int64)
    vals = np.zeros((len(rows), W))
    for r, (_, terms, _, _) in enumerate(rows):
        copy[r, :len(terms)] = list(terms)
        vals[r, :len(terms)] = list(terms.values())
    cp_order = sorted(copies, key=copies.__getitem__)
    cp_member = np.array([c[0] for c in cp_order], dtype=np.int64)
    cp_col = np.array([c[1] for c in cp_order], dtype=np.int64)
    users = [np.nonzero(cp_col == v)[0] for v in range(len(order))]
    U = np.full((len(order), max(len(u) for u in users)), -1, dtype=np.int64)
    for vi, u in enumerate(users):  # not v: v is a Var above
        U[vi, :len(u)] = u
    shape = _HullShape(k, order[:, 0], order[:, 1], order[:, 2], int(order[:, 2].max()), cp_member, cp_col,
                       np.array([r[0] for r in rows], dtype=np.int64), copy, vals,
                       np.array([r[2] for r in rows], dtype=float), np.array([r[3] for r in rows], dtype=bool),
                       U, np.array([len(u) == k for u in users]))
    for a in shape:
        if isinstance(a, np.ndarray):
            a.flags.writeable = False
    return shape


def _hull_bound_rows(shape: "_HullShape", must, x, lam, xs, xlo, xhi):
    """The rows tying each state column to its copies in a hull form: ``(cols, vals, lo, hi)``.

    ``x_v - sum_(i uses v) xs_iv`` within ``(1 - sum_(i uses v) lam_i) [lo_v, hi_v]``; where every
    member uses v and the request must hold, the copies add up to ``x_v`` instead. All columns
    at once, the rows in the order (column v, kind: sum / lower / upper, request), one block.
    The state bounds ``xlo``, ``xhi`` are only copied into the values, never computed with
    (:func:`_hull_layout` relies on it).
    """
    n, V = x.shape
    U = shape.users
    width = U.shape[1]
    has = U >= 0
    Uc = np.maximum(U, 0)
    XS = np.where(has[None], xs[:, Uc], -1)  # (n, V, width)
    LAM = np.where(has[None], lam[:, shape.cp_member[Uc]], -1)
    X = x[:, :, None]
    none = np.full((n, V, width), -1, dtype=np.int64)
    bound = np.concatenate([X, XS, LAM], axis=2)  # the lower and the upper rows read the same columns
    rcols = np.stack([np.concatenate([X, XS, none], axis=2), bound, bound], axis=0)  # (kind, n, V, 1 + 2 width)
    one = np.ones((n, V, 1))
    minus = np.where(has[None], -1.0, 0.0) * np.ones((n, 1, 1))
    rvals = np.stack([np.concatenate([one, minus, np.zeros((n, V, width))], axis=2),
                      np.concatenate([one, minus, np.repeat(xlo[:, :, None], width, axis=2)], axis=2),
                      np.concatenate([one, minus, np.repeat(xhi[:, :, None], width, axis=2)], axis=2)], axis=0)
    full = shape.full
    sel = np.where(full[None, :], ~must[:, None], True)  # (n, V): the requests with bound rows
    exists = np.stack([full[None, :] & must[:, None], sel, sel], axis=0)  # (kind, n, V)
    lo_b = np.stack([np.zeros((n, V)), xlo, np.full((n, V), -np.inf)], axis=0)
    hi_b = np.stack([np.zeros((n, V)), np.full((n, V), np.inf), xhi], axis=0)
    order = (2, 0, 1)  # (V, kind, n): column by column, as the rows are read
    keep = exists.transpose(order)
    return (rcols.transpose(order + (3,))[keep], rvals.transpose(order + (3,))[keep],
            lo_b.transpose(order)[keep], hi_b.transpose(order)[keep])


class _Gather(NamedTuple):
    """An array whose entries are constants or entries of a per-encoding vector: ``fill(src)``."""

    const: np.ndarray
    mask: np.ndarray
    index: np.ndarray  # type: ignore[assignment]  # a field that shadows tuple.index, as NamedTuple allows

    @classmethod
    def of(cls, template: np.ndarray, first: float) -> "_Gather":
        mask = np.isfinite(template) & (template >= first)
        return cls(np.where(mask, 0.0, template), mask, (template[mask] - first).astype(np.int64))

    def fill(self, src: np.ndarray) -> np.ndarray:
        out = self.const.copy()
        out[self.mask] = src[self.index]
        return out


class _HullLayout(NamedTuple):
    cols: np.ndarray  # the bound rows' columns
    vals: _Gather  # their coefficients, lower and upper ends, from the state bounds
    lo: _Gather
    hi: _Gather
    pair: np.ndarray  # (copy, its member's indicator) per copy and request


class _Dominating(NamedTuple):
    """The dominating indicators a deduplication adds: ``n`` new variables, a row ``w - ind >= 0`` per ``cols`` row."""

    n: int
    cols: np.ndarray


_DEDUPED = _Memo(4096)
_LAYOUTS = _Memo(1024)


def _hull_layout(shape: "_HullShape", must, x, lam, xs) -> _HullLayout:
    """Where the state bounds go in a hull form's bound rows, for these columns and requests; cached.

    A linearisation loop encodes the same unions over the same columns at every step; only the
    state bounds change. The rows are built once with codes in place of the bounds (2, 3, ...:
    no constant of the rows is 2 or more and finite), and each code becomes a gather from the
    bounds, so ``fill`` gives the values :func:`_hull_bound_rows` gives. Keyed by the shape's
    identity (held by the entry) and the values of everything else the rows read.
    """
    key = (id(shape), must.tobytes(), x.tobytes(), lam.tobytes(), xs.shape, int(xs.flat[0]) if xs.size else -1)
    hit = _LAYOUTS.get(key)
    if hit is not None and hit[0] is shape:
        return hit[1]
    n, V = x.shape
    first = 2.0
    codes = first + np.arange(2 * n * V, dtype=float)
    cols, vals, lo, hi = _hull_bound_rows(shape, must, x, lam, xs, codes[:n * V].reshape(n, V),
                                          codes[n * V:].reshape(n, V))
    lam_c = lam[:, shape.cp_member]
    out = _HullLayout(cols, _Gather.of(vals, first), _Gather.of(lo, first), _Gather.of(hi, first),
                      np.stack([xs.reshape(-1), lam_c.reshape(-1)], axis=1))
    for a in (out.cols, out.pair, *out.vals, *out.lo, *out.hi):
        a.flags.writeable = False
    _LAYOUTS.put(key, (shape, out), sum(len(k) for k in key[1:4]) + out.cols.nbytes + out.pair.nbytes
                 + sum(a.nbytes for g in (out.vals, out.lo, out.hi) for a in g))
    return out


class _HullShape(NamedTuple):
    """The structure of a union's hull form (see :func:`_hull_shape`); every array read-only."""

    k: int  # members
    dec: np.ndarray  # (V,) per state column of the form: its decision trace,
    state: np.ndarray  # (V,) its state,
    offset: np.ndarray  # (V,) and its step offset from the requested step
    reach: int  # the largest offset
    cp_member: np.ndarray  # (C,) per copy: its member
    cp_col: np.ndarray  # (C,) and the column it copies
    member: np.ndarray  # (R,) per row: its member,
    copy: np.ndarray  # (R, W) the copies it reads (-1 unused),
    vals: np.ndarray  # (R, W) their coefficients,
    const: np.ndarray  # (R,) its constant,
    strict: np.ndarray  # (R,) and whether it is strict
    users: np.ndarray  # (V, width) per column: the copies of it (-1 padding)
    full: np.ndarray  # (V,) whether every member uses the column


class _FormulaEncoder:
    def __init__(self, ctx: Context, states: StateVars, reference: Reference | None, cuts: bool = False):
        self.ctx = ctx
        self.b = ctx.builder
        self.states = states
        self.ref = reference
        self.blocks: list[RowBlock | HullBlock] = []
        self.cuts = cuts
        self._pairs: list[tuple[C.Formula, C.Formula]] | None = None
        self.label = ""  # the source text of the atom being encoded
        self.span: Span | None = None  # and where it is written
        self._stack: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # the decision traces' state columns and bounds, stacked (see _stacked)

    def instance(self, root: C.Formula, order: list[C.Formula], inst: Instance) -> None:
        requests: dict[C.Formula, list[tuple[np.ndarray, np.ndarray]]] = {n: [] for n in order}
        requests[root].append((np.array([0]), np.array([ONE])))
        seen: dict[C.Formula, tuple[np.ndarray, np.ndarray]] = {}
        for node in order:
            reqs = requests.pop(node)
            if not reqs:
                continue
            t = np.concatenate([r[0] for r in reqs])
            ind = np.concatenate([r[1] for r in reqs])
            t, ind = self._dedupe(t, ind)
            if self.cuts and isinstance(node, (C.Atom, C.Or)):
                seen[node] = (t, ind)
            self._node(node, t, ind, inst, requests)
        if self.cuts:
            if self._pairs is None:
                self._pairs = _complements(order)
            for a, b in self._pairs:
                if a in seen and b in seen:
                    self._cut(*seen[a], *seen[b])

    def _cut(self, ta, ia, tb, ib) -> None:
        """``ind_a + ind_b <= 1`` at every step both are requested."""
        _, ka, kb = np.intersect1d(ta, tb, return_indices=True)
        ia, ib = ia[ka], ib[kb]
        both = (ia == ONE) & (ib == ONE)
        if both.any():
            self.ctx.infeasible_because("the formula asks for an atom and its complement at the same step")
        self.ctx.forbid(ib[(ia == ONE) & (ib != ONE)], "the complement of an atom that must hold")
        self.ctx.forbid(ia[(ib == ONE) & (ia != ONE)], "the complement of an atom that must hold")
        free = (ia != ONE) & (ib != ONE)
        if free.any():
            self.b.add_rows(np.stack([ia[free], ib[free]], axis=1), 1.0, -np.inf, 1.0)

    def _dedupe(self, t: np.ndarray, ind: np.ndarray):
        """One indicator per requested time: ONE if any request must hold, else a dominating one; cached.

        The result depends only on the requests and on where the builder is (the dominating
        indicators are new variables): a linearisation loop asks the same at every step, so
        the answer and the rows it adds are kept and the rows added again.
        """
        b = self.b
        key = (t.dtype.str, ind.dtype.str, t.tobytes(), ind.tobytes(), b.n)
        hit = _DEDUPED.get(key)
        if hit is None:
            hit = self._dedupe_of(t, ind, b.n)
            for a in hit[:2]:
                a.flags.writeable = False
            _DEDUPED.put(key, hit, len(key[2]) + len(key[3]) + hit[0].nbytes + hit[1].nbytes
                         + (hit[2].cols.nbytes if hit[2] is not None else 0))
        t_all, ind_all, dominating = hit
        if dominating is not None:
            # w >= each indicator that asks for this (subformula, time)
            b.add_vars(dominating.n, 0.0, 1.0)
            b.add_rows(dominating.cols, np.array([1.0, -1.0]), 0.0, np.inf)
        return t_all, ind_all

    @staticmethod
    def _dedupe_of(t: np.ndarray, ind: np.ndarray, n_vars: int):
        """``(t, ind, dominating)``: the requests deduplicated, and the dominating indicators they need or None.

        The dominating indicators are the next variables of the model, from ``n_vars`` on.
        """
        # Fast paths, with the general path's result: every request must hold (the distinct
        # steps under ONE), or no step is requested twice (the must-hold steps, then the rest,
        # each in time order, under their own indicators).
        must = ind == ONE
        if must.all():
            t = np.unique(t)
            return t, np.full(len(t), ONE, dtype=np.int64), None
        by_t = np.argsort(t, kind="stable")
        ts = t[by_t]
        if len(ts) < 2 or (ts[1:] != ts[:-1]).all():
            m = must[by_t]
            return np.concatenate([ts[m], ts[~m]]), np.concatenate([np.full(int(m.sum()), ONE, dtype=np.int64),
                                                                   ind[by_t][~m]]), None
        # The distinct (t, ind) pairs in lexicographic order, as one integer key each (np.unique
        # over columns of a 2-row array is many times slower, and this runs per node and encode).
        off = int(ind.min())
        k = int(ind.max()) - off + 1
        pairs = np.unique(t * k + (ind - off))
        t, ind = pairs // k, pairs % k + off
        must_t = np.unique(t[ind == ONE])
        rest = ~np.isin(t, must_t)
        t_r, ind_r = t[rest], ind[rest]
        ut, inv, counts = np.unique(t_r, return_inverse=True, return_counts=True)
        out_ind = np.empty(len(ut), dtype=np.int64)
        single = counts == 1
        first = np.zeros(len(ut), dtype=np.int64)
        first[inv[::-1]] = np.arange(len(t_r))[::-1]
        out_ind[single] = ind_r[first[single]]
        multi = ~single
        dominating = None
        if multi.any():
            w = n_vars + np.arange(int(multi.sum()))
            wmap = np.full(len(ut), -2, dtype=np.int64)
            wmap[multi] = w
            out_ind[multi] = w
            sel = multi[inv]
            cols = np.stack([wmap[inv[sel]], ind_r[sel]], axis=1)  # (w, an indicator it dominates) per row
            cols.flags.writeable = False
            dominating = _Dominating(len(w), cols)
        t_all = np.concatenate([must_t, ut])
        ind_all = np.concatenate([np.full(len(must_t), ONE), out_ind])
        return t_all, ind_all, dominating

    def _choose(self, ind: np.ndarray, k: int, exact: bool = False) -> np.ndarray:
        """Indicators (len(ind), k) of k alternatives, at least one of which holds when ``ind`` is 1.

        ``exact``: their sum is ``ind`` (exactly one where ``ind`` is 1, none where it is 0).
        """
        n = len(ind)
        if k == 1:
            return ind[:, None]
        bins = self.b.binaries((n, k - 1))
        # The last alternative's indicator need not be integer: when every binary
        # is 0 the row below forces it to 1, which is all that soundness needs.
        last = self.b.add_vars((n, 1), 0.0, 1.0)
        choice = np.concatenate([bins, last], axis=1)
        cols = np.concatenate([choice, np.where(ind == ONE, -1, ind)[:, None]], axis=1)
        vals = np.concatenate([np.ones((n, k)), np.full((n, 1), -1.0)], axis=1)
        lo = np.where(ind == ONE, 1.0, 0.0)
        self.b.add_rows(cols, vals, lo, lo if exact else np.inf)
        return choice

    def _chain(self, ind: np.ndarray, k: int) -> np.ndarray:
        """Indicators (len(ind), k) of k alternatives, exactly one where ``ind`` is 1, branched on a chain.

        The binaries are ``b_j`` = "chosen by alternative j" (j < k - 1), monotone in j; the
        choices are their differences, ``c_0 = b_0``, ``c_j = b_j - b_(j-1)``, and
        ``c_(k-1) = ind - b_(k-2)``, continuous and >= 0 (which makes the chain monotone).
        Branching on ``b_j`` splits the window at j instead of fixing one step.
        """
        n = len(ind)
        if k == 1:
            return ind[:, None]
        bins = self.b.binaries((n, k - 1))
        c = self.b.add_vars((n, k), 0.0, 1.0)
        prev = np.concatenate([np.full((n, 1), -1), bins[:, :-1]], axis=1)  # b_(j-1), -1 for j = 0
        # b_j - b_(j-1) - c_j = 0 for j < k - 1
        cols = np.stack([bins, prev, c[:, :-1]], axis=2).reshape(-1, 3)
        self.b.add_rows(cols, np.array([1.0, -1.0, -1.0]), 0.0, 0.0)
        # b_(k-2) + c_(k-1) = ind
        lo = np.where(ind == ONE, 1.0, 0.0)
        cols = np.stack([bins[:, -1], c[:, -1], np.where(ind == ONE, -1, ind)], axis=1)
        self.b.add_rows(cols, np.array([1.0, 1.0, -1.0]), lo, lo)
        return c

    def _hull_members(self, node: C.Formula, t: np.ndarray, inst: Instance):
        """The members of a disjunctive node (``|``, ``F``) for the hull form, or None (big-M).

        None when the formulation asks for big-M for this shape (``unions``; ``faces`` for a
        disjunction of single rows at one step, such as a negated box), when the node does not
        flatten to a disjunction of conjunctions of atoms, when a member is an equality, a row
        is not affine or reads a fixed trace, or a state it uses has no finite bound at a
        requested step (the copies need bounds).
        """
        if self.cuts:
            return None
        shape = _hull_shape(node, self.ctx.formulation, inst)
        if shape is None:
            return None
        N = self.states.x[0].shape[0] - 1
        if t.max() + shape.reach > N:
            return None
        X, LO, HI = self._stacked()
        at = (shape.dec[None, :], t[:, None] + shape.offset[None, :], shape.state[None, :])  # (n, V) each
        x, xlo, xhi = X[at], LO[at], HI[at]
        if not (np.isfinite(xlo).all() and np.isfinite(xhi).all()) or max(np.abs(xlo).max(), np.abs(xhi).max()) >= INF_BOUND:
            return None
        return shape, x, xlo, xhi

    def _stacked(self):
        """The state columns and bounds of every decision trace as ``(n_dec, N+1, nx)`` arrays (once per encoding)."""
        if self._stack is None:
            st = self.states
            self._stack = (np.stack(st.x), np.stack(st.lo), np.stack(st.hi))
        return self._stack

    def _hull(self, t: np.ndarray, ind: np.ndarray, parts) -> None:
        """The convex-hull form of a disjunction of polytopes (see :class:`HullBlock`)."""
        shape, x, xlo, xhi = parts
        k, cp_member, cp_col = shape.k, shape.cp_member, shape.cp_col
        n, C_ = len(x), len(cp_member)
        b = self.b
        lam = self._choose(ind, k, exact=True)
        xs = b.add_vars((n, C_), np.minimum(xlo, 0.0)[:, cp_col], np.maximum(xhi, 0.0)[:, cp_col])
        must = ind == ONE
        lay = _hull_layout(shape, must, x, lam, xs)
        bounds = np.concatenate([xlo.reshape(-1), xhi.reshape(-1)])
        b.add_rows(lay.cols, lay.vals.fill(bounds), lay.lo.fill(bounds), lay.hi.fill(bounds))
        # xs_iv within lam_i [lo_v, hi_v]
        lo_c, hi_c = xlo[:, cp_col].reshape(-1), xhi[:, cp_col].reshape(-1)
        b.add_rows(lay.pair, np.stack([np.ones_like(hi_c), -hi_c], axis=1), -np.inf, 0.0)
        b.add_rows(lay.pair, np.stack([np.ones_like(lo_c), -lo_c], axis=1), 0.0, np.inf)
        # each row's range over the bounds of the columns its copies stand for
        copy, vals, const = shape.copy, shape.vals, shape.const
        used = copy >= 0
        colv = np.where(used, cp_col[np.maximum(copy, 0)], 0)
        a_lo = vals[None] * xlo[:, colv]
        a_hi = vals[None] * xhi[:, colv]
        lo = const[None, :] + np.where(used[None], np.minimum(a_lo, a_hi), 0.0).sum(axis=2)
        hi = const[None, :] + np.where(used[None], np.maximum(a_lo, a_hi), 0.0).sum(axis=2)
        self.blocks.append(HullBlock(ind.copy(), lam, xs, shape.member, copy, vals, const, shape.strict, lo, hi))

    def _node(self, node, t, ind, inst, requests):
        match node:
            case C.BoolConst(True):
                return
            case C.BoolConst(False):
                self.ctx.forbid(ind, "the formula simplifies to false")
            case C.Atom():
                equal = node.kind is C.AtomKind.EQUAL
                self.label, self.span = node.label, node.span  # for messages about its rows
                for row in node.rows:
                    self.blocks.append(self._row(row, t, ind, inst, equal, node.strict))
            case C.And(args):
                for a in args:
                    requests[a].append((t, ind))
            case C.Or(args):
                parts = self._hull_members(node, t, inst)
                if parts is not None:
                    self._hull(t, ind, parts)
                    return
                ch = self._choose(ind, len(args), self.ctx.formulation.choices == "one")
                for j, a in enumerate(args):
                    requests[a].append((t, ch[:, j]))
            case C.Always(lo, hi, a):
                ks = np.arange(lo, hi + 1)
                requests[a].append(((t[:, None] + ks[None, :]).reshape(-1), np.repeat(ind, len(ks))))
            case C.Eventually(lo, hi, a):
                parts = self._hull_members(node, t, inst) if hi > lo else None
                if parts is not None:
                    self._hull(t, ind, parts)
                    return
                ks = np.arange(lo, hi + 1)
                form = self.ctx.formulation
                how = form.eventually
                one = how == "one" or (how == "hull" and form.choices == "one")
                ch = self._chain(ind, len(ks)) if how == "chain" else self._choose(ind, len(ks), one)
                requests[a].append(((t[:, None] + ks[None, :]).reshape(-1), ch.reshape(-1)))
            case C.Until(lo, hi, a, b):
                w = hi - lo + 1
                # choice k: b at t+lo+k, a on [t+lo, t+lo+k]
                ch = self._choose(ind, w, self.ctx.formulation.choices == "one")
                ks = np.arange(w)
                requests[b].append(((t[:, None] + lo + ks[None, :]).reshape(-1), ch.reshape(-1)))
                kk, jj = np.nonzero(ks[None, :] <= ks[:, None])  # pairs j <= k
                ta = (t[:, None] + lo + jj[None, :]).reshape(-1)
                ia = ch[:, kk].reshape(-1)
                requests[a].append((ta, ia))
            case _:
                raise TypeError(f"not an NNF core formula: {node!r}")

    def _value(self, src, v: C.Var, t: np.ndarray) -> np.ndarray:
        """The reference (decision) or known (fixed) value of state ``v`` of a trace at times ``t``."""
        if isinstance(src, Decision):
            assert self.ref is not None  # _row evaluates a decision trace's row only with a reference
            return self.ref.x[src.index][t, v.index]
        return src.states[t, v.index]

    def _affine(self, coefs: dict, c0: float, t, inst: Instance):
        """An affine expression over the requests ``t``: its decision columns, coefficients and
        bounds (lists of (n,) arrays), and its constant with the fixed traces' values folded in."""
        n, st = len(t), self.states
        const = np.full(n, c0)
        cols, vals, lo, hi = [], [], [], []
        for v, c in coefs.items():
            assert v.trace is not None  # a formula's variables name their trace
            src = inst.sources[v.trace]
            if isinstance(src, Decision):
                cols.append(st.x[src.index][t, v.index])
                vals.append(np.full(n, c))
                lo.append(st.lo[src.index][t, v.index])
                hi.append(st.hi[src.index][t, v.index])
            else:
                const = const + c * src.states[t, v.index]
        return cols, vals, lo, hi, const

    @staticmethod
    def _range(vals, lo, hi, const):
        """Where ``sum vals * x + const`` lies over the bounds of ``x`` (NaN widened to infinity)."""
        with np.errstate(over="ignore", invalid="ignore"):
            r_lo = const + sum((np.minimum(v * a, v * b) for v, a, b in zip(vals, lo, hi)), np.zeros_like(const))
            r_hi = const + sum((np.maximum(v * a, v * b) for v, a, b in zip(vals, lo, hi)), np.zeros_like(const))
        return np.where(np.isnan(r_lo), -np.inf, r_lo), np.where(np.isnan(r_hi), np.inf, r_hi)

    def _piecewise(self, pw: Piecewise, t, inst: Instance, sign: int):
        """``pw`` over the requests ``t`` as an affine expression in the decision columns and one
        new column per ``abs`` term (its value ``|arg|``), with the rows that tie each new column
        to its argument: ``s >= arg`` and ``s >= -arg`` always, and ``s <= |arg|`` (by one binary
        and the bounds of ``arg``, or one row where the bounds fix its sign) unless ``sign`` says
        that a larger ``s`` can only hurt: ``sign`` is +1 when the whole must be large (a row
        ``>= margin``), -1 when it must be small, 0 when both (an equality, or inside an ``abs``).
        Every such choice is exact: the rows hold for some ``s`` exactly when they hold for
        ``s = |arg|``."""
        b = self.ctx.builder
        cols, vals, lo, hi, const = self._affine(pw.coefs, pw.const, t, inst)
        n = len(t)
        for c, arg in pw.abs_terms:
            a_cols, a_vals, a_lo, a_hi, a_const = self._piecewise(arg, t, inst, 0)
            if not a_cols:  # a constant (fixed traces only)
                const = const + c * np.abs(a_const)
                continue
            L, U = self._range(a_vals, a_lo, a_hi, a_const)
            s_lo = np.maximum(0.0, np.maximum(L, -U))
            s_hi = np.maximum(np.abs(L), np.abs(U))
            s = b.add_vars(n, s_lo, s_hi)
            ac = np.stack(a_cols, axis=1)
            av = np.stack(a_vals, axis=1)
            both = np.concatenate([s[:, None], ac], axis=1)
            b.add_rows(both, np.concatenate([np.ones((n, 1)), -av], axis=1), a_const, np.inf)  # s >= arg
            b.add_rows(both, np.concatenate([np.ones((n, 1)), av], axis=1), -a_const, np.inf)  # s >= -arg
            if sign * c < 0:  # the whole gains nothing from a larger s: s >= |arg| is exact
                pass
            else:
                pos, neg = L >= 0, (U <= 0) & ~(L >= 0)
                mix = ~pos & ~neg
                if pos.any():  # s <= arg
                    b.add_rows(both[pos], np.concatenate([np.ones((int(pos.sum()), 1)), -av[pos]], axis=1),
                               -np.inf, a_const[pos])
                if neg.any():  # s <= -arg
                    b.add_rows(both[neg], np.concatenate([np.ones((int(neg.sum()), 1)), av[neg]], axis=1),
                               -np.inf, -a_const[neg])
                if mix.any():  # z = 1: arg >= 0 and s <= arg; z = 0: arg <= 0 and s <= -arg
                    k = int(mix.sum())
                    z = b.binaries(k)
                    m1, m2 = -2.0 * L[mix], 2.0 * U[mix]
                    wz = np.concatenate([both[mix], z[:, None]], axis=1)
                    b.add_rows(wz, np.concatenate([np.ones((k, 1)), -av[mix], m1[:, None]], axis=1),
                               -np.inf, a_const[mix] + m1)  # s - arg <= m1 (1 - z)
                    b.add_rows(wz, np.concatenate([np.ones((k, 1)), av[mix], -m2[:, None]], axis=1),
                               -np.inf, -a_const[mix])  # s + arg <= m2 z
                    b.note_big_m(np.concatenate([m1, m2]))
            cols.append(s)
            vals.append(np.full(n, c))
            lo.append(s_lo)
            hi.append(s_hi)
        return cols, vals, lo, hi, const

    def _row(self, row: C.Expr, t, ind, inst: Instance, equal: bool, strict: bool) -> RowBlock:
        lf = linear_form(row)
        pw = piecewise_form(row) if lf is None else None
        if pw is not None:
            cols_l, vals_l, lo_l, hi_l, const = self._piecewise(pw, t, inst, 0 if equal else 1)
            n = len(t)
            if not cols_l:
                z = np.zeros((n, 0))
                return RowBlock(z.astype(np.int64), z, const, const.copy(), const.copy(), ind.copy(), equal, strict)
            lo, hi = self._range(vals_l, lo_l, hi_l, const)
            return RowBlock(np.stack(cols_l, axis=1), np.stack(vals_l, axis=1), const, lo, hi, ind.copy(),
                            equal, strict)
        # Sorted: a set's order follows the process's hash seed, and the column order of a row is
        # part of the model HiGHS sees (the same spec must give the same MILP in every run).
        free_vars = sorted((v for v in variables(row)
                            if isinstance(inst.sources[v.trace], Decision)),  # type: ignore[index]  # a formula's variables name their trace
                           key=lambda v: (v.trace, v.kind, v.index))
        n = len(t)
        if lf is not None:
            coefs, c0 = lf
            const = np.full(n, c0)
            terms = []
            for v, c in coefs.items():
                assert v.trace is not None  # a formula's variables name their trace
                src = inst.sources[v.trace]
                if isinstance(src, Decision):
                    terms.append((src.index, v.index, np.full(n, c)))
                else:
                    const = const + c * src.states[t, v.index]
        else:
            if free_vars and self.ref is None:
                raise NeedsLinearisation("a predicate is nonlinear")

            def lookup(v):
                return self._value(inst.sources[v.trace], v, t)

            def nudged(v):
                # Where the gradient does not exist (sqrt(px^2 + py^2) at the origin) the slope is
                # taken a hair away; a linearisation needs a slope, not the exact one, and its plans
                # are validated on the true dynamics anyway.
                x = lookup(v)
                return x + 1e-6 * (1.0 + np.abs(x))

            with np.errstate(all="ignore"):
                value = np.broadcast_to(np.asarray(evaluate(row, lookup), dtype=float), (n,)).copy()
            const = value
            terms = []
            for v in free_vars:
                dv = derivative(row, v)
                with np.errstate(all="ignore"):
                    g = np.broadcast_to(np.asarray(evaluate(dv, lookup), dtype=float), (n,)).copy()
                    bad = ~np.isfinite(g)
                    if bad.any():
                        g[bad] = np.broadcast_to(np.asarray(evaluate(dv, nudged), dtype=float), (n,))[bad]
                assert v.trace is not None  # a formula's variables name their trace
                src = inst.sources[v.trace]
                # v is free: a decision trace's; without a reference this was refused above
                assert isinstance(src, Decision) and self.ref is not None
                d = src.index
                const = const - g * self.ref.x[d][t, v.index]
                terms.append((d, v.index, g))
            if not np.isfinite(const).all():
                raise EncodingError(f"the predicate '{self.label}' is not finite at the linearisation point (e.g."
                                    " log or sqrt outside its domain)", self.span)
        if not terms:
            # A constant row (all its traces fixed): it still bounds the margin, rho <= const
            # where it must hold, so it is judged exactly like any other row (not by its sign,
            # which would disagree with a margin allowed to be 0).
            z = np.zeros((n, 0))
            return RowBlock(z.astype(np.int64), z, const, const.copy(), const.copy(), ind.copy(), equal, strict)
        st = self.states
        cols = np.stack([st.x[d][t, i] for d, i, _ in terms], axis=1)
        vals = np.stack([c for _, _, c in terms], axis=1)
        lo_v = np.stack([st.lo[d][t, i] for d, i, _ in terms], axis=1)
        hi_v = np.stack([st.hi[d][t, i] for d, i, _ in terms], axis=1)
        with np.errstate(over="ignore", invalid="ignore"):
            lo = const + np.minimum(vals * lo_v, vals * hi_v).sum(axis=1)
            hi = const + np.maximum(vals * lo_v, vals * hi_v).sum(axis=1)
        # A range beyond the float range (inf - inf is NaN) is no bound: it widens to infinity, and
        # a big-M built from it is caught before any solve (``MILP.defect``).
        lo = np.where(np.isnan(lo), -np.inf, lo)
        hi = np.where(np.isnan(hi), np.inf, hi)
        return RowBlock(cols, vals, const, lo, hi, ind.copy(), equal, strict)
