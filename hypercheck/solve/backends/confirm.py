"""A second opinion on infeasibility: one backend's "infeasible" stands only if another agrees."""

from __future__ import annotations

from ..limits import Limits
from ..milp import MILP
from .base import Hint, MILPResult, SolverBackend, SolveStatus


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

    def feasible_point(self, A, b, lo, hi):
        return self.primary.feasible_point(A, b, lo, hi)
