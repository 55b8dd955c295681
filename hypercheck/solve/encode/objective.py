"""Stage 4: the objective: the margin alone (phase 1), or the spec's objective over the decision traces."""

from __future__ import annotations

import numpy as np

from ... import core as C
from ...core.expr import linear_form
from ...errors import EncodingError
from ..problem import Decision, Instance
from .context import Context, Reference
from .convex import ConvexTerm, tangent_rows
from .dynamics import StateVars
from .formula import add_subformula
from .margins import add_free_margin


def add_objective(ctx: Context, objective: C.Objective | None, phase_one: bool, instance: Instance,
                  states: StateVars, horizon: int, reference: Reference | None = None) -> None:
    """Maximise the margin (phase 1, or no objective), else minimise ``objective``.

    Cost terms are measured on the decision traces of ``instance``; a term on a fixed
    trace is a constant and is left out.  ``robustness(phi)`` is a margin of its own over
    ``phi``'s rows at time 0 (:func:`_subformula_robustness`), linearised around
    ``reference`` like the body's rows.
    """
    b = ctx.builder
    rho = b.groups["rho"]
    if phase_one or objective is None:
        b.add_objective(rho, -1.0)
        return
    K = C.ObjectiveTermKind
    for term in objective.terms:
        if term.kind is K.ROBUSTNESS:
            if term.formula is not None:
                _subformula_robustness(ctx, term, instance, states, reference)
            else:
                b.add_objective(rho, term.coef)
            continue
        if term.coef < 0:
            raise EncodingError(f"{term.kind.value} can only be minimised (it is a norm); its coefficient"
                                " in the minimisation is negative")
        assert term.trace is not None  # a norm term always names its trace (lang/check/objective.py)
        src = instance.sources[term.trace]
        if not isinstance(src, Decision):
            continue  # a fixed trace: the term is a constant
        d = src.index
        if term.kind is K.PATHLENGTH:
            rows = []
            for e in term.exprs:
                lf = linear_form(e)
                if lf is None:
                    raise EncodingError("pathlength(...) needs an output that is affine in the states")
                rows.append(lf)
            _norm_term(ctx, term, states, d, rows, horizon)
        else:
            _norm_term(ctx, term, states, d, None, horizon)
    b.add_objective_constant(objective.constant)


def _subformula_robustness(ctx: Context, term: C.ObjectiveTerm, instance: Instance, states: StateVars,
                           reference: Reference | None) -> None:
    """``coef * r`` with ``r <= rho(phi)`` at time 0 on ``instance``: exact at the optimum when maximised.

    Only a maximised robustness (``coef < 0`` in the minimisation) can be a bound from below;
    the checker refuses the other sign.  Over fixed traces only, the term is a constant.
    """
    if term.coef > 0:
        raise EncodingError("robustness(...) of a subformula can only be maximised (a negative coefficient"
                            " in the minimisation)")
    assert term.formula is not None  # called for the robustness of a subformula only
    if all(not isinstance(instance.sources[q], Decision) for q in C.traces_used(term.formula)):
        return  # every trace it measures is fixed: a constant
    blocks = add_subformula(ctx, term.formula, instance, states, reference)
    r = add_free_margin(ctx, blocks, "robustness(...)")
    ctx.builder.add_objective(r, term.coef)


def _norm_term(ctx: Context, term: C.ObjectiveTerm, states: StateVars, d: int, rows, N: int) -> None:
    """``coef * sum_t ||.||`` of an effort term (inputs, ``rows`` None) or a pathlength term (output rows)."""
    b = ctx.builder
    if rows is None:  # effort: |u[t, k]|
        sig_cols = states.u[d][:, list(term.inputs)]  # (N, m)
        diffs = [(sig_cols[:, j:j + 1], np.ones((N, 1))) for j in range(sig_cols.shape[1])]
    else:  # pathlength: |y[t+1] - y[t]| per output component
        diffs = []
        for coefs, _ in rows:
            cs = [(v.index, c) for v, c in coefs.items()]
            xc = states.x[d]
            cols = np.concatenate([xc[1:, [i for i, _ in cs]], xc[:-1, [i for i, _ in cs]]], axis=1)
            vals = np.concatenate([np.array([c for _, c in cs]), -np.array([c for _, c in cs])])
            diffs.append((cols, np.broadcast_to(vals, cols.shape)))
    if term.norm in ("2", "squared"):
        _convex_term(ctx, term, diffs, N)
        return
    if term.norm == "1":
        for cols, vals in diffs:
            s = b.add_vars(N, 0.0, np.inf)
            _abs_rows(ctx, s, cols, vals)
            b.add_objective(s, term.coef)
    else:
        s = b.add_vars(N, 0.0, np.inf)
        for cols, vals in diffs:
            _abs_rows(ctx, s, cols, vals)
        b.add_objective(s, term.coef)


def _convex_term(ctx: Context, term: C.ObjectiveTerm, diffs, N: int) -> None:
    """``coef * sum_t f(d_t)`` by epigraph columns above tangents of ``f`` (:mod:`.convex`).

    ``squared`` is separable, ``sum_k d_t[k]^2``: each component gets its own epigraph of
    ``d^2`` (one-dimensional tangents close the gap much faster than tangents of the whole
    vector), with first tangents at a grid over the component's range (``SQUARED_GRID``). The
    Euclidean norm ``2`` is one epigraph per step, with first tangents at the unit vectors
    ``+-e_k`` (``s_t >= |d_t[k]|``: exact for one component) and, for two, at the diagonals.
    The loop of re-solves adds the other tangents where a solution needs them.
    """
    b = ctx.builder
    m = len(diffs)
    J = max(cols.shape[1] for cols, _ in diffs)
    cols = np.zeros((N, m, J), dtype=np.int64)
    vals = np.zeros((N, m, J))
    for k, (c, v) in enumerate(diffs):
        cols[:, k, :c.shape[1]] = c
        vals[:, k, :c.shape[1]] = v
    if term.norm == "squared":
        parts = [(cols[:, k:k + 1], vals[:, k:k + 1]) for k in range(m)]
    else:
        parts = [(cols, vals)]
    for pc, pv in parts:
        s = np.asarray(b.add_vars(N, 0.0, np.inf))
        cterm = ConvexTerm(term.norm, term.coef, s, pc, pv, term.kind.value)
        width = pc.shape[1]
        if term.norm == "squared":
            lo, hi = _component_range(b, pc[:, 0], pv[:, 0])
            points = [np.array([a]) for a in np.unique(np.concatenate([np.linspace(lo, hi, SQUARED_GRID), [0.0]]))]
        else:
            points = [sign * np.eye(width)[k] for k in range(width) for sign in (1.0, -1.0)]
            if width == 2:
                points += [np.array([a, c]) / np.sqrt(2.0) for a in (1.0, -1.0) for c in (1.0, -1.0)]
        for p in points:
            rc, rv, rhs = tangent_rows(cterm, np.arange(N), np.tile(p, (N, 1)))
            b.add_rows(rc, rv, rhs, np.inf)
        ctx.convex.append(cterm)
        b.add_objective(s, term.coef)


SQUARED_GRID = 9  # first tangents of a squared component: this many points over its range (and 0)
SQUARED_SPAN = 4.0  # a component whose range is unbounded, or wider, gets its grid over [-SPAN, SPAN]


def _component_range(b, cols: np.ndarray, vals: np.ndarray) -> tuple[float, float]:
    """Where ``sum_j vals[t, j] x[cols[t, j]]`` can lie for every step, from the columns' bounds (clipped)."""
    lb, ub = b.bounds_of(cols)
    lo = np.where(vals >= 0, vals * lb, vals * ub).sum(axis=1)
    hi = np.where(vals >= 0, vals * ub, vals * lb).sum(axis=1)
    with np.errstate(invalid="ignore"):
        lo_all, hi_all = float(np.nanmin(lo)), float(np.nanmax(hi))
    lo_all = max(lo_all, -SQUARED_SPAN) if np.isfinite(lo_all) else -SQUARED_SPAN
    hi_all = min(hi_all, SQUARED_SPAN) if np.isfinite(hi_all) else SQUARED_SPAN
    return (lo_all, hi_all) if lo_all < hi_all else (-SQUARED_SPAN, SQUARED_SPAN)


def _abs_rows(ctx: Context, s: np.ndarray, cols: np.ndarray, vals: np.ndarray) -> None:
    # s >= +e and s >= -e
    n = len(s)
    c = np.concatenate([s[:, None], cols], axis=1)
    ctx.builder.add_rows(c, np.concatenate([np.ones((n, 1)), -vals], axis=1), 0.0, np.inf)
    ctx.builder.add_rows(c, np.concatenate([np.ones((n, 1)), vals], axis=1), 0.0, np.inf)
