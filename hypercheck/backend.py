"""The solver adapter: the one module that imports ``scipy.optimize``.

Every solver status is mapped explicitly to the project's own :class:`SolveStatus`
(a time limit is never infeasibility).
"""

from __future__ import annotations

from enum import Enum

import numpy as np
from scipy import optimize

from .errors import SolverError


class SolveStatus(Enum):
    OPTIMAL = "optimal"
    INFEASIBLE = "infeasible"
    UNBOUNDED = "unbounded"
    TIME_LIMIT = "time limit"
    ITERATION_LIMIT = "iteration limit"
    NUMERICAL = "numerical trouble"


# scipy.optimize.linprog / milp status codes (HiGHS), one table for both.
_SCIPY_STATUS = {
    0: SolveStatus.OPTIMAL,
    1: SolveStatus.ITERATION_LIMIT,  # iteration or time limit: the message says which
    2: SolveStatus.INFEASIBLE,
    3: SolveStatus.UNBOUNDED,
    4: SolveStatus.NUMERICAL,
}


def _status(res) -> SolveStatus:
    if res.status not in _SCIPY_STATUS:
        raise SolverError(f"unexpected solver status {res.status}: {res.message}")
    st = _SCIPY_STATUS[res.status]
    if st is SolveStatus.ITERATION_LIMIT and "time" in str(res.message).lower():
        return SolveStatus.TIME_LIMIT
    return st


def lp_feasible_point(A: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
    """A point with ``A x <= b`` and ``lo <= x <= hi``, or None when there is none.

    Raises :class:`SolverError` when the LP solver cannot decide.
    """
    n = len(lo)
    res = optimize.linprog(
        np.zeros(n), A_ub=A if len(A) else None, b_ub=b if len(b) else None,
        bounds=list(zip(lo, hi)), method="highs",
    )
    st = _status(res)
    if st is SolveStatus.OPTIMAL:
        return np.asarray(res.x)
    if st is SolveStatus.INFEASIBLE:
        return None
    raise SolverError(f"could not decide whether the initial set is empty: {st.value} ({res.message})")
