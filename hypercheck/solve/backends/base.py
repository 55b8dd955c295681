"""The solver-backend interface: solve a MILP under limits, find a point of a polytope, one status enum."""

from __future__ import annotations

import contextlib
import os
import sys
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from typing import TypeVar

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
    TARGET = "target reached"  # stopped at a solution as good as the caller's target: not optimal
    # A solution whose optimality the solver claimed only on a path it is not trusted on (scipy's
    # HiGHS on the model with its rows scaled, after the model failed): the claim and the bound go.
    FEASIBLE = "feasible, optimality not proved"
    INTERRUPTED = "interrupted"
    NUMERICAL = "numerical trouble"
    DISAGREED = "solvers disagree"  # --confirm: the second solver did not confirm an infeasibility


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


@dataclass(frozen=True)
class Hint:
    """What a caller lets the solver do: start somewhere, and (callers that need no optimum) stop early.

    ``start``: a previous solution vector, NaN where nothing is known (a partial start); it
    may be infeasible now: the solver checks or completes it, or drops it. A start changes
    only the search, never the answer, so an exact solve may take one;
    ``target``: any solution with objective at most this will do (stop there);
    ``abs_gap``: an absolute optimality gap at which to stop;
    ``light``: the solve is one step of many, replaced by the next (a linearised step): the
    solver may skip root work that pays off only for a final answer (HiGHS: presolve and root
    restarts). Only a caller that also gives a target or a gap may ask for it.
    """

    start: np.ndarray | None = None
    target: float | None = None
    abs_gap: float | None = None
    light: bool = False

    @property
    def start_only(self) -> bool:
        """True when the hint only starts the search: the solve stays exact (its optimum and its 'infeasible')."""
        return self.target is None and self.abs_gap is None


class SolverBackend(ABC):
    """A MILP/LP solver behind one small interface (cvxpy's solver interface is the model)."""

    name: str

    @abstractmethod
    def solve(self, problem: MILP, limits: Limits, *, hint: "Hint | None" = None) -> MILPResult:
        """Minimise ``problem`` within ``limits.time_limit`` (per solve) and ``limits.mip_gap``.

        An ``INFEASIBLE`` status must be one the backend stands behind (it becomes a proof
        in the verdicts); a limit reached is never reported as infeasibility.  ``hint``
        (a start, a target, an absolute gap) may make a solve faster and may be ignored.
        A solve stopped at the target is ``TARGET``; one stopped at the absolute gap is
        ``OPTIMAL`` within that gap, as with the relative one: only callers that claim no
        optimum (linearised steps) pass a target or an absolute gap. A start alone
        (:attr:`Hint.start_only`) leaves the solve exact: CEGIS re-solves pass one.
        """

    @abstractmethod
    def feasible_point(self, A: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
        """A point with ``A x <= b`` and ``lo <= x <= hi``, or None when there is none.

        Raises :class:`hypercheck.errors.SolverError` when the solver cannot decide.
        """

    def is_empty(self, A: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
        """True iff ``{x : A x <= b, lo <= x <= hi}`` has no point (the checker's emptiness test)."""
        return self.feasible_point(A, b, lo, hi) is None


R = TypeVar("R")


def infeasible_twice(first: tuple[R, SolveStatus], without_presolve: Callable[[], tuple[R, SolveStatus]], *,
                     settle_numerical: bool = False) -> tuple[R, SolveStatus]:
    """The HiGHS backends' rule for 'infeasible', which the verdicts take as a proof: a second opinion must agree.

    ``first`` is a solve's ``(result, status)``; when it says infeasible (or, with
    ``settle_numerical``, ended in a numerical failure such as "unbounded or infeasible"), the
    model is solved again by ``without_presolve`` (presolve off, no hint): HiGHS's known wrong
    answers on small MIPs come mostly from presolve.  'Infeasible' stands only when both say it;
    otherwise the second answer is the answer (a solution it finds is validated like any other).
    """
    result, status = first
    if status is SolveStatus.INFEASIBLE or (settle_numerical and status is SolveStatus.NUMERICAL):
        second, second_status = without_presolve()
        if status is SolveStatus.NUMERICAL or second_status is not SolveStatus.INFEASIBLE:
            return second, second_status
    return result, status


@contextlib.contextmanager
def native_output_silenced(fd: int = 1):
    """Silence writes to file descriptor ``fd`` from native code.

    HiGHS prints debug lines to 1 from C++ even with disp=False; SCIP reports a missing
    feature on 2.
    """
    try:
        (sys.stdout if fd == 1 else sys.stderr).flush()
        saved = os.dup(fd)
    except (OSError, ValueError):  # no real stream (e.g. embedded): nothing to silence
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
            yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)

