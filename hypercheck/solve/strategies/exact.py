"""The exact MILP strategy: linear dynamics and affine predicates decided in two phases, and the boundary rules.

Phase 1 maximises one margin shared by every atom row: its optimum is the best achievable
robustness, so ``max < 0`` proves the formula infeasible and ``max > 0`` gives a plan. With an
objective (or equality atoms, whose tolerance caps the shared margin) phase 2 minimises the
objective with the margin held at ``min(margin_floor(min_robustness), rho)``. A best
robustness of exactly 0 is decided by the Boolean semantics where the data lie on a lattice
(:func:`on_lattice`), else left undecided with its candidate.

Every function takes the shared :class:`~..plan.Planner` (budget, backend, solve records).
"""

from __future__ import annotations

from fractions import Fraction
from typing import cast

import numpy as np

from ...core.expr import linear_form
from ...core.walk import atoms
from ...semantics.simulate import discrete_affine_model
from ...tolerances import margin_floor
from ..answer import Answer
from ..backends import SolveStatus
from ..encode import Margins
from ..plan import EPS, Pending, Planner, number, no_solution_reason
from ..problem import Fixed, Judged, Problem
from ..verdict import Truth

LATTICE_DENOMINATOR = 2 ** 16  # data on k / 2^16: a positive row value is above EPS and exact in floats
LATTICE_MAGNITUDE = 2.0 ** 30  # integer states within this: sums of such rows stay exact in floats


def _dyadic(v: float) -> bool:
    return bool(np.isfinite(v)) and Fraction(float(v)).denominator <= LATTICE_DENOMINATOR


def integer_states(sysm) -> bool:
    """Every trace of the system has integer states (of moderate size): discrete affine dynamics with
    integer coefficients, integer inputs (``int`` or a set of integers), an integer initial point."""
    model = discrete_affine_model(sysm)
    if model is None or sysm.time != "discrete":
        return False
    A, B, c = model
    if not all(np.array_equal(m, np.round(m)) for m in (A, B, c)):
        return False
    if not sysm.init.is_point or not all(float(v).is_integer() for v in sysm.init.lo):
        return False
    for u in sysm.inputs:
        if u.domain == "real" or (u.domain == "set" and not all(float(v).is_integer() for v in u.values)):
            return False
    return all(abs(x.lo) <= LATTICE_MAGNITUDE and abs(x.hi) <= LATTICE_MAGNITUDE for x in sysm.states)


def on_lattice(problem: Problem) -> bool:
    """Every trace of the problem has integer states and every atom row is ``c . x + d`` with dyadic data.

    Then every row value is a multiple of ``2^-16`` computed exactly in floating point, so
    the monitor's Boolean semantics is the rational one, and a strict row that holds holds
    by at least ``2^-16``, far above the solver's tolerance: a margin of 0 over the strict
    rows (within the tolerance) proves that none of the plans makes them all hold.
    Discrete affine dynamics with integer coefficients, integer inputs (``int`` or a set of
    integers) and an integer initial point keep the states integer.
    """
    if not integer_states(problem.spec.system):
        return False
    for inst in problem.instances:
        for src in inst.sources:
            if isinstance(src, Fixed) and not np.array_equal(src.states, np.round(src.states)):
                return False
    for a in atoms(problem.body):
        for r in a.rows:
            lf = linear_form(r)
            if lf is None or not _dyadic(lf[1]) or not all(_dyadic(v) for v in lf[0].values()):
                return False
    return True


# ------------------------------------------------------------ linear
def linear(pl: Planner) -> Answer:
    T = Truth
    want = pl.problem.min_robustness
    cap = pl.problem.margin_cap
    if cap is not None:
        cap = max(cap, margin_floor(want))  # a plan reaching the cap must still reach the floor
    # A margin of at least 0: rows that cannot reach 0 within the bounds are pruned at
    # encoding time, and an infeasible MILP proves that no plan has robustness >= 0.
    first = pl.solve("max robustness", carry=pl.carry, margins=Margins("shared", 0.0, cap=cap),
                     phase_one=True)
    res = first.res
    if res.status is SolveStatus.INFEASIBLE:
        pl.record(first)
        why = first.enc.infeasible or "no plan reaches robustness 0 (the MILP is infeasible)"
        return pl.answer(T.UNSAT, True, f"infeasible: {why}")
    if not res.has_solution:
        pl.record(first)
        why = no_solution_reason(res, "the solver stopped")
        return pl.answer(T.UNKNOWN, False, why)
    assert res.objective is not None  # a solution comes with its objective
    rho = -res.objective
    bound = -res.bound if res.bound is not None else None
    optimal = res.status is SolveStatus.OPTIMAL
    if optimal and rho < -EPS and (bound is None or bound < -EPS):
        pl.record(first)
        return pl.answer(T.UNSAT, True, f"infeasible: the best achievable robustness is {rho:.6g} < 0")
    if want > 0 and rho < want:
        # The solver's optimum is below the floor; a proof needs it below by more than its
        # tolerance (a floor at the optimum may come back a rounding below it).
        cand, t_val = pl.evaluate(first)
        pl.record(first, cand, t_val)
        if pl.good(cand):
            return pl.answer(T.SAT, True, "plan found", cand,
                             optimal=optimal and pl.problem.objective is not None
                             and not pl.needs_second_phase(), solution=first)
        if optimal and (bound is None or bound < want - EPS * max(1.0, want)):
            return pl.answer(T.UNSAT, True,
                             f"infeasible: no plan has robustness {number(want)} (option min_robustness);"
                             f" the best achievable is {number(rho)}")
        return pl.answer(T.UNKNOWN, False,
                         f"no plan with robustness {number(want)} (option min_robustness) found: the best"
                         f" the solver reached is {number(rho)} ({res.status.value})")
    if rho <= EPS:
        if optimal:
            # Robustness 0 at best: a plan may still satisfy the Boolean semantics (non-strict
            # predicates holding with equality); the monitor decides for this candidate, and
            # otherwise the Boolean semantics is solved for (:func:`boundary`).
            cand, t_val = pl.evaluate(first)
            pl.record(first, cand, t_val)
            if cand.satisfied:
                return _boundary_plan(pl, cand, first)
            return boundary(pl, cand, rho, first)
        pl.record(first)
        return pl.answer(T.UNKNOWN, False,
                         f"no plan with positive robustness found before the solver stopped ({res.status.value})")
    best, t_val = pl.evaluate(first)
    pl.record(first, best, t_val)
    best_solve = first
    # Phase 1 is the whole answer for 'maximize robustness': its margin is the body's robustness.
    optimum = optimal and pl.problem.objective is not None
    not_optimal = ""
    gap = None
    if pl.needs_second_phase():
        # Phase 2: the objective, over the plans whose robustness (one margin shared by every
        # row, equalities included: the body's robustness) is at least the floor.
        floor = min(margin_floor(want), rho)
        second = pl.confirmed_optimum(pl.solve("objective", margins=Margins("shared", floor), phase_one=False))
        optimum = False
        if second.res.has_solution:
            cand2, t_val = pl.evaluate(second)
            kept = pl.good(cand2)
            pl.record(second, cand2, t_val, note=second.disagreement or (
                "" if kept else "plan failed validation; kept the phase-1 plan"))
            if kept:
                best, best_solve = cand2, second
                optimum = second.res.status is SolveStatus.OPTIMAL
                gap = second.gap
                not_optimal = f"not proved optimal: {second.disagreement}" if second.disagreement else ""
        else:
            pl.record(second)
    if not pl.good(best):
        return pl.answer(T.UNKNOWN, False,
                         f"the solver's plan does not satisfy the formula on the true dynamics"
                         f" (true robustness {best.robustness:.3g})")
    return pl.answer(T.SAT, True, "plan found", best, optimal=optimum, solution=best_solve, not_optimal=not_optimal,
                     gap=gap)


def _boundary_plan(pl: Planner, cand: Judged, solution: Pending) -> Answer:
    return pl.answer(Truth.SAT, True,
                     "plan found, but with robustness 0: it satisfies the formula only on a boundary"
                     " (an arbitrarily small perturbation can break it)", cand,
                     optimal=pl.problem.objective is not None and not pl.needs_second_phase(),
                     solution=solution)


def boundary(pl: Planner, cand: Judged, rho: float, first: Pending) -> Answer:
    """Decide a body whose best robustness is 0 with its Boolean semantics.

    Non-strict rows must be ``>= 0`` and strict ones ``> 0``: the MILP holds the non-strict
    rows at margin 0 and maximises one margin over the strict rows (``Margins("boolean")``).
    A positive maximum gives a plan. A maximum of 0 proves that none exists only where
    every row value lies on a lattice whose positive points are above the solver's
    tolerance (:func:`on_lattice`); elsewhere the answer is unknown (boundary).
    ``cand`` is the phase-1 plan (of the solve ``first``), kept as the best candidate.
    """
    T = Truth
    lattice = on_lattice(pl.problem)
    step = pl.solve("boolean semantics (strict predicates > 0)", margins=Margins("boolean", 0.0),
                    phase_one=True)
    res = step.res
    if res.has_solution and -cast(float, res.objective) > EPS:  # has_solution: the objective is set
        plan, t_val = pl.evaluate(step)
        pl.record(step, plan, t_val)
        if plan.satisfied and pl.problem.min_robustness == 0:
            return _boundary_plan(pl, plan, step)
        return pl.answer(T.UNKNOWN, False, "the best achievable robustness is 0, and the plan of the Boolean"
                                           " semantics failed validation on the true dynamics", cand,
                         boundary=True, solution=first)
    pl.record(step)
    if res.status is SolveStatus.INFEASIBLE:
        # Not even a margin of 0 on the strict rows (those over known traces only taken at
        # their value): no plan makes every predicate hold as written.
        return pl.answer(T.UNSAT, True, "infeasible: the best achievable robustness is 0, and no plan"
                                        " makes every strict predicate hold")
    if lattice and res.status is SolveStatus.OPTIMAL:
        return pl.answer(T.UNSAT, True, "infeasible: the best achievable robustness is 0, and no plan"
                                        " makes every strict predicate hold (decided exactly on the"
                                        " lattice of this integer system)")
    return pl.answer(T.UNKNOWN, False,
                     f"the best achievable robustness is {number(rho)}: a boundary case, and the Boolean semantics"
                     " cannot be decided exactly here (real-valued states or data)", cand, boundary=True,
                     solution=first)
