"""Stage 3: the robustness margin variables, and every atom row as a big-M row against its margin.

Robustness is a margin variable ``rho``: every atom row must be ``>= rho`` when
its indicator is 1.  Each row's big-M is its own: the margin's upper bound minus
the row's lower bound over the variable bounds.  Rows that always hold are
dropped; rows that can never reach the margin force their indicator to 0.
"""

from __future__ import annotations

import numpy as np

from ...errors import EncodingError
from .context import INF_BOUND, ONE, SLACK, Context, Margins
from .formula import RowBlock


def add_margins(ctx: Context, blocks: list[RowBlock], margins: Margins) -> None:
    """The margin variables (group ``rho``, and ``rho_eq`` in split mode) and the big-M rows of ``blocks``."""
    b = ctx.builder
    eq_split = margins.mode == "split"
    boolean = margins.mode == "boolean"
    hi_all = [blk.hi for blk in blocks if not (eq_split and blk.equal) and (blk.strict or not boolean)]
    hi_eq = [blk.hi for blk in blocks if eq_split and blk.equal]
    lo_all = [blk.lo for blk in blocks]

    def top(arrs, default):
        vals = np.concatenate(arrs) if arrs else np.zeros(0)
        vals = vals[np.isfinite(vals) & (np.abs(vals) < INF_BOUND)]
        return float(vals.max()) if len(vals) else default

    rho_hi = max(top(hi_all, 1.0), 1e-6)
    if margins.cap is not None:
        rho_hi = min(rho_hi, margins.cap)
    rho_lo = min(-top([-x for x in lo_all], -1.0), -1e-6) if lo_all else -1.0
    r_floor = margins.region_floor
    rho = b.add_vars(1, r_floor if r_floor is not None else rho_lo, rho_hi, name="rho")
    rho_e = rho
    zero = b.add_vars(1, 0.0, 0.0, name="rho_zero") if boolean else None  # the non-strict rows' margin
    if eq_split and hi_eq:
        e_hi = max(top(hi_eq, 1.0), 1e-6)
        if margins.cap is not None:
            e_hi = min(e_hi, margins.cap)
        e_floor = margins.equal_floor
        rho_e = b.add_vars(1, e_floor if e_floor is not None else rho_lo, e_hi, name="rho_eq")
    for blk in blocks:
        m_var = rho_e if (eq_split and blk.equal) else rho
        if boolean and not blk.strict:
            m_var = zero
        m_lo, m_hi = b.bounds_of(m_var)
        m_lo, m_hi = float(m_lo[0]), float(m_hi[0])
        # Relative tolerance: the row bounds carry the rounding of interval arithmetic.
        impossible = blk.hi < m_lo - SLACK * (1.0 + np.abs(blk.hi) + np.abs(blk.const))
        if boolean and blk.strict and blk.cols.shape[1] == 0:
            impossible = impossible | (blk.const <= 0)  # a known value that is not > 0: the row fails
        if impossible.any():
            ctx.forbid(blk.ind[impossible], "a predicate cannot reach the required margin within the bounds")
        keep = (blk.lo < m_hi) & ~impossible  # rows that can fail under the margin's range
        if not keep.any():
            continue
        cols, vals, const = blk.cols[keep], blk.vals[keep], blk.const[keep]
        ind, lo = blk.ind[keep], blk.lo[keep]
        must = ind == ONE
        M = np.where(must, 0.0, m_hi - lo)
        b.note_big_m(M[~must])
        # sum c x - rho - M ind >= -const - M
        n = len(ind)
        cols = np.concatenate([cols, np.full((n, 1), m_var[0]), np.where(must, -1, ind)[:, None]], axis=1)
        vals = np.concatenate([vals, np.full((n, 1), -1.0), -M[:, None]], axis=1)
        b.add_rows(cols, vals, -const - M, np.inf)


def add_free_margin(ctx: Context, blocks: list[RowBlock], what: str) -> np.ndarray:
    """A margin variable ``r`` of its own for ``blocks`` (one subformula's rows), free in sign.

    Every row must be ``>= r`` where its indicator is 1, exactly as :func:`add_margins`
    does for the body, so every assignment of the indicators has ``r <= rho`` of the
    subformula, and ``max r`` is its robustness (linear dynamics, affine rows).  ``r`` ranges
    over ``[min lo, max hi]`` of the rows, which holds every value the robustness can take
    (a min/max of row values), so no plan is cut off; nothing is forced, so the subformula
    need not hold.  ``what`` names the term in errors.
    """
    b = ctx.builder
    lo_all = np.concatenate([blk.lo for blk in blocks])
    hi_all = np.concatenate([blk.hi for blk in blocks])
    if not len(lo_all):
        raise EncodingError(f"{what} in the objective has no predicate rows to measure")
    r_lo, r_hi = float(lo_all.min()), float(hi_all.max())
    if not (np.isfinite(r_lo) and np.isfinite(r_hi)) or max(abs(r_lo), abs(r_hi)) >= INF_BOUND:
        raise EncodingError(f"{what} in the objective needs the rows of its predicates bounded (give every"
                            " state it uses finite bounds)")
    r = b.add_vars(1, r_lo, r_hi)
    for blk in blocks:
        keep = blk.lo < r_hi  # a row at least r_hi everywhere holds for every r
        if not keep.any():
            continue
        cols, vals, const = blk.cols[keep], blk.vals[keep], blk.const[keep]
        ind, lo = blk.ind[keep], blk.lo[keep]
        must = ind == ONE
        M = np.where(must, 0.0, r_hi - lo)
        b.note_big_m(M[~must])
        # sum c x - r - M ind >= -const - M
        n = len(ind)
        cols = np.concatenate([cols, np.full((n, 1), r[0]), np.where(must, -1, ind)[:, None]], axis=1)
        vals = np.concatenate([vals, np.full((n, 1), -1.0), -M[:, None]], axis=1)
        b.add_rows(cols, vals, -const - M, np.inf)
    return r
