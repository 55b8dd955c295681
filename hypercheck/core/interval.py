"""Interval arithmetic over core expressions, rounded outward: enclosures that contain every true value.

``interval(e, lookup)`` gives ``(lo, hi)`` with ``lo <= e(v) <= hi`` for every
assignment of the variables within the intervals ``lookup(var)``; ``unary`` and
``binary`` are the per-operator rules (the relaxation of nonlinear dynamics uses
them node by node).  Results are widened by a few units in the last place, so a
rounding of the library functions never leaves a true value outside.  Where an
operator is undefined or unbounded over the interval (``log`` of a non-positive
number, ``tan`` across a pole, division by an interval containing 0) the
enclosure is infinite.  Everything is vectorised over numpy arrays.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from .expr import Binary, Const, Expr, Unary, Var

Interval = tuple[np.ndarray, np.ndarray]
_INF = np.inf


def _out(lo, hi, ulps: int = 2) -> Interval:
    """``[lo, hi]`` widened by ``ulps`` units in the last place each way (nan becomes unbounded)."""
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    for _ in range(ulps):
        lo = np.nextafter(lo, -_INF)
        hi = np.nextafter(hi, _INF)
    return np.where(np.isnan(lo), -_INF, lo), np.where(np.isnan(hi), _INF, hi)


def _sin(lo, hi) -> Interval:
    """The exact range of sin over [lo, hi] (a maximum where the interval holds pi/2 + 2k pi, and so on)."""
    with np.errstate(invalid="ignore"):
        s_lo, s_hi = np.sin(lo), np.sin(hi)
        r_lo, r_hi = np.minimum(s_lo, s_hi), np.maximum(s_lo, s_hi)
        # A maximum 1 at pi/2 + 2k pi, a minimum -1 at -pi/2 + 2k pi, inside the interval.
        k_max = np.ceil((lo - np.pi / 2) / (2 * np.pi))
        has_max = np.pi / 2 + 2 * np.pi * k_max <= hi
        k_min = np.ceil((lo + np.pi / 2) / (2 * np.pi))
        has_min = -np.pi / 2 + 2 * np.pi * k_min <= hi
        r_hi = np.where(has_max, 1.0, r_hi)
        r_lo = np.where(has_min, -1.0, r_lo)
        wide = ~np.isfinite(lo) | ~np.isfinite(hi) | (hi - lo >= 2 * np.pi)
    lo_o, hi_o = _out(np.where(wide, -1.0, r_lo), np.where(wide, 1.0, r_hi))
    return np.maximum(lo_o, -1.0), np.minimum(hi_o, 1.0)


def unary(op: str, lo, hi) -> Interval:
    """The enclosure of ``op`` over ``[lo, hi]``."""
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    with np.errstate(all="ignore"):
        if op == "neg":
            return -hi, -lo
        if op == "sin":
            return _sin(lo, hi)
        if op == "cos":
            # cos x = sin(x + pi/2); the shift is rounded outward first.
            s_lo, s_hi = _out(lo + np.pi / 2, hi + np.pi / 2)
            return _sin(s_lo, s_hi)
        if op == "tan":
            # Monotone between poles; a pole pi/2 + k pi inside the interval makes it unbounded.
            k = np.ceil((lo - np.pi / 2) / np.pi)
            pole = (np.pi / 2 + np.pi * k <= hi) | ~np.isfinite(lo) | ~np.isfinite(hi)
            t_lo, t_hi = _out(np.tan(lo), np.tan(hi))
            return np.where(pole, -_INF, t_lo), np.where(pole, _INF, t_hi)
        if op == "exp":
            e_lo, e_hi = _out(np.exp(lo), np.exp(hi))
            return np.maximum(e_lo, 0.0), e_hi
        if op == "log":
            l_lo, l_hi = _out(np.log(lo), np.log(hi))
            return np.where(lo > 0, l_lo, -_INF), np.where(hi > 0, l_hi, -_INF)
        if op == "sqrt":
            r_lo, r_hi = _out(np.sqrt(np.maximum(lo, 0.0)), np.sqrt(np.maximum(hi, 0.0)))
            # Wholly below the domain (hi < 0): undefined, so unbounded (a relaxation then refuses it).
            return np.where(hi < 0, -_INF, np.maximum(r_lo, 0.0)), np.where(hi < 0, _INF, r_hi)
        if op == "abs":
            a_lo = np.where(lo >= 0, lo, np.where(hi <= 0, -hi, 0.0))
            a_hi = np.maximum(np.abs(lo), np.abs(hi))
            return a_lo, a_hi
    raise ValueError(f"no interval rule for {op!r}")


def power(lo, hi, k: float) -> Interval:
    """The enclosure of ``x ** k`` over ``[lo, hi]`` for a constant exponent ``k``."""
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    with np.errstate(all="ignore"):
        if k == 0:
            return np.ones_like(lo), np.ones_like(hi)
        if float(k).is_integer():
            n = int(k)
            if n < 0:
                p_lo, p_hi = power(lo, hi, -n)
                return binary("/", np.ones_like(lo), np.ones_like(hi), p_lo, p_hi)
            a, b = lo ** n, hi ** n
            if n % 2:  # odd: monotone
                return _out(a, b)
            # even: smallest at the point of the interval nearest 0
            m_lo = np.where((lo <= 0) & (hi >= 0), 0.0, np.minimum(a, b))
            r_lo, r_hi = _out(m_lo, np.maximum(a, b))
            return np.maximum(r_lo, 0.0), r_hi
        # A fractional power is defined for x >= 0 only, monotone there.
        base_lo, base_hi = np.maximum(lo, 0.0), np.maximum(hi, 0.0)
        a, b = base_lo ** k, base_hi ** k
        r_lo, r_hi = _out(np.minimum(a, b), np.maximum(a, b))
        undefined = hi < 0
        return np.where(undefined, -_INF, np.maximum(r_lo, 0.0)), np.where(undefined, _INF, r_hi)


def binary(op: str, alo, ahi, blo, bhi) -> Interval:
    """The enclosure of ``a op b`` for ``a`` in ``[alo, ahi]`` and ``b`` in ``[blo, bhi]`` (not ``^``)."""
    alo, ahi, blo, bhi = (np.asarray(v, dtype=float) for v in (alo, ahi, blo, bhi))
    with np.errstate(all="ignore"):
        if op == "+":
            return _out(alo + blo, ahi + bhi, 1)
        if op == "-":
            return _out(alo - bhi, ahi - blo, 1)
        if op == "*":
            ps = np.stack([alo * blo, alo * bhi, ahi * blo, ahi * bhi])
            ps = np.where(np.isnan(ps), 0.0, ps)  # 0 * inf: the factor that is 0 is exactly 0
            return _out(ps.min(axis=0), ps.max(axis=0), 1)
        if op == "/":
            zero = (blo <= 0) & (bhi >= 0)
            r_lo, r_hi = _out(1.0 / bhi, 1.0 / blo, 1)
            q_lo, q_hi = binary("*", alo, ahi, r_lo, r_hi)
            return np.where(zero, -_INF, q_lo), np.where(zero, _INF, q_hi)
    raise ValueError(f"no interval rule for {op!r}")


def interval(e: Expr, lookup: Callable[[Var], Interval]) -> Interval:
    """An outward-rounded enclosure of ``e`` with every variable ``v`` in ``lookup(v)``."""
    match e:
        case Const(v):
            return np.asarray(float(v)), np.asarray(float(v))
        case Var():
            lo, hi = lookup(e)
            return np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
        case Unary(op, a):
            return unary(op, *interval(a, lookup))
        case Binary("^", a, Const(k)):
            return power(*interval(a, lookup), k)
        case Binary("^", a, b):
            # a ^ b = exp(b log a)
            la = unary("log", *interval(a, lookup))
            return unary("exp", *binary("*", *interval(b, lookup), *la))
        case Binary(op, a, b):
            return binary(op, *interval(a, lookup), *interval(b, lookup))
    raise TypeError(f"not a core expression: {e!r}")
