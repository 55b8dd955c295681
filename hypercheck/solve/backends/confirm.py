"""A second opinion on infeasibility: one backend's "infeasible" stands only if another agrees."""

from __future__ import annotations

from ..limits import Limits
from ..milp import MILP
from .base import Hint, MILPResult, SolverBackend, SolveStatus


SECOND_FEASTOL = 1e-6  # SCIP's default feasibility tolerance (numerics/feastol), per nonlinear constraint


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

    def confirm_optimum(self, problem: MILP, terms, cost: float, bound: float, gap: float,
                        limits: Limits) -> str | None:
        """Whether ``second`` agrees that ``cost`` is optimal within ``gap`` (relative) above ``bound``.

        ``problem`` is the MILP before any cut of the outer approximation, and ``terms`` its
        convex cost terms, which the second solver states exactly (``solve_convex``). It agrees
        when its optimum lies within the gap of the claimed cost and its own solutions and bound
        do not contradict ``bound``: a solution below ``bound`` shows the bound false, a bound
        above ``cost`` shows the cost no solution's. None: it agrees (or it could not decide, and
        then the claim stands on the first solver alone, said by the caller); else why not.
        """
        other = self.second.solve_convex(problem, terms, limits)  # type: ignore[attr-defined]
        if not other.has_solution or other.objective is None:
            return None if other.status is not SolveStatus.INFEASIBLE else (
                f"the solvers disagree: {self.primary.name} found a plan of cost {cost:.9g}, {self.second.name}"
                f" says the problem is infeasible ({other.message})")
        # The second solver holds each nonlinear constraint to its feasibility tolerance, so its
        # objective may undercut its solution's true cost by about that much per constraint: its
        # solution is judged at its true cost, and its bound with that much slack.
        assert other.x is not None  # has_solution
        true = _true_cost(problem, terms, other.x) if terms else other.objective
        scale = max(abs(cost), 1e-6)
        slack = gap * scale + 1e-6 * scale + SECOND_FEASTOL * sum(len(t.epigraph) for t in terms)
        if true < bound - slack:
            self.disagreements += 1
            return (f"the solvers disagree: {self.primary.name} proved a lower bound of {bound:.9g},"
                    f" {self.second.name} found a solution of cost {true:.9g} ({other.message})")
        if other.bound is not None and other.bound > cost + slack:
            self.disagreements += 1
            return (f"the solvers disagree: {self.primary.name} claims cost {cost:.9g}, {self.second.name}"
                    f" proved a lower bound of {other.bound:.9g} ({other.message})")
        self.confirmed += 1
        return None

    def feasible_point(self, A, b, lo, hi):
        return self.primary.feasible_point(A, b, lo, hi)


def _true_cost(problem: MILP, terms, x) -> float:
    """The objective at ``x`` with each epigraph column at its term's true value (``terms``' own ``values``)."""
    y = x.copy()
    for term in terms:
        y[term.epigraph] = term.values(y)
    return float(problem.c @ y + problem.c0)
