"""Stage 2: the body of each instance as indicator logic, down to blocks of atom rows.

A subformula is requested at a set of (time, indicator) pairs; conjunctions and
``G`` pass their indicator on (no variable), disjunctions and ``F`` choose with
binaries (n - 1 of them for n alternatives, the last indicator can stay
continuous), and a (subformula, time) requested under several indicators is
encoded once under a continuous indicator that dominates them all.  What comes
out is a list of :class:`RowBlock`: linear rows over the state columns that
must reach the margin where their indicator is 1 (margins are the next stage).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ... import core as C
from ...core.expr import derivative, evaluate, linear_form, variables
from ...core.normal import nnf, simplify
from ...core.walk import children
from ...errors import EncodingError
from ..problem import Decision, Instance
from .context import ONE, Context, NeedsLinearisation, Reference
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
        keys = [(_row_key(p.rows[0]), p.strict) for p in parts]
        if all(k[0] is not None for k in keys):
            as_disjuncts.setdefault(frozenset(keys), node)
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


_PREPARED: dict[int, tuple[C.Formula, C.Formula, list[C.Formula]]] = {}
_PREPARED_SIZE = 64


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
    if len(_PREPARED) >= _PREPARED_SIZE:
        _PREPARED.pop(next(iter(_PREPARED)))  # the oldest entry
    _PREPARED[id(body)] = (body, root, order)
    return root, order


def add_formula(ctx: Context, body: C.Formula, instances, states: StateVars,
                reference: Reference | None, cuts: bool = False) -> list[RowBlock]:
    """The row blocks of every instance of ``body`` (indicator variables and choice rows added to the model).

    ``cuts``: an atom and its complement (``p in R`` and ``p not in R``, ``x >= c`` and
    ``x < c``) requested at the same step of the same instance cannot both hold; their
    indicators get ``ind_a + ind_b <= 1``.  Every plan keeps an assignment of indicators
    in which an indicator is 1 only where its subformula holds, so the cut removes no
    plan; it removes relaxed solutions that sit on an atom's boundary and claim both.
    """
    enc = _FormulaEncoder(ctx, states, reference, cuts)
    root, order = _prepared(body)
    for inst in instances:
        enc.instance(root, order, inst)
    return enc.blocks


def add_subformula(ctx: Context, f: C.Formula, inst: Instance, states: StateVars,
                   reference: Reference | None) -> list[RowBlock]:
    """The row blocks of ``f`` at time 0 of one instance, its root under the must-hold indicator.

    For an objective's ``robustness(f)``: the blocks get a margin of their own
    (:func:`.margins.add_free_margin`), free in sign, so ``f`` need not hold; the indicator
    logic is the body's, and every assignment it allows has ``margin <= rho(f)``.
    """
    enc = _FormulaEncoder(ctx, states, reference)
    root, order = _prepared(f)
    enc.instance(root, order, inst)
    return enc.blocks


class _FormulaEncoder:
    def __init__(self, ctx: Context, states: StateVars, reference: Reference | None, cuts: bool = False):
        self.ctx = ctx
        self.b = ctx.builder
        self.states = states
        self.ref = reference
        self.blocks: list[RowBlock] = []
        self.cuts = cuts
        self._pairs: list[tuple[C.Formula, C.Formula]] | None = None
        self.label = ""  # the source text of the atom being encoded
        self.span = None  # and where it is written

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
        """One indicator per requested time: ONE if any request must hold, else a dominating one."""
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
        if multi.any():
            w = self.b.add_vars(int(multi.sum()), 0.0, 1.0)
            wmap = np.full(len(ut), -2, dtype=np.int64)
            wmap[multi] = w
            out_ind[multi] = w
            sel = multi[inv]
            # w >= each indicator that asks for this (subformula, time)
            self.b.add_rows(np.stack([wmap[inv[sel]], ind_r[sel]], axis=1), np.array([1.0, -1.0]), 0.0, np.inf)
        t_all = np.concatenate([must_t, ut])
        ind_all = np.concatenate([np.full(len(must_t), ONE), out_ind])
        return t_all, ind_all

    def _choose(self, ind: np.ndarray, k: int) -> np.ndarray:
        """Indicators (len(ind), k) of k alternatives, at least one of which holds when ``ind`` is 1."""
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
        self.b.add_rows(cols, vals, lo, np.inf)
        return choice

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
                ch = self._choose(ind, len(args))
                for j, a in enumerate(args):
                    requests[a].append((t, ch[:, j]))
            case C.Always(lo, hi, a):
                ks = np.arange(lo, hi + 1)
                requests[a].append(((t[:, None] + ks[None, :]).reshape(-1), np.repeat(ind, len(ks))))
            case C.Eventually(lo, hi, a):
                ks = np.arange(lo, hi + 1)
                ch = self._choose(ind, len(ks))
                requests[a].append(((t[:, None] + ks[None, :]).reshape(-1), ch.reshape(-1)))
            case C.Until(lo, hi, a, b):
                w = hi - lo + 1
                ch = self._choose(ind, w)  # choice k: b at t+lo+k, a on [t+lo, t+lo+k]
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
            return self.ref.x[src.index][t, v.index]
        return src.states[t, v.index]

    def _row(self, row: C.Expr, t, ind, inst: Instance, equal: bool, strict: bool) -> RowBlock:
        lf = linear_form(row)
        # Sorted: a set's order follows the process's hash seed, and the column order of a row is
        # part of the model HiGHS sees (the same spec must give the same MILP in every run).
        free_vars = sorted((v for v in variables(row) if isinstance(inst.sources[v.trace], Decision)),
                           key=lambda v: (v.trace, v.kind, v.index))
        n = len(t)
        if lf is not None:
            coefs, c0 = lf
            const = np.full(n, c0)
            terms = []
            for v, c in coefs.items():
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
                d = inst.sources[v.trace].index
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
        lo = const + np.minimum(vals * lo_v, vals * hi_v).sum(axis=1)
        hi = const + np.maximum(vals * lo_v, vals * hi_v).sum(axis=1)
        return RowBlock(cols, vals, const, lo, hi, ind.copy(), equal, strict)
