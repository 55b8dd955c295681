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
from .formula import HullBlock, RowBlock


def _his(blk, boolean: bool) -> np.ndarray:
    """The upper ends of the rows of ``blk`` that are held against the margin variable (not the fixed 0)."""
    if isinstance(blk, HullBlock):
        return blk.hi[:, blk.strict | (not boolean)].reshape(-1)
    return blk.hi if (blk.strict or not boolean) else np.zeros(0)


def add_margins(ctx: Context, blocks: list[RowBlock | HullBlock], margins: Margins) -> None:
    """The margin variables (group ``rho``, and ``rho_eq`` in split mode) and the big-M rows of ``blocks``."""
    b = ctx.builder
    eq_split = margins.mode == "split"
    boolean = margins.mode == "boolean"
    hi_all = [_his(blk, boolean) for blk in blocks if not (eq_split and blk.equal)]
    hi_eq = [blk.hi for blk in blocks if eq_split and blk.equal]
    lo_all = [blk.lo.reshape(-1) for blk in blocks]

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
        if isinstance(blk, HullBlock):
            _hull_rows(ctx, blk, rho, blk.strict | (not boolean))
            continue
        m_var = rho_e if (eq_split and blk.equal) else rho
        if boolean and not blk.strict:
            assert zero is not None  # added above in boolean mode
            m_var = zero
        lo_arr, hi_arr = b.bounds_of(m_var)
        m_lo, m_hi = float(lo_arr[0]), float(hi_arr[0])
        # Relative tolerance: the row bounds carry the rounding of interval arithmetic.
        impossible = blk.hi < m_lo - SLACK * (1.0 + np.abs(blk.hi) + np.abs(blk.const))
        if boolean and blk.strict and blk.cols.shape[1] == 0:
            impossible = impossible | (blk.const <= 0)  # a known value that is not > 0: the row fails
        if impossible.any():
            ctx.forbid(blk.ind[impossible], "a predicate cannot reach the required margin within the bounds")
        _margin_rows(ctx, blk, (blk.lo < m_hi) & ~impossible, m_var, m_hi)  # rows that can fail in its range


def _margin_rows(ctx: Context, blk: RowBlock, keep: np.ndarray, m_var: np.ndarray, m_hi: float) -> None:
    """``row >= margin`` for the ``keep`` rows of ``blk``, each where its indicator is 1 (big-M elsewhere)."""
    if not keep.any():
        return
    b = ctx.builder
    cols, vals, const = blk.cols[keep], blk.vals[keep], blk.const[keep]
    ind, lo = blk.ind[keep], blk.lo[keep]
    must = ind == ONE
    M = np.where(must, 0.0, m_hi - lo)
    b.note_big_m(M[~must])
    # sum c x - margin - M ind >= -const - M
    n = len(ind)
    cols = np.concatenate([cols, np.full((n, 1), m_var[0]), np.where(must, -1, ind)[:, None]], axis=1)
    vals = np.concatenate([vals, np.full((n, 1), -1.0), -M[:, None]], axis=1)
    b.add_rows(cols, vals, -const - M, np.inf)


def add_free_margin(ctx: Context, blocks: list[RowBlock | HullBlock], what: str) -> np.ndarray:
    """A margin variable ``r`` of its own for ``blocks`` (one subformula's rows), free in sign.

    Every row must be ``>= r`` where its indicator is 1, exactly as :func:`add_margins`
    does for the body, so every assignment of the indicators has ``r <= rho`` of the
    subformula, and ``max r`` is its robustness (linear dynamics, affine rows).  ``r`` ranges
    over ``[min lo, max hi]`` of the rows, which holds every value the robustness can take
    (a min/max of row values), so no plan is cut off; nothing is forced, so the subformula
    need not hold.  ``what`` names the term in errors.
    """
    b = ctx.builder
    lo_all = np.concatenate([blk.lo.reshape(-1) for blk in blocks])
    hi_all = np.concatenate([blk.hi.reshape(-1) for blk in blocks])
    if not len(lo_all):
        raise EncodingError(f"{what} in the objective has no predicate rows to measure")
    r_lo, r_hi = float(lo_all.min()), float(hi_all.max())
    if not (np.isfinite(r_lo) and np.isfinite(r_hi)) or max(abs(r_lo), abs(r_hi)) >= INF_BOUND:
        raise EncodingError(f"{what} in the objective needs the rows of its predicates bounded (give every"
                            " state it uses finite bounds)")
    r = b.add_vars(1, r_lo, r_hi)
    for blk in blocks:
        if isinstance(blk, HullBlock):
            _hull_rows(ctx, blk, r, np.ones(len(blk.const), dtype=bool))
            continue
        _margin_rows(ctx, blk, blk.lo < r_hi, r, r_hi)  # a row at least r_hi everywhere holds for every r
    return r


def _hull_rows(ctx: Context, blk: HullBlock, m_var: np.ndarray, uses: np.ndarray) -> None:
    """The member rows of a union in the hull form, against the margin ``m_var`` split over the members.

    ``uses[r]``: row r is held against ``m_var`` (else against 0: a non-strict row in the
    Boolean semantics).  The margin is split as the states are, ``r_i`` within
    ``lam_i * [m_lo, m_hi]`` and ``m - sum_i r_i`` within ``(1 - ind) [m_lo, m_hi]``, written
    with ``r_i = m_lo lam_i + q_i``, ``0 <= q_i <= (m_hi - m_lo) lam_i`` (with ``sum lam_i =
    ind``: ``m - sum q_i`` within ``[m_lo, m_lo + (m_hi - m_lo)(1 - ind)]``), so where
    ``lam_j = 1`` (and ``ind`` = 1) ``q_j = m - m_lo`` and every row of member j,
    ``vals . xs_j + (const - m_lo) lam_j - q_j >= 0``, reads ``vals . x + const >= m``.  A member with a row that cannot reach its margin within the
    bounds is forced off; a row that always holds is implied by the copies' bounds and dropped.
    """
    b = ctx.builder
    m_lo, m_hi = (float(v[0]) for v in b.bounds_of(m_var))
    n, k = blk.lam.shape
    row_lo = np.where(uses, m_lo, 0.0)[None, :]
    row_hi = np.where(uses, m_hi, 0.0)[None, :]
    impossible = blk.hi < row_lo - SLACK * (1.0 + np.abs(blk.hi) + np.abs(blk.const)[None, :])
    if impossible.any():
        nn, rr = np.nonzero(impossible)
        ctx.forbid(np.unique(blk.lam[nn, blk.member[rr]]), "a predicate cannot reach the required margin within the bounds")
    keep = (blk.lo < row_hi) & ~impossible
    if not keep.any():
        return
    r_cols = None
    if (keep & uses[None, :]).any():
        # The margin's copies shifted by its lower end, r_i = m_lo lam_i + q_i with q_i in
        # [0, (m_hi - m_lo) lam_i]: the floor stays in m's own bound and in constants, never in
        # a row coefficient as small as the floor (1e-6, the solvers' tolerance).
        span = m_hi - m_lo
        r_cols = b.add_vars((n, k), 0.0, max(span, 0.0))
        must = blk.ind == ONE
        cols = np.concatenate([np.full((n, 1), m_var[0]), r_cols], axis=1)
        base = np.concatenate([np.ones((n, 1)), -np.ones((n, k))], axis=1)
        # ind = 1: m - sum q_i = m_lo; otherwise m - sum q_i in [m_lo, m_lo + (m_hi - m_lo)(1 - ind)]
        b.add_rows(cols[must], base[must], m_lo, m_lo)
        f = ~must
        b.add_rows(cols[f], base[f], m_lo, np.inf)
        b.add_rows(np.concatenate([cols[f], blk.ind[f, None]], axis=1),
                   np.concatenate([base[f], np.full((f.sum(), 1), span)], axis=1), -np.inf, m_hi)
        b.add_rows(np.stack([r_cols.reshape(-1), blk.lam.reshape(-1)], axis=1), np.array([1.0, -span]), -np.inf, 0.0)
    # vals . xs_i + (const - m_lo) lam_i - q_i >= 0 for every kept (request, row)
    nn, rr = np.nonzero(keep)
    mem = blk.member[rr]
    cp = blk.copy[rr]
    col_parts = [np.where(cp >= 0, blk.xs[nn[:, None], np.maximum(cp, 0)], -1), blk.lam[nn, mem][:, None]]
    val_parts = [blk.vals[rr], (blk.const[rr] - np.where(uses[rr], m_lo, 0.0))[:, None]]
    if r_cols is not None:
        col_parts.append(np.where(uses[rr], r_cols[nn, mem], -1)[:, None])
        val_parts.append(np.full((len(nn), 1), -1.0))
    b.add_rows(np.concatenate(col_parts, axis=1), np.concatenate(val_parts, axis=1), 0.0, np.inf)
