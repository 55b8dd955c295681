"""Per-trace bounds of a body's robustness at ``t = 0`` over tuples of a trace set.

For every atom occurrence, each row is split into per-trace parts: a row that
reads one prefix position is its own part; an affine row is a constant plus one
part per position (``sum c_v v`` over that position's variables).  For every
trace the part's minimum and maximum over the samples at which the occurrence
is examined (from the root's ``t = 0``: ``[sum of lo, sum of hi]`` of the
temporal operators above it) are computed once.  A tuple's bound of the row is
then the sum of its traces' part bounds, a free position contributing the hull
over all traces.  Rows of any other shape (a product of two positions, say) are
bounded by ``[-inf, inf]``.

The interval of a subformula holds its value at every time it is examined:
negation swaps and negates, ``And``/``Or`` and the temporal operators are
monotone (min, max over values inside the operands' intervals), and
``l U[a,b] r`` lies in ``[min(lo_l, lo_r), min(hi_l, hi_r)]`` (the ``t' = t+a``
term is at least ``min(l, r)`` there, and every term is at most both).

Rounding: a part sum is not computed in the order of the row's own expression,
so affine rows spanning several positions are widened by a bound on the
difference of the two float evaluations (a multiple of the unit roundoff times
the largest magnitude either can reach).  Rows of one position are evaluated
by the same expression as the monitor's, so their bounds are exact.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..core import Always, And, Atom, Binary, BoolConst, Eventually, Expr, Formula, Not, Or, Unary, Until, Var
from ..core.expr import evaluate, linear_form, variables

__all__ = ["TupleBounds", "Unsupported"]

_UNIT = 2.0**-53


class Unsupported(ValueError):
    """The bounds cannot be built (a part is not finite): evaluate every tuple instead."""


def _expr_nodes(e: Expr) -> int:
    match e:
        case Binary(_, a, b):
            return 1 + _expr_nodes(a) + _expr_nodes(b)
        case Unary(_, a):
            return 1 + _expr_nodes(a)
    return 1


def _magnitude(e: Expr, vmax) -> float:
    """An upper bound of ``|e|`` and of every intermediate of its evaluation (affine ``e``)."""
    if not variables(e):
        with np.errstate(all="ignore"):
            return abs(float(evaluate(e, lambda v: 0.0)))
    match e:
        case Var():
            return vmax(e)
        case Unary(_, a):  # affine with variables: only 'neg'
            return _magnitude(a, vmax)
        case Binary("+" | "-", a, b):
            return _magnitude(a, vmax) + _magnitude(b, vmax)
        case Binary("*", a, b):
            return _magnitude(a, vmax) * _magnitude(b, vmax)
        case Binary("/", a, b):
            return _magnitude(a, vmax) / _magnitude(b, vmax)
        case Binary("^", a, _):  # affine: the exponent is 1 (or 0, value 1)
            return max(_magnitude(a, vmax), 1.0)
    raise TypeError(f"not a core expression: {e!r}")


class _Part:
    """One position's part of a row: per-trace ``lo``/``hi`` arrays and their hull."""

    __slots__ = ("q", "lo", "hi", "lo_all", "hi_all")

    def __init__(self, q: int, values: np.ndarray):
        self.q = q
        self.lo = values.min(axis=1)
        self.hi = values.max(axis=1)
        if not (np.isfinite(self.lo).all() and np.isfinite(self.hi).all()):
            raise Unsupported("a row is not finite on some trace")
        self.lo_all = float(self.lo.min())
        self.hi_all = float(self.hi.max())

    def at(self, sel):
        s = sel[self.q]
        if s is None:
            return self.lo_all, self.hi_all
        return self.lo[s], self.hi[s]


class TupleBounds:
    """Bounds of ``body``'s robustness at ``t = 0`` for tuples with some positions fixed, some ranging.

    ``traces`` has shape ``(n, T, nx)`` with ``T > depth(body)``; every value
    finite.
    """

    def __init__(self, body: Formula, traces: np.ndarray):
        self.traces = traces
        self.root = self._compile(body, 0, 0)

    # -- building

    def _samples(self, v: Var, t0: int, t1: int) -> np.ndarray:
        return self.traces[:, t0 : t1 + 1, v.index]

    def _row(self, e: Expr, t0: int, t1: int):
        qs = {v.trace for v in variables(e)}
        if not qs:
            with np.errstate(all="ignore"):
                c = float(evaluate(e, lambda v: 0.0))
            return ("const", c) if not np.isnan(c) else ("unknown",)
        if len(qs) == 1:
            with np.errstate(all="ignore"):
                vals = np.asarray(evaluate(e, lambda v: self._samples(v, t0, t1)), dtype=np.float64)
            vals = np.broadcast_to(vals, (self.traces.shape[0], t1 - t0 + 1))
            return ("parts", 0.0, (_Part(qs.pop(), vals),), 0.0)  # type: ignore[arg-type]  # a formula's variables name their trace
        lf = linear_form(e)
        if lf is None:
            return ("unknown",)
        coefs, const = lf
        if not np.isfinite(const) or not all(np.isfinite(c) for c in coefs.values()):
            return ("unknown",)
        by_q: dict[int, np.ndarray] = {}
        scale = abs(const)
        for v, c in coefs.items():
            assert v.trace is not None  # a formula's variables name their trace
            x = self._samples(v, t0, t1)
            by_q[v.trace] = by_q.get(v.trace, 0.0) + c * x
            scale += abs(c) * float(np.abs(x).max())
        parts = tuple(_Part(q, np.broadcast_to(a, (self.traces.shape[0], t1 - t0 + 1))) for q, a in by_q.items())

        def vmax(v: Var) -> float:
            return float(np.abs(self._samples(v, t0, t1)).max())

        scale += _magnitude(e, vmax)
        margin = 4 * (_expr_nodes(e) + 2 * len(coefs) + 2) * _UNIT * scale
        if not np.isfinite(margin):
            return ("unknown",)
        return ("parts", const, parts, margin + 1e-300)

    def _compile(self, f: Formula, t0: int, t1: int):
        match f:
            case BoolConst(value):
                v = np.inf if value else -np.inf
                return ("const", v, v)
            case Atom(_, rows):
                if not rows:
                    return ("const", np.inf, np.inf)
                return ("atom", tuple(self._row(r, t0, t1) for r in rows))
            case Not(arg):
                return ("not", self._compile(arg, t0, t1))
            case And(args) | Or(args):
                if not args:
                    v = np.inf if isinstance(f, And) else -np.inf
                    return ("const", v, v)
                return ("and" if isinstance(f, And) else "or", tuple(self._compile(g, t0, t1) for g in args))
            case Eventually(lo, hi, arg) | Always(lo, hi, arg):
                return self._compile(arg, t0 + lo, t1 + hi)
            case Until(lo, hi, left, right):
                return ("until", self._compile(left, t0 + lo, t1 + hi), self._compile(right, t0 + lo, t1 + hi))
        raise TypeError(f"not a core formula: {f!r}")

    # -- evaluating

    def bounds(self, sel: Sequence[int | np.ndarray | None]):
        """``(lo, hi)`` of the robustness at ``t = 0``, broadcast over the index arrays in ``sel``.

        ``sel[q]`` is a trace index (position ``q`` fixed), an index array (one
        bound per entry; all arrays in ``sel`` broadcast together) or ``None``
        (position ``q`` ranges over every trace).
        """
        return self._bound(self.root, sel)

    def _bound(self, node, sel):
        tag = node[0]
        if tag == "const":
            return node[1], node[2]
        if tag == "atom":
            lo = hi = np.inf
            for row in node[1]:
                rlo, rhi = self._row_bound(row, sel)
                lo, hi = np.minimum(lo, rlo), np.minimum(hi, rhi)
            return lo, hi
        if tag == "not":
            lo, hi = self._bound(node[1], sel)
            return np.negative(hi), np.negative(lo)
        if tag in ("and", "or"):
            op = np.minimum if tag == "and" else np.maximum
            lo, hi = self._bound(node[1][0], sel)
            for g in node[1][1:]:
                glo, ghi = self._bound(g, sel)
                lo, hi = op(lo, glo), op(hi, ghi)
            return lo, hi
        if tag == "until":
            llo, lhi = self._bound(node[1], sel)
            rlo, rhi = self._bound(node[2], sel)
            return np.minimum(llo, rlo), np.minimum(lhi, rhi)
        raise AssertionError(tag)

    @staticmethod
    def _row_bound(row, sel):
        if row[0] == "const":
            return row[1], row[1]
        if row[0] == "unknown":
            return -np.inf, np.inf
        _, const, parts, margin = row
        lo = hi = const
        for p in parts:
            plo, phi = p.at(sel)
            lo = lo + plo
            hi = hi + phi
        if margin:
            lo = lo - margin
            hi = hi + margin
        return lo, hi
