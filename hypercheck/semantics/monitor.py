"""Exact, vectorised monitor for core HyperSTL formulas: the project's reference semantics.

Discrete time, integer intervals, the seed paper's conventions:

* ``Atom``: robustness ``min_k e_k(t)``; true iff every row is ``>= 0``
  (``> 0`` when strict).  ``BoolConst``: ``+inf``/``-inf``, ``True``/``False``.
* ``Not``: ``-rho`` / not; ``And``: min / all; ``Or``: max / any.
* ``Eventually[a,b]``: max over ``[t+a, t+b]``; ``Always[a,b]``: min.
* ``Until[a,b](l, r)`` at ``t``: max over ``t'`` in ``[t+a, t+b]`` of
  ``min(r(t'), min over t'' in [t+a, t'] of l(t''))`` -- the left side is only
  required from ``t+a`` on (not from ``t`` as in Maler--Nickovic).

A signal has ``T`` samples; a subformula's signal is defined at
``t = 0 .. T-1-depth(sub)``, and n-ary nodes truncate their children to the
shortest.

Every operator is a min, a max or a negation, so the Boolean semantics is the
same computation on ``bool`` arrays (``np.minimum``/``np.maximum`` are and/or
there, ``np.logical_not`` is the negation).  One implementation of each temporal
algorithm therefore serves both semantics, and the Boolean one is exact (it is
not the sign of the robustness, which cannot tell ``x >= 0`` from ``x > 0`` at
``x == 0``).

Cost: atoms and n-ary nodes are elementwise; ``Eventually``/``Always`` are
sliding windows by doubling, O(L log w) in a few whole-array operations; ``Until``
is an O(L log L) doubling scan.  No Python loop runs over time steps or traces.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..core import (
    Always,
    And,
    Atom,
    Binary,
    BoolConst,
    Const,
    Eventually,
    Expr,
    Formula,
    Not,
    Or,
    Quantifier,
    QuantifierKind,
    Unary,
    Until,
    Var,
    Word,
    depth,
    traces_used,
)
from ..core.expr import evaluate
from .bounds import TupleBounds, Unsupported

__all__ = [
    "Choice",
    "ChoiceRole",
    "TraceSetResult",
    "evaluate_trace_set",
    "robustness",
    "SignalTooLarge",
    "satisfaction",
    "sliding_max",
    "sliding_min",
    "trace_set_signal",
]


# ---------------------------------------------------------------------------
# Sliding windows


def _check_interval(lo: int, hi: int) -> None:
    if not (isinstance(lo, (int, np.integer)) and isinstance(hi, (int, np.integer))):
        raise ValueError(f"interval bounds must be integers, got [{lo!r}, {hi!r}]")
    if lo < 0 or hi < lo:
        raise ValueError(f"interval [{lo}, {hi}] must satisfy 0 <= lo <= hi")


def _sliding(x: np.ndarray, lo: int, hi: int, op: np.ufunc) -> np.ndarray:
    """``out[..., t] = op-reduction of x[..., t+lo .. t+hi]``, length ``L - hi``.

    By doubling: the windows of 2s samples are ``op`` of two overlapping windows of s, so
    ``floor(log2 w)`` whole-array operations give the windows of the largest power of two
    ``p <= w``, and a window of ``w`` is ``op`` of the two of ``p`` at its ends (min and max are
    idempotent: the overlap counts once). ``O(L log w)`` elementwise work in a few large numpy
    operations, in place after the first; faster at every window than van Herk / Gil-Werman's
    ``O(L)`` with its two scans over short blocks (0.17 against 0.96 ms for ``w = 50`` at 1e5
    samples, 0.42 against 0.87 for ``w = 10,001``). Needs no identity of ``op``: no padding.
    """
    _check_interval(lo, hi)
    if x.ndim == 0:
        raise ValueError("sliding window over a 0-d array")
    if not (x.dtype == np.bool_ or np.issubdtype(x.dtype, np.integer) or np.issubdtype(x.dtype, np.floating)):
        raise TypeError(f"sliding windows need a real or boolean array, not {x.dtype}")
    L = x.shape[-1]
    m = L - hi
    if m < 0:
        raise ValueError(f"window [{lo}, {hi}] needs at least {hi} samples, got {L}")
    w = hi - lo + 1
    y = x[..., lo:]
    if w == 1 or m == 0:
        return np.array(y[..., :m])
    if m == 1:  # one window (a monitor asking for t = 0): a plain reduction
        return op.reduce(y[..., :w], axis=-1, keepdims=True)
    cur = op(y[..., :-1], y[..., 1:])  # windows of 2 (a new array: y may be the caller's)
    size = 2
    while 2 * size <= w:
        # windows of 2 size; numpy buffers the overlapping operands, so in place is exact
        op(cur[..., :-size], cur[..., size:], out=cur[..., :-size])
        cur = cur[..., :-size]
        size *= 2
    if size == w:
        return cur[..., :m]
    return op(cur[..., :m], cur[..., w - size : w - size + m])


def sliding_max(x: np.ndarray, lo: int, hi: int) -> np.ndarray:
    """``out[..., t] = max(x[..., t+lo .. t+hi])`` along the last axis, length ``L - hi``.

    ``O(L log w)`` by doubling (``_sliding``).  Works for float,
    integer and bool arrays (max of bools is "any").
    """
    x = np.asarray(x)
    return _sliding(x, lo, hi, np.maximum)


def sliding_min(x: np.ndarray, lo: int, hi: int) -> np.ndarray:
    """``out[..., t] = min(x[..., t+lo .. t+hi])`` along the last axis, length ``L - hi``.

    ``O(L log w)`` by doubling (``_sliding``).  Works for float,
    integer and bool arrays (min of bools is "all").
    """
    x = np.asarray(x)
    return _sliding(x, lo, hi, np.minimum)


# ---------------------------------------------------------------------------
# Until


def _until(r1: np.ndarray, r2: np.ndarray, a: int, b: int) -> np.ndarray:
    """Seed-convention ``r1 U[a,b] r2`` (robustness or bool), length ``min(L1, L2) - b``.

    With ``s = t + a`` and ``w = b - a``::

        U(s) = max_{k in 0..w} min(r2(s+k), P_s(k)),   P_s(k) = min_{j in 0..k} r1(s+j)

    which unrolls the recursion ``U_j(s) = min(r1(s), max(r2(s), U_{j-1}(s+1)))`` from
    ``U_{-1} = -inf``, ``w + 1`` times. Each step is the clamp ``x -> min(max(x, lo_s), hi_s)``
    with ``lo_s = min(r1(s), r2(s)) <= hi_s = r1(s)`` (when ``r2 > r1`` both sides are ``r1``),
    so ``U(s) = (c_s o c_{s+1} o ... o c_{s+w})(-inf)``, the composed clamp's ``lo``. Clamps
    are closed under composition::

        c_{l1,h1} o c_{l2,h2} = c_{c1(l2), c1(h2)}

    (``c2`` maps ``x`` into ``[l2, h2]`` monotonically, and ``c1`` restricted there is the
    clamp to ``[c1(l2), c1(h2)]``), and a clamp is idempotent (``c o c = c``), so two
    compositions that overlap compose to the one over their union: ``(A o B) o (B o C) =
    A o B o C``. So the windows of ``w + 1`` clamps come by doubling, as
    :func:`_sliding`'s windows do: ``floor(log2(w + 1))`` passes, then one for the two
    windows of a power of two at the ends. Booleans work unchanged (clamp on {False, True}).
    """
    _check_interval(a, b)
    L = min(r1.shape[-1], r2.shape[-1])
    m = L - b
    if m < 0:
        raise ValueError(f"until interval [{a}, {b}] needs at least {b} samples, got {L}")
    x1 = r1[..., a:L]
    x2 = r2[..., a:L]
    w = b - a + 1  # clamps per window
    lo = np.minimum(x1, x2)
    if w == 1 or m == 0:
        return lo[..., :m]
    hi = np.array(np.broadcast_to(x1, lo.shape))
    size = 1
    while 2 * size <= w:
        # Windows of 2 size: C[s] (size clamps) then C[s + size] (the next size).
        # hi first, into a new array, while lo still holds the old windows; then lo in place
        # (numpy buffers the overlapping operands).
        if 2 * size < w:  # a later step reads hi (another doubling, or the final pair)
            new_hi = np.maximum(hi[..., size:], lo[..., :-size])
            np.minimum(new_hi, hi[..., :-size], out=new_hi)
        else:
            new_hi = hi[..., :-size]
        np.maximum(lo[..., size:], lo[..., :-size], out=lo[..., :-size])
        np.minimum(lo[..., :-size], hi[..., :-size], out=lo[..., :-size])
        lo, hi = lo[..., :-size], new_hi
        size *= 2
    if size == w:
        return lo[..., :m]
    off = w - size  # the first window covers s .. s+size-1, the second s+off .. s+w-1
    out = np.maximum(lo[..., off:off + m], lo[..., :m])
    return np.minimum(out, hi[..., :m], out=out)


# ---------------------------------------------------------------------------
# Formula evaluation


class _Signals:
    """The per-prefix-position signals (float64, ``(*batch_q, T, nx)``) and the atom lookup."""

    def __init__(self, signals: Sequence[np.ndarray | None], T: int):
        self.signals = list(signals)
        self.T = T

    def lookup(self, v: Var) -> np.ndarray:
        if v.kind != "x":
            raise ValueError(
                f"formula atoms may only use state variables (kind 'x'); got {v} "
                "(inputs, kind 'u', have no place in a formula)"
            )
        if v.trace is None:
            raise ValueError(f"variable {v} in a formula has no trace position")
        if not 0 <= v.trace < len(self.signals) or self.signals[v.trace] is None:
            raise ValueError(
                f"variable {v} refers to trace position {v.trace}, but only "
                f"{len(self.signals)} signal(s) were given"
            )
        s = self.signals[v.trace]
        assert s is not None  # refused just above
        if not 0 <= v.index < s.shape[-1]:
            raise ValueError(f"variable {v}: state index out of range for nx = {s.shape[-1]}")
        return s[..., v.index]

    def prefix(self, L: int) -> "_Signals":
        """The first ``L`` samples of every signal (views, no copies)."""
        if L >= self.T:
            return self
        return _Signals([None if s is None else s[..., :L, :] for s in self.signals], L)


def _eval(f: Formula, sig: _Signals, boolean: bool, need: int | None = None, known=None) -> np.ndarray:
    """The signal of ``f`` at ``t = 0 .. need-1``: shape ``(*b, need)``, ``b`` broadcastable to the batch.

    ``need`` defaults to every time with a value, ``T - depth(f)``.  A bounded
    operator's value at ``t`` looks at its operands on ``[t, t + hi]`` only, so
    each operand is evaluated at ``need + hi`` times and each atom on as many
    samples as are asked of it (a monitor that wants ``t = 0`` alone reads a
    ``G[0, 20]`` operand on 21 samples, whatever the trace length).

    Float64 robustness, or bool truth when ``boolean``.  The batch part is the
    broadcast of the signals the subformula actually uses, so single-trace
    subformulas stay small inside a multi-trace grid.

    ``known(f, need, boolean)``, when given, may return a subformula's signal
    computed elsewhere (the trace-set search keeps the signals of subformulas
    of one trace); ``None`` means "evaluate it here".
    """
    if need is None:
        need = sig.T - depth(f)
    if known is not None:
        r = known(f, need, boolean)
        if r is not None:
            return r
    match f:
        case BoolConst(value):
            if boolean:
                return np.full(need, bool(value))
            return np.full(need, np.inf if value else -np.inf)
        case Atom(_, rows, strict):
            acc = None
            part = sig.prefix(need)
            for row in rows:
                # Rows are user arithmetic: a log/sqrt/division may go out of
                # domain; the resulting nan/inf is the honest value, not an error.
                with np.errstate(all="ignore"):
                    v: np.ndarray = np.asarray(evaluate(row, part.lookup), dtype=np.float64)
                if v.ndim == 0:
                    v = np.full(need, v)
                if boolean:
                    v = v > 0 if strict else v >= 0
                acc = v if acc is None else (np.logical_and if boolean else np.minimum)(acc, v)
            if acc is None:  # an empty conjunction of rows
                return _eval(BoolConst(True), sig, boolean, need, known)
            # May be a view of the input (a bare variable row): nothing here
            # writes into a child's result, and the public entry points copy.
            return acc
        case Not(arg):
            r = _eval(arg, sig, boolean, need, known)
            return np.logical_not(r) if boolean else np.negative(r)
        case And(args) | Or(args):
            if not args:
                return _eval(BoolConst(isinstance(f, And)), sig, boolean, need, known)
            op = np.minimum if isinstance(f, And) else np.maximum
            acc = _eval(args[0], sig, boolean, need, known)
            for g in args[1:]:
                r = _eval(g, sig, boolean, need, known)
                acc = op(acc, r)
                del r
            return acc
        case Eventually(lo, hi, arg):
            r = _eval(arg, sig, boolean, need + hi, known)
            return _sliding(r, lo, hi, np.maximum)
        case Always(lo, hi, arg):
            r = _eval(arg, sig, boolean, need + hi, known)
            return _sliding(r, lo, hi, np.minimum)
        case Until(lo, hi, left, right):
            r1 = _eval(left, sig, boolean, need + hi, known)
            r2 = _eval(right, sig, boolean, need + hi, known)
            return _until(r1, r2, lo, hi)
    raise TypeError(f"not a core formula: {f!r}")


def _prepare(signals: Sequence[np.ndarray]) -> tuple[list[np.ndarray], int, tuple[int, ...]]:
    """``(float64 signals, T, broadcast batch shape)``, validated."""
    sigs = [np.asarray(s, dtype=np.float64) for s in signals]
    if not sigs:
        raise ValueError("at least one signal is needed (it fixes the number of samples T)")
    for q, s in enumerate(sigs):
        if s.ndim < 2:
            raise ValueError(f"signal {q} has shape {s.shape}; expected (*batch, T, nx)")
    Ts = {s.shape[-2] for s in sigs}
    if len(Ts) != 1:
        raise ValueError(f"signals have different numbers of samples: {sorted(Ts)}")
    try:
        batch = np.broadcast_shapes(*(s.shape[:-2] for s in sigs))
    except ValueError as exc:
        raise ValueError(
            f"signal batch shapes {[s.shape[:-2] for s in sigs]} do not broadcast"
        ) from exc
    return sigs, Ts.pop(), batch


def _evaluate_signals(f: Formula, signals: Sequence[np.ndarray], boolean: bool) -> np.ndarray:
    sigs, T, batch = _prepare(signals)
    d = depth(f)
    if T < d + 1:
        raise ValueError(f"formula depth {d} needs at least {d + 1} samples, got T = {T}")
    r = _eval(f, _Signals(sigs, T), boolean)
    return np.array(np.broadcast_to(r, batch + (T - d,)))


def robustness(f: Formula, signals: Sequence[np.ndarray]) -> np.ndarray:
    """Robustness of ``f`` at every ``t``: float array ``(*batch, T - depth(f))``.

    ``signals[q]`` (shape ``(*batch_q, T, nx)``) is the trace bound to prefix
    position ``q``; the batch shapes broadcast against each other, e.g.
    ``(n, 1, T, nx)`` and ``(1, n, T, nx)`` evaluate all ``n*n`` pairs.
    """
    return _evaluate_signals(f, signals, boolean=False)


def satisfaction(f: Formula, signals: Sequence[np.ndarray]) -> np.ndarray:
    """Boolean truth of ``f`` at every ``t``: bool array ``(*batch, T - depth(f))``.

    Exact Boolean semantics (not the sign of :func:`robustness`); arguments
    as for :func:`robustness`.
    """
    return _evaluate_signals(f, signals, boolean=True)


# ---------------------------------------------------------------------------
# Memory estimate (array elements), used to size trace-set chunks


def _allocates(e: Expr) -> int:
    return 0 if isinstance(e, (Const, Var)) else 1


def _expr_temps(e: Expr) -> int:
    """Peak number of atom-sized temporaries alive while numpy evaluates ``e``."""
    match e:
        case Const() | Var():
            return 0  # constants are scalars, variables are views
        case Unary(_, a):
            return max(_expr_temps(a), _allocates(a) + 1)
        case Binary(_, a, b):
            ha = _allocates(a)
            return max(_expr_temps(a), ha + _expr_temps(b), ha + _allocates(b) + 1)
    raise TypeError(f"not a core expression: {e!r}")


def _footprint(f: Formula, lens: Sequence[int], T: int) -> tuple[int, int, frozenset[int], int]:
    """``(peak elements, result elements, traces used, depth)`` of evaluating ``f``.

    ``lens[q]`` is the length of prefix position ``q``'s batch axis.  A rough
    but deliberately generous count of the arrays :func:`_eval` keeps alive at
    once (it follows the evaluation order there).
    """

    def batch(used: frozenset[int]) -> int:
        return math.prod(lens[q] for q in used)

    def window_cost(B: int, L: int, lo: int, hi: int) -> int:
        # padded copy, two scans (plus a reversed copy), output
        return 4 * B * (L - lo + hi - lo + 1)

    match f:
        case BoolConst():
            return T, T, frozenset(), 0
        case Atom(_, rows):
            used = traces_used(f)
            size = batch(used) * T
            temps = max((_expr_temps(r) for r in rows), default=0)
            return size * (temps + 3), size, used, 0
        case Not(a):
            p, s, u, d = _footprint(a, lens, T)
            return max(p, 2 * s), s, u, d
        case And(args) | Or(args):
            peak, acc, used, d = T, T, frozenset(), 0
            for i, g in enumerate(args):
                p, s, u, dg = _footprint(g, lens, T)
                used |= u
                d = max(d, dg)
                new = batch(used) * (T - d)
                held = acc if i else 0
                peak = max(peak, held + p, held + s + new)
                acc = new if i else s
            return peak, acc, used, d
        case Eventually(lo, hi, a) | Always(lo, hi, a):
            p, s, u, d = _footprint(a, lens, T)
            B, L = batch(u), T - d
            out = B * max(L - hi, 0)
            return max(p, s + window_cost(B, L, lo, hi) + out), out, u, d + hi
        case Until(lo, hi, left, right):
            p1, s1, u1, d1 = _footprint(left, lens, T)
            p2, s2, u2, d2 = _footprint(right, lens, T)
            u = u1 | u2
            B, L = batch(u), T - max(d1, d2)
            out = B * max(L - hi, 0)
            F = batch(u2) * max(L - hi, 0)
            scan = 7 * B * max(L - lo, 0)
            peak = max(
                p1,
                s1 + p2,
                s1 + s2 + window_cost(batch(u2), L, lo, hi) + F,
                s1 + s2 + F + scan,
            )
            return peak, out, u, max(d1, d2) + hi
    raise TypeError(f"not a core formula: {f!r}")


# ---------------------------------------------------------------------------
# Trace sets


class ChoiceRole(Word):
    """Why a quantifier's trace is on the critical path."""

    WITNESS = "witness"  # an exists that holds: a satisfying trace
    BEST = "best"  # an exists that fails: the most robust trace
    WORST = "worst"  # a forall that holds: the least robust trace
    COUNTEREXAMPLE = "counterexample"  # a forall that fails: a violating trace


@dataclass(frozen=True)
class Choice:
    """The trace chosen for one quantifier on the critical path.

    ``role``: ``'witness'`` (an exists that holds: a satisfying trace),
    ``'best'`` (an exists that fails: the most robust trace), ``'worst'`` (a
    forall that holds: the least robust trace), ``'counterexample'`` (a forall
    that fails: a violating trace).
    """

    quantifier: Quantifier
    trace: int
    role: ChoiceRole


@dataclass(frozen=True)
class TraceSetResult:
    """The quantified formula over a finite trace set, with the critical choices."""

    robustness: float
    satisfied: bool
    choices: tuple[Choice, ...]


def _quantify(kind: QuantifierKind, R: np.ndarray, B: np.ndarray, axis: int = 0):
    """``(robustness, truth)`` reduced over ``axis`` by the quantifier ``kind``."""
    if kind is QuantifierKind.EXISTS:
        return R.max(axis=axis), B.any(axis=axis)
    return R.min(axis=axis), B.all(axis=axis)


def _choose(q: Quantifier, R: np.ndarray, B: np.ndarray) -> Choice:
    """The :class:`Choice` for quantifier ``q`` given its per-trace sub-results (lowest index on ties)."""
    # Filtering by the Boolean result (rather than by the sign of R) keeps the
    # choice right when robustness is 0 and when rows are nan.
    if q.kind is QuantifierKind.EXISTS:
        if B.any():
            idx = np.flatnonzero(B)
            return Choice(q, int(idx[np.argmax(R[idx])]), ChoiceRole.WITNESS)
        return Choice(q, int(np.argmax(R)), ChoiceRole.BEST)
    if B.all():
        return Choice(q, int(np.argmin(R)), ChoiceRole.WORST)
    idx = np.flatnonzero(~B)
    return Choice(q, int(idx[np.argmin(R[idx])]), ChoiceRole.COUNTEREXAMPLE)


class _TraceSet:
    """Chunked evaluation of a body over tuples of one trace set.

    ``m[q]`` is the length of prefix position ``q``'s axis: ``n``, or 1 for a
    position the body never mentions (its value does not depend on the trace,
    and a quantifier over a non-empty set of equal values is a no-op, so a
    size-1 axis reduces to the right value and the choice is trace 0).
    """

    def __init__(self, prefix: Sequence[Quantifier], body: Formula, traces: np.ndarray, budget: int):
        self.prefix = tuple(prefix)
        self.body = body
        self.traces = traces
        self.k = len(prefix)
        self.n, self.T = traces.shape[0], traces.shape[1]
        self.used = traces_used(body)
        self.m = [self.n if q in self.used else 1 for q in range(self.k)]
        self.budget = budget

    def _lens(self, fixed: tuple[int, ...], count: int) -> list[int]:
        l = len(fixed)
        return [1] * l + [count] * (l < self.k) + self.m[l + 1 :]

    def _cost(self, fixed: tuple[int, ...], count: int) -> int:
        lens = self._lens(fixed, count)
        peak = _footprint(self.body, lens, self.T)[0]
        return peak + 2 * math.prod(lens)  # plus the t = 0 grids kept

    def _max_chunk(self, fixed: tuple[int, ...]) -> int:
        """The largest chunk of position ``len(fixed)`` that fits the budget (0 if none)."""
        m = self.m[len(fixed)]
        if self._cost(fixed, m) <= self.budget:
            return m
        if self._cost(fixed, 1) > self.budget:
            return 0
        lo, hi = 1, m  # cost(lo) fits, cost(hi) does not
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if self._cost(fixed, mid) <= self.budget:
                lo = mid
            else:
                hi = mid
        return lo

    def grid(self, fixed: tuple[int, ...], start: int = 0, stop: int = 1):
        """``(R, B)`` of the body at ``t = 0``: shape ``(stop-start, m[l+1], ..., m[k-1])``.

        Positions ``< l = len(fixed)`` are the fixed traces, position ``l``
        ranges over ``start:stop``, later ones over everything (``()`` when
        every position is fixed).
        """
        l, k = len(fixed), self.k
        sigs: list[np.ndarray | None] = []
        shape: list[int] = []
        for q in range(k):
            if q < l:
                sl = slice(fixed[q], fixed[q] + 1)
            elif q == l:
                sl = slice(start, stop)
            else:
                sl = slice(0, self.n)
            length = sl.stop - sl.start
            if q not in self.used:
                length = 1
                sigs.append(None)  # never looked up: the body does not use q
            else:
                # Trace axis at batch position q: (1, .., len, .., 1, T, nx).
                sub = self.traces[sl]
                sigs.append(sub.reshape((1,) * q + (length,) + (1,) * (k - q - 1) + sub.shape[1:]))
            shape.append(length)
        sig = _Signals(sigs, self.T)
        R = np.array(np.broadcast_to(_eval(self.body, sig, False, 1)[..., 0], tuple(shape))).reshape(tuple(shape[l:]))
        # Where the robustness is neither 0 nor nan its sign is the truth value (min, max and
        # negation preserve 'r > 0 => true, r < 0 => false' from the atoms up), so the exact
        # Boolean pass is only needed for grids with a boundary case or an undefined value.
        if np.isnan(R).any() or (R == 0).any():
            B = np.array(np.broadcast_to(_eval(self.body, sig, True, 1)[..., 0], tuple(shape)))
            B = B.reshape(tuple(shape[l:]))
        else:
            B = R > 0
        return R, B

    def reduce_inner(self, R: np.ndarray, B: np.ndarray, l: int):
        """Per-trace sub-results of position ``l``: reduce axes ``l+1 .. k-1``, innermost first."""
        for q in range(self.k - 1, l, -1):
            R, B = _quantify(self.prefix[q].kind, R, B, axis=q - l)
        return R, B

    def vector(self, fixed: tuple[int, ...], lo: int = 0, hi: int | None = None):
        """``(R, B, grid)``: sub-results for traces ``lo:hi`` (default all) of position ``len(fixed)``.

        ``grid`` is the whole remaining ``(R, B)`` grid when it was computed in
        one piece (so deeper choices need no re-evaluation), else ``None``.
        """
        l = len(fixed)
        hi = self.m[l] if hi is None else hi
        m = hi - lo
        c = self._max_chunk(fixed)
        if c >= m:
            R, B = self.grid(fixed, lo, hi)
            Rv, Bv = self.reduce_inner(R, B, l)
            return Rv, Bv, (R, B)
        Rv = np.empty(m)
        Bv = np.empty(m, dtype=bool)
        if c >= 1:
            for start in range(lo, hi, c):
                stop = min(start + c, hi)
                R, B = self.grid(fixed, start, stop)
                Rv[start - lo:stop - lo], Bv[start - lo:stop - lo] = self.reduce_inner(R, B, l)
                del R, B
        else:  # even one trace of this position is too big: split the next one
            for i in range(lo, hi):
                Rv[i - lo], Bv[i - lo] = self.value(fixed + (i,))
        return Rv, Bv, None

    def value(self, fixed: tuple[int, ...]):
        """``(robustness, truth)`` of the quantifiers from ``len(fixed)`` on, outer traces fixed."""
        l = len(fixed)
        if l == self.k:
            return self.grid(fixed)
        Rv, Bv, _ = self.vector(fixed)
        return _quantify(self.prefix[l].kind, Rv, Bv)


# ---------------------------------------------------------------------------
# Branch and bound over the quantifier nest

_EXACT, _ABOVE, _BELOW = 0, 1, 2
_FLIP = {_EXACT: _EXACT, _ABOVE: _BELOW, _BELOW: _ABOVE}


class _Fallback(Exception):
    """A tuple's robustness is nan: the search's order arguments do not hold, evaluate every tuple."""


class _Search:
    """Alpha-beta search over the quantifier nest, exact in robustness, truth and choices.

    A node fixes the traces of positions ``< l``; its value is the quantifier
    reduction of its children's values.  Values are pairs ``(B, R)`` ordered
    lexicographically: exists takes the largest, forall the smallest, and the
    lowest index wins ties -- exactly :func:`_choose`'s rule (truth implies
    ``R >= 0``, falsity ``R <= 0``, so the largest pair has the largest ``R``
    and ``any`` of the truths).  Each node is searched in a closed window
    ``[alpha, beta]`` of robustness and returns the exact value (with its
    critical path) if its ``R`` lies in the window, else only which side it is
    on.  A child is skipped only when its bound shows its ``R`` strictly worse
    than a value already found (or than the window), so every tie is still
    evaluated and resolved by the same rule as the full grid.

    The last position is evaluated in blocks of candidates, best bound first;
    the blocks stay small (cache-sized, and within the memory budget), and the
    signals of subformulas that read one trace only are computed once per
    trace for the whole search.
    """

    BLOCK_FIRST = 64
    BLOCK_MAX = 4096
    # An inner node whose grid needs at most this many array elements (_TraceSet._cost) is
    # evaluated as one grid (_whole): below that, the search's Python calls cost more than the
    # tuples they may skip (13 foralls over 3 traces, every set searched: 0.3 s so, over 60 s node
    # by node).
    GRID_ELEMENTS = 2**15

    def __init__(self, prefix, body, traces: np.ndarray, budget: int, bounds, first: range | None = None):
        self.first = None if first is None else np.arange(first.start, first.stop)  # the outer candidates
        self.kinds = [q.kind for q in prefix]
        self.body = body
        self.traces = traces
        self.k = len(prefix)
        self.n, self.T = traces.shape[0], traces.shape[1]
        used = traces_used(body)
        self.used = used
        self.m = [self.n if q in used else 1 for q in range(self.k)]
        self.bounds = bounds
        self.single: dict[int, int] = {}  # id(subformula) -> its one position
        self._index_single(body)
        self.cache: dict[tuple[int, int, bool], np.ndarray] = {}
        self.block_max = self._block_max(budget)
        self.budget = budget
        self.grids = _TraceSet(prefix, body, traces, budget)
        self.small: dict[tuple[int, int], bool] = {}  # (position, candidates) -> evaluated whole
        self.last_leaf: int | None = None  # the trace the last leaf chose (tried first in the next)
        self.evaluated = 0  # tuples whose body was evaluated (the work pruning saves)
        self.nodes = 0  # calls of node (the search's own overhead)

    def _index_single(self, f: Formula) -> frozenset[int]:
        match f:
            case BoolConst():
                u: frozenset[int] = frozenset()
            case Atom():
                u = traces_used(f)
            case Not(a) | Eventually(_, _, a) | Always(_, _, a):
                u = self._index_single(a)
            case And(args) | Or(args):
                u = frozenset().union(*(self._index_single(g) for g in args))
            case Until(_, _, a, b):
                u = self._index_single(a) | self._index_single(b)
            case _:
                raise TypeError(f"not a core formula: {f!r}")
        if len(u) == 1:
            self.single[id(f)] = next(iter(u))
        return u

    def _block_max(self, budget: int) -> int:
        lens = [1] * (self.k - 1) + [1]
        best = 1
        c = 1
        while c <= self.BLOCK_MAX:
            lens[-1] = c
            if _footprint(self.body, lens, self.T)[0] + 4 * c > budget:
                break
            best = c
            c *= 2
        return best

    # -- exact values of the last position

    def _known(self, sel):
        def known(f, need, boolean):
            q = self.single.get(id(f))
            if q is None:
                return None
            key = (id(f), need, boolean)
            sig = self.cache.get(key)
            if sig is None:
                sigs: list[np.ndarray | None] = [None] * self.k
                sigs[q] = self.traces
                sig = np.broadcast_to(_eval(f, _Signals(sigs, self.T), boolean, need), (self.n, need))
                self.cache[key] = sig
            s = sel[q]
            return sig[s] if isinstance(s, np.ndarray) else sig[s : s + 1]

        return known

    def _run_body(self, fixed: tuple[int, ...], idx: np.ndarray, boolean: bool) -> np.ndarray:
        sel = list(fixed) + [idx]
        sigs: list[np.ndarray | None] = []
        for q in range(self.k):
            if q not in self.used:
                sigs.append(None)
            elif q < len(fixed):
                sigs.append(self.traces[fixed[q] : fixed[q] + 1])
            else:
                sigs.append(self.traces[idx])
        r = _eval(self.body, _Signals(sigs, self.T), boolean, 1, self._known(sel))[..., 0]
        return np.broadcast_to(r, idx.shape)

    def exact(self, fixed: tuple[int, ...], idx: np.ndarray):
        """``(R, B)`` of the body at ``t = 0`` for the tuples ``fixed + (i,)``, ``i`` in ``idx``."""
        self.evaluated += idx.size
        R = np.array(self._run_body(fixed, idx, False))
        if np.isnan(R).any():
            raise _Fallback
        B = R > 0
        zero = R == 0  # the sign decides everywhere else (see _TraceSet.grid)
        if zero.any():
            B[zero] = self._run_body(fixed, idx[zero], True)
        return R, B

    # -- the search

    def node(self, l: int, fixed: tuple[int, ...], alpha: float, beta: float, open_lo: bool = False,
             open_hi: bool = False):
        """``(status, R, B, path)``: the exact value and critical path if ``alpha <= R <= beta``.

        ``open_lo`` / ``open_hi``: the caller does not need a value equal to that end (it would
        keep what it has: the value ties one it found at a lower index), so ``R == alpha`` may be
        answered as below and ``R == beta`` as above. The ties a search still evaluates are those
        that can change a choice: a lower index, or a robustness of 0, where the truth can differ.
        """
        self.nodes += 1
        s = 1.0 if self.kinds[l] is QuantifierKind.EXISTS else -1.0
        # Work in the maximising orientation: v = s*R, truth flipped for forall.
        a, b = (alpha, beta) if s > 0 else (-beta, -alpha)
        oa, ob = (open_lo, open_hi) if s > 0 else (open_hi, open_lo)
        cand = self.first if l == 0 and self.first is not None else np.arange(self.m[l])  # trace indices
        m = cand.size
        sel = list(fixed) + [cand] + [None] * (self.k - l - 1)
        lo, hi = self.bounds.bounds(sel)
        lo = np.broadcast_to(lo, (m,))
        hi = np.broadcast_to(hi, (m,))
        if l == self.k - 2 and m > 1 and self.k - 1 in self.used:
            lo, hi = self._witness_bounds(fixed, cand, lo, hi)
        up, dn = (hi, lo) if s > 0 else (-lo, -hi)
        if (dn > b).any() or (ob and (dn >= b).any()):
            return self._status(_ABOVE, s)
        if l < self.k - 1 and self._small(l, m):
            return self._whole(l, fixed, cand, alpha, beta, open_lo, open_hi)
        best = None  # (key, R, B, path) with key = (truth, v, -index)
        if l == self.k - 1:
            best = self._leaf(fixed, s, a, b, up, cand, oa, ob)
            if best is _ABOVE:
                return self._status(_ABOVE, s)
        else:
            for j in np.argsort(-up, kind="stable"):
                i = int(cand[j])
                if best is None or best[0][1] < a:
                    thr, strict = a, oa
                else:  # a child tying the best only matters at a lower index, or at 0 (its truth)
                    thr, strict = best[0][1], best[0][1] != 0 and i > -best[0][2]
                if up[j] < thr:
                    break
                if strict and up[j] == thr:
                    continue
                ca, cb, lo_open, hi_open = (thr, b, strict, ob) if s > 0 else (-b, -thr, ob, strict)
                st, R, B, path = self.node(l + 1, fixed + (i,), ca, cb, lo_open, hi_open)
                st = st if s > 0 else _FLIP[st]
                if st == _ABOVE:
                    return self._status(_ABOVE, s)
                if st == _BELOW:
                    continue
                key = (bool(B) if s > 0 else not B, s * R, -i)
                if best is None or key > best[0]:
                    best = (key, R, B, (i,) + path)
        if best is None or best[0][1] < a or (oa and best[0][1] == a):
            return self._status(_BELOW, s)
        return _EXACT, best[1], best[2], best[3]

    def _witness_bounds(self, fixed: tuple[int, ...], cand: np.ndarray, lo: np.ndarray, hi: np.ndarray):
        """``lo, hi`` of the children of a node one above the last position, tightened by real tuples.

        A child ``i`` quantifies the last position: an exists is at least, a forall at most, the
        body at any one choice of it. The choices tried, for every ``i`` at once: the child's own
        trace (``exists c`` of ``c.x - a.x``-like bodies is often decided by ``c = a``), the fixed
        traces, and the last leaf's choice. Exact values of tuples, so sound bounds.
        """
        k = self.k
        options: list[np.ndarray] = [self.traces[cand]]  # the diagonal: the last position = the child's trace
        options += [self.traces[t : t + 1] for t in dict.fromkeys(fixed)]
        if self.last_leaf is not None:
            options.append(self.traces[self.last_leaf : self.last_leaf + 1])
        values = []
        for last in options:
            sigs: list[np.ndarray | None] = []
            for q in range(k):
                if q not in self.used:
                    sigs.append(None)
                elif q < k - 2:
                    sigs.append(self.traces[fixed[q] : fixed[q] + 1])
                elif q == k - 2:
                    sigs.append(self.traces[cand])
                else:
                    sigs.append(last)
            r = np.broadcast_to(_eval(self.body, _Signals(sigs, self.T), False, 1)[..., 0], (cand.size,))
            self.evaluated += cand.size
            values.append(r)
        got = np.max(values, axis=0) if self.kinds[k - 1] is QuantifierKind.EXISTS else np.min(values, axis=0)
        if np.isnan(got).any():
            return lo, hi  # a nan orders nothing: the search falls back on its own
        if self.kinds[k - 1] is QuantifierKind.EXISTS:
            return np.maximum(lo, got), hi
        return lo, np.minimum(hi, got)

    def _hints(self, fixed: tuple[int, ...], cand: np.ndarray, rest: np.ndarray) -> np.ndarray:
        """The positions in ``rest`` (of ``cand``) of the fixed traces and of the last leaf's choice."""
        if cand.size <= 1 or not rest.size:
            return rest[:0]
        wanted = set(fixed)
        if self.last_leaf is not None:
            wanted.add(self.last_leaf)
        start = int(cand[0])
        if int(cand[-1]) - start + 1 != cand.size:  # not a contiguous range: look the traces up
            return rest[np.isin(cand[rest], list(wanted))]
        pos = np.array(sorted(t - start for t in wanted if 0 <= t - start < cand.size), dtype=rest.dtype)
        live = np.zeros(cand.size, dtype=bool)
        live[rest] = True
        return pos[live[pos]]

    def _small(self, l: int, m: int) -> bool:
        """Whether a node of position ``l`` with ``m`` candidates is evaluated whole (by its grid's
        size, which depends on ``l`` and ``m`` only: computed once for each)."""
        key = (l, m)
        small = self.small.get(key)
        if small is None:
            small = self.small[key] = self.grids._cost((0,) * l, m) <= min(self.GRID_ELEMENTS, self.budget)
        return small

    def _whole(self, l: int, fixed: tuple[int, ...], cand: np.ndarray, alpha: float, beta: float,
               open_lo: bool = False, open_hi: bool = False):
        """:meth:`node` from the grid of every tuple below it, the choices made by :func:`_choose`.

        Exact at every level, and the same value and path as the search's: both take the extreme
        pair (truth first) and the lowest index on ties.  ``cand`` is a contiguous range.
        """
        start = int(cand[0])
        R, B = self.grids.grid(fixed, start, start + cand.size)
        self.evaluated += R.size
        if np.isnan(R).any():
            raise _Fallback
        top = None
        path = []
        for q in range(l, self.k):
            Rv, Bv = self.grids.reduce_inner(R, B, q)
            if top is None:
                top = _quantify(self.kinds[q], Rv, Bv)
            i = _choose(self.grids.prefix[q], Rv, Bv).trace
            path.append(i)
            R, B = R[i], B[i]
        assert top is not None  # node's level l is below k: the loop ran
        R0, B0 = float(top[0]), bool(top[1])
        if R0 < alpha or (open_lo and R0 == alpha):
            return _BELOW, None, None, ()
        if R0 > beta or (open_hi and R0 == beta):
            return _ABOVE, None, None, ()
        return _EXACT, R0, B0, (path[0] + start,) + tuple(path[1:])

    @staticmethod
    def _status(st, s):
        return (st if s > 0 else _FLIP[st]), None, None, ()

    def _leaf(self, fixed, s, a, b, up, cand, oa: bool = False, ob: bool = False):
        """The best child of a last-position node (maximising orientation), or ``_ABOVE``.

        ``up`` is the bound of each candidate of ``cand`` (trace indices, increasing); ``oa`` / ``ob``:
        a value equal to ``a`` / ``b`` is not needed (:meth:`node`)."""
        best = None
        rest = np.flatnonzero(up > a if oa else up >= a)
        size = self.BLOCK_FIRST
        # The first block has the likeliest deciders beside the best bounds: the outer positions' own
        # traces (a tuple that repeats a trace often reaches the bound: c = a in 'forall a. exists c.
        # a.x - c.x <= d') and the last leaf's choice. Any order gives the same answer.
        hints = self._hints(fixed, cand, rest)
        if hints.size and rest.size > hints.size:
            taken = np.zeros(cand.size, dtype=bool)
            taken[hints] = True
            others = rest[~taken[rest]]
            c = min(max(self.BLOCK_FIRST - hints.size, 1), others.size)
            part = np.argpartition(-up[others], c - 1)[:c] if others.size > c else np.arange(others.size)
            first = np.concatenate([hints, others[part]])
            rest = np.delete(others, part)
        else:
            first = None
        while rest.size or first is not None:
            c = min(size, self.block_max)
            if first is not None:
                block, first = first, None
            elif rest.size > c:
                part = np.argpartition(-up[rest], c - 1)[:c]
                block, rest = rest[part], np.delete(rest, part)
            else:
                block, rest = rest, rest[:0]
            R, B = self.exact(fixed, cand[block])
            v = s * R
            if (v > b).any() or (ob and (v >= b).any()):
                return _ABOVE
            t = B if s > 0 else ~B
            pool = np.flatnonzero(t) if t.any() else np.arange(block.size)
            top = v[pool].max()
            j = pool[v[pool] == top]
            j = j[np.argmin(block[j])]
            key = (bool(t[j]), float(v[j]), -int(cand[block[j]]))
            if best is None or key > best[0]:
                best = (key, float(R[j]), bool(B[j]), (int(cand[block[j]]),))
            self.last_leaf = best[3][0]
            top_v, top_i = best[0][1], -best[0][2]
            if top_v < a:
                rest = rest[up[rest] > a] if oa else rest[up[rest] >= a]
            elif top_v == 0:  # a tie at 0 may differ in truth: keep it
                rest = rest[up[rest] >= top_v]
            else:  # a tie with the best only matters at a lower index
                rest = rest[(up[rest] > top_v) | ((up[rest] == top_v) & (cand[rest] < top_i))]
            size *= 4
        return best


# 'prune' evaluates a set whose whole grid needs at most this many array elements
# (_TraceSet._cost) as the grid.  The grid is faster there on the benchmark's formulas (2 traces
# x 300 of 100 steps, 3.4e7 elements: 0.023-0.039 s against the search's 0.025-0.060 s;
# 3 traces x 40, 2.4e7: 0.006 s against 0.024-0.051 s), and where bounds would have pruned
# nearly everything it loses a few hundredths of a second at most.
SEARCH_FROM = 2**26


def _trace_set_arguments(prefix: Sequence[Quantifier], body: Formula, traces) -> np.ndarray:
    """``traces`` as a float64 ``(n, T, nx)`` array, refused (ValueError) unless the prefix, the body and
    the traces fit: at least one trace, known quantifier kinds, enough samples, no position past the prefix."""
    traces = np.asarray(traces, dtype=np.float64)
    if traces.ndim != 3:
        raise ValueError(f"traces must have shape (n, T, nx), got {traces.shape}")
    n, T, _ = traces.shape
    if n == 0:
        raise ValueError("the trace set is empty: quantifiers need at least one trace")
    for q in prefix:
        if not isinstance(q.kind, QuantifierKind):
            raise ValueError(f"unknown quantifier kind {q.kind!r}: expected a core.QuantifierKind")
    d = depth(body)
    if T - 1 < d:
        raise ValueError(f"formula depth {d} needs traces of at least {d + 1} samples, got T = {T}")
    used = traces_used(body)
    if used and max(used) >= len(prefix):
        raise ValueError(
            f"the body refers to trace position {max(used)}, but the prefix has only "
            f"{len(prefix)} quantifier(s)"
        )
    return traces


def evaluate_trace_set(
    prefix: Sequence[Quantifier],
    body: Formula,
    traces: np.ndarray,
    *,
    memory_budget: int = 2**27,
    outer: range | None = None,
    method: str = "prune",
) -> TraceSetResult:
    """Robustness, truth and critical choices of ``prefix . body`` over a finite trace set.

    ``traces`` has shape ``(n, T, nx)``; every quantifier ranges over all ``n``
    traces (a tuple may repeat a trace).  Quantifiers reduce innermost first:
    exists is max / any, forall is min / all.  The body is evaluated over the
    whole tuple grid by broadcasting, in chunks of the outermost positions so
    that about ``memory_budget`` array elements at most are alive at once
    (never less than one tuple); min and max are exact, so the chunked result
    is identical to the unchunked one.

    ``outer`` (a range of trace indices, step 1) restricts the outermost
    quantifier to those traces, the others still range over all ``n``: the
    pieces of a distributed evaluation (``hypercheck.cli.distributed``), whose
    choices index the whole set.  A body that never mentions the outermost
    position does not depend on its trace, so there ``outer`` changes nothing.

    ``method='prune'`` (the default) searches the quantifier nest with
    per-trace bounds (:mod:`.bounds`), evaluating only the tuples that may
    decide the result; ``method='grid'`` evaluates every tuple.  Both give the
    same robustness, truth and choices (ties go to the lowest index).  The
    search needs finite traces and a robustness that is never nan; otherwise
    it falls back to the grid by itself, as it does for a set whose grid is
    small (:data:`SEARCH_FROM` elements), and for the subtrees of the nest
    whose grid is smaller still (:attr:`_Search.GRID_ELEMENTS`).
    """
    if method not in ("prune", "grid"):
        raise ValueError(f"unknown method {method!r}: expected 'prune' or 'grid'")
    traces = _trace_set_arguments(prefix, body, traces)
    n = traces.shape[0]
    d = depth(body)
    used = traces_used(body)
    if outer is not None and not (outer.step == 1 and 0 <= outer.start < outer.stop <= n):
        raise ValueError(f"outer must be a non-empty range of step 1 within 0..{n}, got {outer}")
    # The value at t = 0 looks at samples 0 .. depth only.
    ts = _TraceSet(prefix, body, np.ascontiguousarray(traces[:, : d + 1]), memory_budget)
    lo = 0 if outer is None or 0 not in used else outer.start
    hi = None if outer is None or 0 not in used else outer.stop

    if not prefix:
        R, B = ts.grid(())
        return TraceSetResult(float(R), bool(B), ())
    count = (ts.m[0] if hi is None else hi) - lo
    if method == "prune" and ts._cost((), count) > SEARCH_FROM and np.isfinite(ts.traces).all():
        result = _search_trace_set(ts, memory_budget, None if hi is None else range(lo, hi))
        if result is not None:
            return result

    choices: list[Choice] = []
    fixed: tuple[int, ...] = ()
    sub = None  # the remaining (R, B) grid, when it is already in memory
    top = None
    for l, q in enumerate(prefix):
        if sub is not None:
            Rv, Bv = ts.reduce_inner(sub[0], sub[1], l)
        else:
            Rv, Bv, sub = ts.vector(fixed, lo, hi) if l == 0 else ts.vector(fixed)
        if top is None:
            top = _quantify(q.kind, Rv, Bv)
        c = _choose(q, Rv, Bv)
        if sub is not None:
            sub = (sub[0][c.trace], sub[1][c.trace])
        if l == 0 and lo:
            c = Choice(q, c.trace + lo, c.role)  # Rv and the grid start at trace lo
        choices.append(c)
        fixed += (c.trace,)
    assert top is not None  # the prefix is not empty (returned above): the loop ran
    return TraceSetResult(float(top[0]), bool(top[1]), tuple(choices))


def _search_trace_set(ts: _TraceSet, budget: int, first: range | None = None) -> TraceSetResult | None:
    """The trace-set result by :class:`_Search` (the outermost position over ``first`` only, when given),
    or ``None`` when only the full grid can give it."""
    try:
        bounds = TupleBounds(ts.body, ts.traces)
        search = _Search(ts.prefix, ts.body, ts.traces, budget, bounds, first)
        st, R, B, path = search.node(0, (), -np.inf, np.inf)
    except (Unsupported, _Fallback):
        return None
    assert st == _EXACT, "the root's window is the whole line"
    # Each node on the critical path has its chosen child's value, so every
    # level sees the same truth B: that decides the roles, as in _choose.
    E, A = QuantifierKind.EXISTS, QuantifierKind.FORALL
    roles = {(E, True): ChoiceRole.WITNESS, (E, False): ChoiceRole.BEST,
             (A, True): ChoiceRole.WORST, (A, False): ChoiceRole.COUNTEREXAMPLE}
    choices = tuple(Choice(q, i, roles[q.kind, bool(B)]) for q, i in zip(ts.prefix, path))
    return TraceSetResult(float(R), bool(B), choices)


# ---------------------------------------------------------------------------
# The robustness signal of a quantified formula

SIGNAL_MAX_VALUES = 2 * 10**9  # tuples x times a robustness signal may evaluate (each evaluated once)


class SignalTooLarge(ValueError):
    """A robustness signal over more tuples and times than :data:`SIGNAL_MAX_VALUES`."""


def trace_set_signal(prefix: Sequence[Quantifier], body: Formula, traces: np.ndarray, *,
                     memory_budget: int = 2**27, time_budget: int = 2**20) -> tuple[np.ndarray, np.ndarray]:
    """``(robustness, truth)`` of ``prefix . body`` at every ``t = 0 .. T-1-depth(body)``.

    At each ``t`` the quantifiers are taken over the traces' values at ``t``, innermost first
    (exists: max / any, forall: min / all), as :func:`evaluate_trace_set` takes them at 0: the
    body's signal over every tuple of traces, reduced. So the value at ``t = 0`` is that of
    :func:`evaluate_trace_set`, and for one quantifier over one trace the signal is the body's
    own (:func:`robustness`, :func:`satisfaction`). Unlike the value at 0, which prunes, every
    tuple is evaluated at every time: the work is ``n^k (T - depth)`` for ``k`` quantifiers whose
    positions the body uses, refused beyond :data:`SIGNAL_MAX_VALUES` (:class:`SignalTooLarge`).
    The outermost position the body uses is evaluated in chunks of about ``memory_budget`` array
    elements (at least one of its traces each), and time in spans of about ``time_budget``
    elements (at least four times the depth) that overlap by the depth; min and max are exact,
    and the signal at ``t`` reads the samples ``t .. t + depth`` alone, so the chunks give the
    unchunked result.
    """
    traces = _trace_set_arguments(prefix, body, traces)
    n, T, _ = traces.shape
    d = depth(body)
    k = len(prefix)
    used = traces_used(body)
    L = T - d
    m = [n if q in used else 1 for q in range(k)]
    values = math.prod(m) * L
    if values > SIGNAL_MAX_VALUES:
        raise SignalTooLarge(
            f"the robustness signal needs the formula at {L:,} times over {math.prod(m):,} tuples of traces"
            f" ({values:.3g} values, more than {SIGNAL_MAX_VALUES:.0e})")

    first = min(used) if used else None  # the position evaluated in chunks: the outermost one used

    def evaluate(sl: slice | None, ts: slice) -> tuple[np.ndarray, np.ndarray]:
        """The signal at the times ``ts`` leaves room for (its samples, less the depth), over the traces ``sl``."""
        sigs: list[np.ndarray | None] = []
        shape: list[int] = []
        for q in range(k):
            if q not in used:
                sigs.append(None)
                shape.append(1)
                continue
            sub = (traces[sl] if q == first and sl is not None else traces)[:, ts]
            sigs.append(sub.reshape((1,) * q + (len(sub),) + (1,) * (k - q - 1) + sub.shape[1:]))
            shape.append(len(sub))
        Tc = ts.stop - ts.start
        sig = _Signals(sigs, Tc)
        R = reduce(_eval(body, sig, False), shape, Tc - d, np.max, np.min)
        R = np.asarray(R, dtype=np.float64)
        # Where the robustness is neither 0 nor nan its sign is the truth (min, max and negation keep
        # 'r > 0 => true, r < 0 => false' from the atoms up, quantifiers included): the exact Boolean
        # pass runs only for a signal with a boundary case or an undefined value. (A nan makes the
        # sum nan, and so, harmlessly, do +inf and -inf together: one pass without a temporary.)
        if not (R == 0).any() and not np.isnan(R.sum()):
            return R, R > 0
        B = reduce(_eval(body, sig, True), shape, Tc - d, np.any, np.all)
        return R, np.asarray(B, dtype=bool)

    def reduce(values: np.ndarray, shape: list[int], length: int, exists, forall) -> np.ndarray:
        """The quantifiers over the tuple axes, innermost first; an axis of length 1 is dropped, not reduced."""
        V = np.broadcast_to(values, tuple(shape) + (length,))
        for q in range(k - 1, -1, -1):
            V = V[(slice(None),) * q + (0,)] if V.shape[q] == 1 else (
                exists if prefix[q].kind is QuantifierKind.EXISTS else forall)(V, axis=q)
        return V

    if first is None:
        R, B = evaluate(None, slice(0, T))
        return np.array(np.broadcast_to(R, (L,))), np.array(np.broadcast_to(B, (L,)))
    # Chunks of the outermost position used (the positions outside it are unused: their axes have
    # length 1), so its quantifier combines the chunks. At least one of its traces per chunk. And
    # chunks of time: the signal at t reads the samples t .. t + depth alone (every operator looks
    # ahead, boundedly), so times t0 .. t1 - 1 come from the samples t0 .. t1 - 1 + depth, and a
    # chunk overlaps the next by the depth. A chunk is at least four times the depth long, so the
    # overlap costs less than a quarter more work.
    per_trace = max(1, _footprint(body, [1 if q == first else m[q] for q in range(k)], T)[0])
    chunk = max(1, min(n, memory_budget // per_trace))
    per_time = max(1, _footprint(body, [chunk if q == first else m[q] for q in range(k)], T)[0] // T)
    span = max(4 * (d + 1), time_budget // per_time)
    R_all = np.empty(L) if span < L else None
    B_all = np.empty(L, dtype=bool) if span < L else None
    for t0 in range(0, L, span):
        t1 = min(L, t0 + span)
        R = B = None
        for start in range(0, n, chunk):
            r, b = evaluate(slice(start, start + chunk), slice(t0, t1 + d))
            if R is None:
                R, B = r, b
            elif prefix[first].kind is QuantifierKind.EXISTS:
                R, B = np.maximum(R, r), B | b
            else:
                R, B = np.minimum(R, r), B & b
        assert R is not None and B is not None
        if R_all is None:  # one span: the whole signal (a copy where it is the traces' own memory)
            R, B = (np.array(v) if np.may_share_memory(v, traces) else np.ascontiguousarray(v) for v in (R, B))
            return R, B
        R_all[t0:t1], B_all[t0:t1] = R, B
    return R_all, B_all
