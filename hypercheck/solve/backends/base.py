"""The solver-backend interface: solve a MILP under limits, find a point of a polytope, one status enum."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from enum import Enum

import numpy as np

from ..limits import Limits
from ..milp import MILP


class SolveStatus(Enum):
    """What a solve ended in, in the project's own terms: each backend maps its codes here explicitly."""

    OPTIMAL = "optimal"
    INFEASIBLE = "infeasible"
    UNBOUNDED = "unbounded"
    TIME_LIMIT = "time limit"  # never infeasibility
    ITERATION_LIMIT = "iteration limit"
    NUMERICAL = "numerical trouble"


@dataclass(frozen=True)
class MILPResult:
    """What the solver said: status, the solution (if one was found), objective and bound."""

    status: SolveStatus
    x: np.ndarray | None
    objective: float | None
    bound: float | None
    gap: float | None
    seconds: float
    message: str
    nodes: int | None

    @property
    def has_solution(self) -> bool:
        return self.x is not None


class SolverBackend(ABC):
    """A MILP/LP solver behind one small interface (cvxpy's solver interface is the model)."""

    name: str

    @abstractmethod
    def solve(self, problem: MILP, limits: Limits) -> MILPResult:
        """Minimise ``problem`` within ``limits.time_limit`` (per solve) and ``limits.mip_gap``.

        An ``INFEASIBLE`` status must be one the backend stands behind (it becomes a proof
        in the verdicts); a limit reached is never reported as infeasibility.
        """

    @abstractmethod
    def feasible_point(self, A: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
        """A point with ``A x <= b`` and ``lo <= x <= hi``, or None when there is none.

        Raises :class:`hypercheck.errors.SolverError` when the solver cannot decide.
        """

    def is_empty(self, A: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
        """True iff ``{x : A x <= b, lo <= x <= hi}`` has no point (the checker's emptiness test)."""
        return self.feasible_point(A, b, lo, hi) is None
