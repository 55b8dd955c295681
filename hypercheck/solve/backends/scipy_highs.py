"""HiGHS through ``scipy.optimize.milp`` / ``linprog``: the default solver backend.

Every scipy status code is mapped through one table to :class:`SolveStatus`
(a time limit is never infeasibility), and an "infeasible" answer is only
returned once a second path (presolve off) agrees.
"""

from __future__ import annotations

import time

import numpy as np
from scipy import optimize

from ...errors import SolverError
from ..limits import Limits
from ..milp import MILP
from .base import Hint, MILPResult, SolverBackend, SolveStatus, infeasible_twice, native_output_silenced

# scipy.optimize.linprog / milp status codes (HiGHS), one table for both.
STATUS_MAP = {
    0: SolveStatus.OPTIMAL,
    1: SolveStatus.ITERATION_LIMIT,  # iteration or time limit: the message says which
    2: SolveStatus.INFEASIBLE,
    3: SolveStatus.UNBOUNDED,
    4: SolveStatus.NUMERICAL,
}


def _status(res) -> SolveStatus:
    if res.status not in STATUS_MAP:
        raise SolverError(f"unexpected solver status {res.status}: {res.message}")
    st = STATUS_MAP[res.status]
    if st is SolveStatus.ITERATION_LIMIT and "time" in str(res.message).lower():
        return SolveStatus.TIME_LIMIT
    if st is SolveStatus.NUMERICAL and "solution limit reached" in str(res.message).lower():
        # scipy does not know HiGHS's status 16, which its node limit (mip_max_nodes) ends in:
        # a limit, neither numerical trouble (which is solved again, then without the limit)
        # nor a verdict.
        return SolveStatus.ITERATION_LIMIT
    return st


class ScipyHighs(SolverBackend):
    """HiGHS as scipy ships it."""

    name = "scipy"

    def feasible_point(self, A: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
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
        raise SolverError(f"could not decide whether a polytope is empty: {st.value} ({res.message})")

    def solve(self, problem: MILP, limits: Limits, *, hint: Hint | None = None) -> MILPResult:
        # scipy's milp takes no start and no target: a hint is ignored; its absolute gap is not
        # an option of scipy's HiGHS interface either.
        options = {"disp": False, "mip_rel_gap": float(limits.mip_gap), "presolve": True}
        seconds = limits.solve_seconds()
        if seconds is not None:
            options["time_limit"] = float(seconds)
        if limits.node_limit is not None:
            options["node_limit"] = int(limits.node_limit)
        start = time.perf_counter()

        def run(opts, scale=1.0):
            constraints = ()
            if problem.n_rows:
                constraints = optimize.LinearConstraint(problem.A * scale, problem.row_lo * scale,
                                                        problem.row_hi * scale)
            with native_output_silenced():
                return optimize.milp(  # a copy: scipy pops the options it knows from the dict it is given
                    problem.c, integrality=problem.integrality, bounds=optimize.Bounds(problem.lb, problem.ub),
                    constraints=constraints, options=dict(opts),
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

        def without_presolve():
            again = run({**options, "presolve": False})
            return (again, 1.0), _status(again)

        (res, scale), status = infeasible_twice(((res, scale), status), without_presolve)
        unproved = scale != 1.0 and status is SolveStatus.OPTIMAL and bool(problem.n_integer)
        if unproved:
            # Reached only on the model with its rows scaled, after the model itself failed with and
            # without presolve: that "optimal" is not taken. On a small MIP, HiGHS 1.12 with the rows
            # scaled by 2 called a plan of cost 8 optimal where one of cost 4 exists (by 3, 4 and 5 it
            # answered 8, 2 and 4). The solution is kept (it is validated like any other); its
            # optimality and its bound are not.
            status = SolveStatus.FEASIBLE
        seconds = time.perf_counter() - start
        x = None if res.x is None else np.asarray(res.x)
        obj = None if res.fun is None else float(res.fun) + problem.c0
        bound = None if unproved else getattr(res, "mip_dual_bound", None)
        bound = None if bound is None or not np.isfinite(bound) else float(bound) + problem.c0
        gap = getattr(res, "mip_gap", None)
        nodes = getattr(res, "mip_node_count", None)
        message = str(res.message) + (" (after a failed first solve: optimality not taken)" if unproved else "")
        return MILPResult(status, x, obj, bound, None if gap is None or unproved else float(gap), seconds, message,
                          None if nodes is None else int(nodes))
