"""A second opinion on infeasibility: one backend's "infeasible" stands only if another agrees."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..limits import Limits
from ..milp import MILP
from .base import Hint, MILPResult, SolverBackend, SolveStatus


CONFIRM_TOL = 1e-6  # SCIP's default feasibility tolerance (numerics/feastol): the rows' slack in a confirmation


class Confirmed(SolverBackend):
    """``primary``, with every 'infeasible' it gives on an exact solve confirmed by ``second``.

    A linearised step (one that passes a target or an absolute gap) never becomes a proof,
    so it is not confirmed; a solve with only a start is exact, and is.  When the second solver does not agree, the answer is
    ``SolveStatus.DISAGREED`` with both answers in its message: the caller then decides
    nothing from this MILP.
    """

    def __init__(self, primary: SolverBackend, second: SolverBackend):
        self.primary = primary
        self.second = second
        self.name = f"{primary.name}+{second.name}"
        self.confirmed = 0  # infeasibilities confirmed
        self.optima_confirmed = 0  # optima of an objective confirmed (confirm_optimum)
        self.disagreements = 0

    def solve(self, problem: MILP, limits: Limits, *, hint: Hint | None = None) -> MILPResult:
        res = self.primary.solve(problem, limits, hint=hint)
        # A hint that may stop early comes from a caller that claims nothing (a linearised step);
        # a start alone leaves the solve exact, and its 'infeasible' is confirmed like any other.
        if res.status is not SolveStatus.INFEASIBLE or (hint is not None and not hint.start_only):
            return res
        other = self.second.solve(problem, limits)
        if other.status is SolveStatus.INFEASIBLE:
            self.confirmed += 1
            return res
        self.disagreements += 1
        return MILPResult(SolveStatus.DISAGREED, None, None, None, None, res.seconds + other.seconds,
                          f"the solvers disagree: {self.primary.name} says infeasible, {self.second.name} says"
                          f" {other.status.value} ({other.message})", None)

    def confirm_optimum(self, problem: MILP, terms, cost: float, bound: float, limits: Limits,
                        true_cost: Callable[[np.ndarray], float]) -> str | None:
        """Whether ``second`` agrees that no plan costs less than ``bound``, and that ``cost`` is a plan's.

        ``problem`` is the MILP the first solver's claim is about (its tangent cuts included:
        they hold for every true solution), and ``terms`` its convex cost terms, which the
        second solver states exactly (``solve_convex``). Its solution is judged at ``true_cost``
        (each epigraph at its term's true value: the second solver holds each nonlinear
        constraint only to its feasibility tolerance, so its objective may undercut that), with
        ``CONFIRM_TOL`` (relative to the cost, at least absolute) for the linear rows' tolerance.
        It disagrees when its solution costs less than ``bound``, when its own bound is above
        ``cost``, when it says the problem is infeasible, and when it decides nothing (a time
        limit, numerical trouble): an optimum, like an infeasibility, stands under ``--confirm``
        only if the second solver confirms it. None: it agrees; else why not.
        """
        other = self.second.solve_convex(problem, terms, limits)  # type: ignore[attr-defined]
        tol = CONFIRM_TOL * max(1.0, abs(cost))
        why = None
        if not other.has_solution or other.objective is None:
            verb = "says the problem is infeasible" if other.status is SolveStatus.INFEASIBLE else (
                f"could not confirm it ({other.status.value})")
            why = f"{self.primary.name} found a plan of cost {cost:.9g}, {self.second.name} {verb}"
        else:
            assert other.x is not None  # has_solution
            true = true_cost(other.x)
            if true < bound - tol:
                why = (f"{self.primary.name} proved a lower bound of {bound:.9g}, {self.second.name} found a"
                       f" solution of cost {true:.9g}")
            elif other.bound is not None and other.bound > cost + tol:
                why = (f"{self.primary.name} claims cost {cost:.9g}, {self.second.name} proved a lower bound of"
                       f" {other.bound:.9g}")
        if why is None:
            self.optima_confirmed += 1
            return None
        self.disagreements += 1
        return f"the solvers disagree: {why} ({other.message})"

    def feasible_point(self, A, b, lo, hi):
        return self.primary.feasible_point(A, b, lo, hi)
