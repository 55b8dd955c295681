"""A second opinion on infeasibility: one backend's "infeasible" stands only if another agrees."""

from __future__ import annotations

from ..limits import Limits
from ..milp import MILP
from .base import Hint, MILPResult, SolverBackend, SolveStatus


class Confirmed(SolverBackend):
    """``primary``, with every 'infeasible' it gives on an exact solve confirmed by ``second``.

    A linearised step (one that passes a hint) never becomes a proof, so it is not
    confirmed.  When the second solver does not agree, the answer is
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
        if res.status is not SolveStatus.INFEASIBLE or hint is not None:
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
