"""The solver adapter: the one module that imports ``scipy.optimize``.

Every solver status is mapped explicitly to the project's own :class:`SolveStatus`
(a time limit is never infeasibility).
"""

from __future__ import annotations

import contextlib
import os
import sys
from enum import Enum

import numpy as np
from scipy import optimize

from ...errors import SolverError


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


@contextlib.contextmanager
def _native_stdout_silenced():
    """Silence writes to file descriptor 1 (HiGHS prints debug lines from C++ even with disp=False)."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError):  # no real stdout (e.g. embedded): nothing to silence
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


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


class MILPResult:
    """What the solver said: status, the solution (if one was found), objective and bound."""

    def __init__(self, status: SolveStatus, x: np.ndarray | None, objective: float | None,
                 bound: float | None, gap: float | None, seconds: float, message: str, nodes: int | None):
        self.status = status
        self.x = x
        self.objective = objective
        self.bound = bound
        self.gap = gap
        self.seconds = seconds
        self.message = message
        self.nodes = nodes

    @property
    def has_solution(self) -> bool:
        return self.x is not None

    def __repr__(self) -> str:  # pragma: no cover - debugging aid
        return f"MILPResult({self.status.value}, obj={self.objective}, bound={self.bound}, {self.seconds:.3f}s)"


def solve_milp(problem, *, time_limit: float | None = None, mip_gap: float = 1e-4) -> MILPResult:
    """Solve a :class:`hypercheck.milp.MILP` with HiGHS through ``scipy.optimize.milp``."""
    import time

    options = {"disp": False, "mip_rel_gap": float(mip_gap), "presolve": True}
    if time_limit is not None:
        options["time_limit"] = float(time_limit)
    start = time.perf_counter()

    def run(opts, scale=1.0):
        constraints = ()
        if problem.n_rows:
            constraints = optimize.LinearConstraint(problem.A * scale, problem.row_lo * scale,
                                                    problem.row_hi * scale)
        with _native_stdout_silenced():
            return optimize.milp(
                problem.c, integrality=problem.integrality, bounds=optimize.Bounds(problem.lb, problem.ub),
                constraints=constraints, options=opts,
            )

    # HiGHS (1.12, in scipy 1.17) sometimes finishes a small, well-posed MIP with "Solve error":
    # its final solution violates a row by 1e-6 and it refuses it.  The same model without
    # presolve, or with its rows scaled (an equivalent model), takes another path and solves.
    attempts = [(options, 1.0), ({**options, "presolve": False}, 1.0), (options, 2.0), (options, 3.0)]
    for opts, scale in attempts:
        res = run(opts, scale)
        status = _status(res)
        if status is not SolveStatus.NUMERICAL:
            break
    if status is SolveStatus.INFEASIBLE and options.get("presolve", True):
        # 'Infeasible' becomes a proof in the verdicts, and HiGHS's known wrong answers on small
        # MIPs come mostly from presolve: a second opinion without presolve must agree.  If it
        # finds a solution instead, that solution is used (and validated like any other).
        second = run({**options, "presolve": False})
        second_status = _status(second)
        if second_status is not SolveStatus.INFEASIBLE:
            res, status = second, second_status
    seconds = time.perf_counter() - start
    x = None if res.x is None else np.asarray(res.x)
    obj = None if res.fun is None else float(res.fun) + problem.c0
    bound = getattr(res, "mip_dual_bound", None)
    bound = None if bound is None or not np.isfinite(bound) else float(bound) + problem.c0
    gap = getattr(res, "mip_gap", None)
    nodes = getattr(res, "mip_node_count", None)
    return MILPResult(status, x, obj, bound, None if gap is None else float(gap), seconds, str(res.message),
                      None if nodes is None else int(nodes))


def minimise_de(fun, bounds: np.ndarray, *, init: np.ndarray, maxiter: int, seed: int,
                integrality: np.ndarray | None = None, stop_below: float | None = None):
    """``(x, f(x))`` of differential evolution over a box, population evaluated in one call.

    ``fun`` takes an array (D, S) and returns (S,) values (``vectorized=True``);
    ``init`` is the initial population (S, D); the search stops early once a value
    below ``stop_below`` is found.
    """
    best = {"f": np.inf}

    def wrapped(x):
        vals = np.asarray(fun(np.atleast_2d(x.T).T if x.ndim == 1 else x), dtype=float)
        best["f"] = min(best["f"], float(vals.min()))
        return vals if x.ndim > 1 else float(vals[0])

    def callback(intermediate_result):
        return stop_below is not None and best["f"] < stop_below

    res = optimize.differential_evolution(
        wrapped, bounds=list(map(tuple, bounds)), init=init, maxiter=maxiter, seed=seed, polish=False,
        vectorized=True, updating="deferred", integrality=integrality, callback=callback, tol=0.0,
    )
    return np.asarray(res.x), float(res.fun), int(res.nfev)
