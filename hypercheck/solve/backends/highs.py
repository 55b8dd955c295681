"""HiGHS through its own binding, ``highspy``: warm starts, targets and absolute gaps.

scipy's ``milp`` ships an older HiGHS and takes neither a start nor a target.
Through highspy a linearised step can start from the previous step's solution
and stop as soon as its solution is good enough (:class:`Hint`); exact solves
take no hint and are run to the gap, as with scipy.

Every HiGHS model status is mapped through one table to :class:`SolveStatus`
(a time limit is never infeasibility), and "infeasible" is only returned once a
second solve with presolve off agrees.
"""

from __future__ import annotations

import time

import numpy as np

from ... import tolerances
from ...errors import SolverError
from ..limits import Limits, stop_requested
from ..milp import MILP
from ..progress import Event, emit
from .base import Hint, MILPResult, SolverBackend, SolveStatus, infeasible_twice, native_output_silenced

try:  # an import error is reported when the backend is asked for, not when the package is imported
    import highspy
except ImportError as exc:  # pragma: no cover - highspy is a dependency; this guards a broken install
    highspy = None  # type: ignore[assignment]  # marks its absence; the backend reports it when asked for
    _IMPORT_ERROR = exc


def _status_map() -> dict:
    M = highspy.HighsModelStatus
    S = SolveStatus
    return {
        M.kOptimal: S.OPTIMAL,
        M.kInfeasible: S.INFEASIBLE,
        M.kUnbounded: S.UNBOUNDED,
        M.kUnboundedOrInfeasible: S.NUMERICAL,  # not a proof of either: re-solved without presolve first
        M.kTimeLimit: S.TIME_LIMIT,
        M.kIterationLimit: S.ITERATION_LIMIT,
        M.kSolutionLimit: S.ITERATION_LIMIT,  # node, leaf or improving-solution limits
        M.kObjectiveTarget: S.TARGET,
        M.kObjectiveBound: S.ITERATION_LIMIT,  # never set by hypercheck; not a proof
        M.kInterrupt: S.INTERRUPTED,
        M.kHighsInterrupt: S.INTERRUPTED,  # type: ignore[attr-defined]  # in highspy at runtime, not in its stubs
        M.kMemoryLimit: S.NUMERICAL,
        M.kSolveError: S.NUMERICAL,
        M.kPresolveError: S.NUMERICAL,
        M.kPostsolveError: S.NUMERICAL,
    }


class _Watch:
    """HiGHS's MIP callback: stop the solve when a stop is requested, and report its progress.

    HiGHS calls it often (hundreds of times a second) from the solving thread; a signal
    handler of the main thread runs during the call, so a requested stop is seen at once.
    Progress (incumbent, bound, gap, nodes) is emitted at most every ``EVERY`` seconds.
    """

    EVERY = 0.25

    def __init__(self, c0: float):
        self.c0 = c0
        self.last = time.perf_counter()

    def __call__(self, event) -> None:
        if stop_requested():
            event.interrupt()
            return
        now = time.perf_counter()
        if now - self.last < self.EVERY:
            return
        self.last = now
        d = event.data_out
        inc = float(d.mip_primal_bound)
        bound = float(d.mip_dual_bound)
        emit(Event("milp", "", seconds=float(d.running_time),
                   incumbent=inc + self.c0 if abs(inc) < highspy.kHighsInf else None,
                   bound=bound + self.c0 if abs(bound) < highspy.kHighsInf else None,
                   gap=float(d.mip_gap) if np.isfinite(d.mip_gap) and abs(inc) < highspy.kHighsInf else None,
                   nodes=int(d.mip_node_count)))


class Highs(SolverBackend):
    """HiGHS as highspy ships it (a newer HiGHS than scipy's)."""

    name = "highs"

    def __init__(self):
        if highspy is None:
            raise SolverError(f"the 'highs' backend needs the highspy package ({_IMPORT_ERROR})")
        self.status_map = _status_map()

    def _model(self, c, c0, A, row_lo, row_hi, lb, ub, integrality, options: dict):
        with native_output_silenced():  # the banner is printed when the object is made
            h = highspy.Highs()
        for k, v in {"output_flag": False, **options}.items():
            if h.setOptionValue(k, v) != highspy.HighsStatus.kOk:  # a misspelt option must not pass silently
                raise SolverError(f"HiGHS refused option {k} = {v!r}")
        A = A.tocsr()
        inf = highspy.kHighsInf
        clip = lambda a: np.clip(np.asarray(a, dtype=np.float64), -inf, inf)  # noqa: E731
        n, m = len(c), A.shape[0]
        h.passModel(n, m, int(A.nnz), int(highspy.MatrixFormat.kRowwise.value), int(highspy.ObjSense.kMinimize.value),
                    float(c0), clip(c), clip(lb), clip(ub), clip(row_lo), clip(row_hi),
                    A.indptr[:-1].astype(np.int32), A.indices.astype(np.int32), A.data.astype(np.float64),
                    np.asarray(integrality, dtype=np.int32))
        return h

    @staticmethod
    def _run(h) -> None:
        """``h.run()``, once more after resetting HiGHS's thread scheduler when another user of HiGHS set it.

        HiGHS keeps one thread scheduler per process: when something else in the process
        (the user's own highspy code, another library) started it with another thread count,
        a model asking for ``threads = 1`` is refused with an error and no status at all.
        """
        with native_output_silenced():
            ok = h.run()
        if ok == highspy.HighsStatus.kError and h.getModelStatus() == highspy.HighsModelStatus.kNotset:
            highspy.Highs.resetGlobalScheduler(True)
            with native_output_silenced():
                h.run()

    def _status(self, h) -> SolveStatus:
        ms = h.getModelStatus()
        if ms not in self.status_map:
            raise SolverError(f"unexpected HiGHS model status {h.modelStatusToString(ms)}")
        return self.status_map[ms]

    def feasible_point(self, A: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
        import scipy.sparse as sp

        n = len(lo)
        A = sp.csr_matrix(np.asarray(A, dtype=float).reshape(-1, n))
        h = self._model(np.zeros(n), 0.0, A, np.full(A.shape[0], -np.inf), np.asarray(b, dtype=float), lo, hi,
                        np.zeros(n), {})
        self._run(h)
        st = self._status(h)
        if st is SolveStatus.OPTIMAL:
            return np.array(h.getSolution().col_value)
        if st is SolveStatus.INFEASIBLE:
            return None
        raise SolverError(f"could not decide whether a polytope is empty: {st.value}")

    def solve(self, problem: MILP, limits: Limits, *, hint: Hint | None = None) -> MILPResult:
        options: dict[str, object] = {"mip_rel_gap": float(limits.mip_gap), "threads": 1, "random_seed": 0,
                   "mip_feasibility_tolerance": tolerances.SOLVER_FEASIBILITY,
                   "primal_feasibility_tolerance": tolerances.SOLVER_FEASIBILITY}
        seconds = limits.solve_seconds()
        if seconds is not None:
            options["time_limit"] = float(seconds)
        if limits.node_limit is not None:
            options["mip_max_nodes"] = int(limits.node_limit)
        if hint is not None and hint.abs_gap is not None:
            options["mip_abs_gap"] = float(hint.abs_gap)
        if hint is not None and hint.target is not None:
            options["objective_target"] = float(hint.target - problem.c0)
        if hint is not None and hint.light and not hint.start_only:
            # A step of a linearisation (never a proof): on the leader-first restricted problems
            # (K-anonymity) the root's presolve and restarts took most of each step's time.
            options.update(presolve="off", mip_allow_restart=False)
        start = time.perf_counter()

        def run(opts, warm: bool):
            h = self._model(problem.c, 0.0, problem.A, problem.row_lo, problem.row_hi, problem.lb, problem.ub,
                            problem.integrality, opts)
            if problem.n_integer:
                h.cbMipInterrupt.subscribe(_Watch(problem.c0))
            if warm and hint is not None and hint.start is not None and len(hint.start) == problem.n_vars:
                # The known integer part of the start: HiGHS completes it (an LP with those fixed, or,
                # when some are unknown, a sub-MIP of at most mip_max_start_nodes nodes) or drops it.
                idx = np.flatnonzero((problem.integrality != 0) & np.isfinite(hint.start)).astype(np.int32)
                if len(idx):
                    h.setSolution(len(idx), idx, np.round(hint.start[idx]).astype(np.float64))
            self._run(h)
            return h, self._status(h)

        plain = {k: v for k, v in options.items() if k not in ("objective_target", "mip_abs_gap")}
        # The second opinion also settles HiGHS's "unbounded or infeasible" (mapped to NUMERICAL).
        h, status = infeasible_twice(run(options, warm=True), lambda: run({**plain, "presolve": "off"}, warm=False),
                                     settle_numerical=True)
        seconds = time.perf_counter() - start
        info = h.getInfo()
        has = info.primal_solution_status >= 2  # kSolutionStatusFeasible
        x = np.array(h.getSolution().col_value) if has else None
        obj = float(info.objective_function_value) + problem.c0 if has else None
        is_mip = bool(problem.n_integer)
        bound = float(info.mip_dual_bound) + problem.c0 if is_mip and np.isfinite(info.mip_dual_bound) else None
        if not is_mip and status is SolveStatus.OPTIMAL:
            bound = obj
        gap = float(info.mip_gap) if is_mip and has and np.isfinite(info.mip_gap) else None
        nodes = int(info.mip_node_count) if is_mip else None
        return MILPResult(status, x, obj, bound, gap, seconds, h.modelStatusToString(h.getModelStatus()), nodes)
