"""Interchangeable companions: a restriction of a body that meets each assignment once, not in every order.

K-anonymity says that K companion traces reach K different destinations:
``any (R1, .., RK) in permutations(L, K): F (a in R1) & F (b in R2) & ...``.  The companions
are traces of one system from one initial set, so an assignment and the same assignment
with two companions swapped are the same problem; the disjunction lists each of them
(K! orders of every choice of destinations), and a MILP over it explores them all.

:func:`symmetric` rewrites a body into a restriction of it in which the companions are
interchangeable, and keeps one disjunct of each set of disjuncts that differ only by a
permutation of the companions:

* the body is read as *parts* that each mention one companion (and other traces) and
  *choices* between alternatives of such parts:

  - a conjunct or disjunct that mentions at most one companion is a part of it;
  - ``And`` takes one alternative of each argument, ``Or`` one alternative of one argument;
  - ``G[t, t]`` and ``F[t, t]`` (one step) move inside ``And`` and ``Or``, ``G[lo, hi]``
    inside ``And`` and ``F[lo, hi]`` inside ``Or``;

* an equality ``x.e == y.e`` (within the tolerance ``tol``) between two companions, or between
  a companion and the *centre* (the leader), becomes ``x.e == c.e`` and ``y.e == c.e``
  within ``tol / 2``, ``c`` the centre: the triangle inequality gives ``|x.e - y.e| <= tol``.
  A chain ``a.pos == b.pos == c.pos`` is not symmetric in ``b`` and ``c``; its star to ``a``
  is;

* the companions are interchangeable when every one has the same parts that every
  alternative has (up to renaming); then of the alternatives of a choice, those with the same
  parts of the other traces and the same parts per companion up to a permutation of the
  companions are one orbit, and its first member is kept.

Every plan of the result is a plan of the body: each kept alternative implies the formula it
came from, and the star implies the chain (robustness may be lower, never its sign; plans are
validated on the original body all the same).  It is not equivalent: a body whose companions
can only meet each other away from the centre has plans that the star has not.  With one
choice (one premise time: leader first's first restriction) nothing is lost between the star
and the result: a plan of the star is one of the result up to a permutation of the companions'
inputs.  With several choices each is reduced on its own, and a plan of the star may need a
different permutation for each: then the result is only a restriction of the star.
"""

from __future__ import annotations

import itertools
from collections import Counter
from dataclasses import dataclass

from .. import core as C
from ..core.expr import rename_trace_in
from ..core.walk import rename_trace
from .restrict import conjuncts

MAX_ALTERNATIVES = 4096  # a choice with more alternatives than this is left as it is
OTHERS = -2  # the owner of parts that mention no companion

Part = tuple[int, C.Formula]  # (companion position or OTHERS, a formula over it and non-companion traces only)
Alternative = tuple[Part, ...]


class NotSeparable(Exception):
    """The body couples companions in a way this reading does not undo."""


@dataclass(frozen=True)
class Separation:
    """A body as the parts that every alternative has, and the choices between the others."""

    base: tuple[Part, ...]
    choices: tuple[tuple[Alternative, ...], ...]  # each: its alternatives, at least two


def _traces(e: C.Expr) -> frozenset[int]:
    return C.traces_used(C.Atom(C.AtomKind.COMPARE, (e,)))


def half_equalities(atom: C.Atom, centre: int, tol: float) -> tuple[C.Atom, ...]:
    """``x.e == y.e`` (tolerance ``tol``) as ``x.e == c.e`` and ``y.e == c.e`` within ``tol / 2`` (``c``: the centre).

    A side that is the centre itself gives nothing.  Raises :class:`NotSeparable` unless both
    sides are one expression of two traces, as ``lang/check`` writes an equality: the rows
    ``tol - d`` and ``tol + d`` of each component, ``d = x.e_k - y.e_k``.
    """
    rows = atom.rows
    if len(rows) % 2:
        raise NotSeparable(atom.label)
    pair: tuple[int, int] | None = None
    sides: list[tuple[C.Expr, C.Expr]] = []  # per component: (x.e_k, y.e_k)
    for k in range(0, len(rows), 2):
        first = rows[k]
        if not (isinstance(first, C.Binary) and first.op == "-" and first.left == C.Const(tol)):
            raise NotSeparable(atom.label)
        d = first.right
        if not (isinstance(d, C.Binary) and d.op == "-" and rows[k + 1] == C.Binary("+", C.Const(tol), d)):
            raise NotSeparable(atom.label)
        tl, tr = _traces(d.left), _traces(d.right)
        if len(tl) != 1 or len(tr) != 1 or tl == tr:
            raise NotSeparable(atom.label)
        (x,), (y,) = tl, tr
        if pair not in (None, (x, y)) or rename_trace_in(d.left, x, centre) != rename_trace_in(d.right, y, centre):
            raise NotSeparable(atom.label)  # not one expression of the same two traces
        pair = (x, y)
        sides.append((d.left, d.right))
    if pair is None:
        raise NotSeparable(atom.label)
    half = C.Const(tol / 2)
    out = []
    for which, q in enumerate(pair):
        if q == centre:
            continue
        rows_q: list[C.Expr] = []
        for side in sides:
            mine = side[which]
            diff = C.Binary("-", mine, rename_trace_in(mine, q, centre))
            rows_q += [C.Binary("-", half, diff), C.Binary("+", half, diff)]
        out.append(C.Atom(C.AtomKind.EQUAL, tuple(rows_q), False, f"{atom.label} (to the centre, half tolerance)",
                          atom.span))
    return tuple(out)


class _Splitter:
    def __init__(self, free: frozenset[int], centre: int, tol: float):
        self.free, self.centre, self.tol = free, centre, tol

    def alternatives(self, f: C.Formula, at: int) -> list[Alternative]:
        """The alternatives of ``f`` at step ``at``: each implies ``f`` there."""
        mine = C.traces_used(f) & self.free
        part = f if at == 0 else C.Always(at, at, f)
        if isinstance(f, C.Atom) and f.kind is C.AtomKind.EQUAL and self.tol > 0 and mine:
            halves = half_equalities(f, self.centre, self.tol)
            return [tuple((next(iter(C.traces_used(h) & self.free)), h if at == 0 else C.Always(at, at, h))
                          for h in halves)]
        if not mine:
            return [((OTHERS, part),)]
        if len(mine) == 1:
            return [((next(iter(mine)), part),)]
        if isinstance(f, C.And):
            return self._product([self.alternatives(g, at) for g in f.args])
        if isinstance(f, C.Or):
            out = [alt for g in f.args for alt in self.alternatives(g, at)]
            if len(out) > MAX_ALTERNATIVES:
                raise NotSeparable("too many alternatives")
            return out
        if isinstance(f, (C.Always, C.Eventually)) and f.lo == f.hi:
            return self.alternatives(f.arg, at + f.lo)
        if isinstance(f, C.Always) and isinstance(f.arg, C.And):
            return self._product([self.alternatives(C.Always(f.lo, f.hi, g), at) for g in f.arg.args])
        if isinstance(f, C.Eventually) and isinstance(f.arg, C.Or):
            return self.alternatives(C.Or(tuple(C.Eventually(f.lo, f.hi, g) for g in f.arg.args)), at)
        raise NotSeparable("a part couples two companions")

    @staticmethod
    def _product(parts: list[list[Alternative]]) -> list[Alternative]:
        total = 1
        for p in parts:
            total *= len(p)
        if total > MAX_ALTERNATIVES:
            raise NotSeparable("too many alternatives")
        return [tuple(itertools.chain.from_iterable(combo)) for combo in itertools.product(*parts)]


def separate(body: C.Formula, free: frozenset[int], centre: int, tolerance: float) -> Separation | None:
    """``body`` read over the companions ``free`` (equalities tied to ``centre``); None when it does not read so."""
    split = _Splitter(free, centre, tolerance)
    base: list[Part] = []
    choices: list[tuple[Alternative, ...]] = []
    try:
        for g in conjuncts(body):
            alts = list(dict.fromkeys(tuple(dict.fromkeys(a)) for a in split.alternatives(g, 0)))
            if len(alts) == 1:
                base.extend(alts[0])
            else:
                choices.append(tuple(alts))
    except NotSeparable:
        return None
    return Separation(tuple(dict.fromkeys(base)), tuple(choices))


def _per_companion(parts: Alternative, free: frozenset[int]) -> dict[int, frozenset[C.Formula]]:
    mine: dict[int, set[C.Formula]] = {q: set() for q in free}
    for q, p in parts:
        if q != OTHERS:
            mine[q].add(rename_trace(p, q, -1))
    return {q: frozenset(s) for q, s in mine.items()}


def _orbit(alt: Alternative, free: frozenset[int]) -> tuple:
    """What an alternative is up to a permutation of the companions."""
    others = frozenset(p for q, p in alt if q == OTHERS)
    return others, frozenset(Counter(_per_companion(alt, free).values()).items())


def _conjunction(parts) -> C.Formula:
    fs = tuple(dict.fromkeys(parts))
    if not fs:
        return C.BoolConst(True)
    return fs[0] if len(fs) == 1 else C.And(fs)


@dataclass(frozen=True)
class Reduction:
    """What :func:`symmetric` did: the restricted body, and each choice's alternatives before and after."""

    body: C.Formula
    kept: tuple[tuple[int, int], ...]  # per choice: (alternatives, orbits kept)


def symmetric(body: C.Formula, free: frozenset[int], centre: int, tolerance: float) -> Reduction | None:
    """A restriction of ``body`` with one alternative per orbit of interchangeable companions ``free``.

    None when the companions are not interchangeable in the body's reading (or fewer than two),
    or when no choice has two alternatives in one orbit (nothing to gain).
    """
    if len(free) < 2 or centre in free:
        return None
    sep = separate(body, free, centre, tolerance)
    if sep is None or not sep.choices:
        return None
    own = _per_companion(sep.base, free)
    if len(set(own.values())) != 1:
        return None  # a companion with parts of its own that another lacks: not interchangeable
    kept_counts = []
    parts: list[C.Formula] = [p for _, p in sep.base]
    for choice in sep.choices:
        orbits: dict[tuple, Alternative] = {}
        for alt in choice:
            orbits.setdefault(_orbit(alt, free), alt)
        kept_counts.append((len(choice), len(orbits)))
        reps = [_conjunction(p for _, p in alt) for alt in orbits.values()]
        parts.append(reps[0] if len(reps) == 1 else C.Or(tuple(reps)))
    if all(n == k for n, k in kept_counts):
        return None
    return Reduction(_conjunction(parts), tuple(kept_counts))


def starred(body: C.Formula, free: frozenset[int], centre: int, tolerance: float) -> C.Formula | None:
    """The body as :func:`symmetric` reads it before keeping one alternative per orbit (every alternative kept).

    The equalities are tied to the centre; nothing else changes.  The reference that
    :func:`symmetric` loses nothing against (up to a permutation of the companions).
    """
    sep = separate(body, free, centre, tolerance)
    if sep is None:
        return None
    parts: list[C.Formula] = [p for _, p in sep.base]
    for choice in sep.choices:
        parts.append(C.Or(tuple(_conjunction(p for _, p in alt) for alt in choice)))
    return _conjunction(parts)
