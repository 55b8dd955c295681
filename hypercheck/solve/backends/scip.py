"""SCIP through pyscipopt: an independent second solver, for confirming infeasibility proofs.

``pip install "hypercheck[confirm]"`` installs it.  It is not a planning backend
(HiGHS is faster on these models); ``--confirm`` asks it for a second opinion on
every MILP whose infeasibility becomes a proof (:class:`Confirmed`).  Where the
installed SCIP offers exact rational solving (SCIP 10), it is switched on, so its
"infeasible" does not rest on floating-point tolerances.

SCIP's status words are mapped explicitly; a time or node limit is never
infeasibility, and ``inforunbd`` is neither.
"""

from __future__ import annotations

import time

import numpy as np

from ...errors import SolverError
from ..limits import Limits
from ..milp import MILP
from .base import Hint, MILPResult, SolverBackend, SolveStatus, native_output_silenced

_STATUS = {
    "optimal": SolveStatus.OPTIMAL,
    "infeasible": SolveStatus.INFEASIBLE,
    "unbounded": SolveStatus.UNBOUNDED,
    "inforunbd": SolveStatus.NUMERICAL,  # infeasible or unbounded: not a proof of either
    "timelimit": SolveStatus.TIME_LIMIT,
    "nodelimit": SolveStatus.ITERATION_LIMIT,
    "totalnodelimit": SolveStatus.ITERATION_LIMIT,
    "stallnodelimit": SolveStatus.ITERATION_LIMIT,
    "gaplimit": SolveStatus.OPTIMAL,  # optimal within the gap asked for
    "memlimit": SolveStatus.NUMERICAL,
    "userinterrupt": SolveStatus.INTERRUPTED,
    "terminate": SolveStatus.INTERRUPTED,
}


class Scip(SolverBackend):
    name = "scip"

    def __init__(self):
        try:
            import pyscipopt
        except ImportError as exc:
            raise SolverError("--confirm needs SCIP: pip install 'hypercheck[confirm]' (pyscipopt)") from exc
        self._scip = pyscipopt
        self.exact_note = ""
        self.exact = self._exact_available()

    def _exact_available(self) -> bool:
        """Whether this SCIP was built with exact rational solving (it says so on stderr when not)."""
        m = self._scip.Model()
        m.hideOutput()
        if not hasattr(m, "enableExactSolving"):
            return False
        with native_output_silenced(2):
            try:
                m.enableExactSolving(True)
            except Exception as exc:  # pyscipopt raises a plain Exception ("SCIP: unspecified error!")
                # Not a fault of any solve: this SCIP has no exact mode. Every answer says so.
                self.exact_note = f"no exact mode in this SCIP ({exc})"
                return False
        return True

    def _model(self, problem: MILP, limits: Limits, exact: bool):
        m = self._scip.Model()
        m.hideOutput()
        if exact:
            m.enableExactSolving(True)
        seconds = limits.solve_seconds()
        if seconds is not None:
            m.setParam("limits/time", float(seconds))
        if limits.node_limit is not None:
            m.setParam("limits/nodes", int(limits.node_limit))
        m.setParam("limits/gap", float(limits.mip_gap))
        m.setParam("randomization/randomseedshift", 0)
        xs = []
        for j in range(problem.n_vars):
            lb, ub = float(problem.lb[j]), float(problem.ub[j])
            integer = bool(problem.integrality[j]) if len(problem.integrality) else False
            vtype = "B" if integer and lb >= 0 and ub <= 1 else "I" if integer else "C"
            xs.append(m.addVar(lb=None if lb == -np.inf else lb, ub=None if ub == np.inf else ub, vtype=vtype))
        A = problem.A.tocsr()
        for r in range(problem.n_rows):
            cols = A.indices[A.indptr[r]:A.indptr[r + 1]]
            vals = A.data[A.indptr[r]:A.indptr[r + 1]]
            lo, hi = float(problem.row_lo[r]), float(problem.row_hi[r])
            expr = self._scip.quicksum(float(v) * xs[int(c)] for c, v in zip(cols, vals))
            if lo == hi:
                m.addCons(expr == lo)
            else:
                if lo > -np.inf:
                    m.addCons(expr >= lo)
                if hi < np.inf:
                    m.addCons(expr <= hi)
        m.setObjective(self._scip.quicksum(float(c) * xs[j] for j, c in enumerate(problem.c) if c != 0.0), "minimize")
        return m, xs

    def solve(self, problem: MILP, limits: Limits, *, hint: Hint | None = None) -> MILPResult:
        return self._solve(problem, limits, (), self.exact)

    def solve_convex(self, problem: MILP, terms, limits: Limits) -> MILPResult:
        """The MILP with its convex cost terms stated exactly (a MIQP or MISOCP): ``s_t >= f(d_t)``.

        ``terms`` are :class:`~hypercheck.solve.encode.convex.ConvexTerm`; each epigraph column
        gets the constraint ``s_t >= ||d_t||^2`` (``squared``) or ``s_t^2 >= ||d_t||^2`` with
        ``s_t >= 0`` (``2``, a second-order cone), which SCIP solves as nonlinear constraints.
        Floating point: SCIP's exact mode does not take nonlinear constraints.
        """
        return self._solve(problem, limits, tuple(terms), False)

    def _solve(self, problem: MILP, limits: Limits, terms: tuple, exact: bool) -> MILPResult:
        """Solve, and check SCIP's solution against ``problem``: one that does not check is solved again
        without presolving, and if that one does not check either, the answer is numerical trouble.

        SCIP 10.0's presolving returned, on a well-scaled 419-variable MILP of hypercheck's
        (EitherOr's objective phase), an "optimal" solution with fractional binaries that its own
        check accepted, at a cost below the true optimum; without presolving it solved the MILP
        right. A solution that is not one of the MILP's is never handed on.
        """
        t0 = time.perf_counter()
        def fault(r: MILPResult) -> str | None:
            return None if r.x is None else problem.check_solution(r.x, r.objective)

        res = self._once(problem, limits, terms, exact, presolve=True)
        note = ""
        if (why := fault(res)) is not None:
            res = self._once(problem, limits, terms, exact, presolve=False)
            note = f"; its presolved solution did not check ({why}): solved again without presolving"
            if (why := fault(res)) is not None:
                return MILPResult(SolveStatus.NUMERICAL, None, None, None, None, time.perf_counter() - t0,
                                  f"{res.message}{note}, and that solution did not check either ({why})", res.nodes)
        return MILPResult(res.status, res.x, res.objective, res.bound, None, time.perf_counter() - t0,
                          res.message + note, res.nodes)

    def _once(self, problem: MILP, limits: Limits, terms: tuple, exact: bool, *, presolve: bool) -> MILPResult:
        m, xs = self._model(problem, limits, exact)
        if not presolve:
            m.setPresolve(self._scip.SCIP_PARAMSETTING.OFF)
        q = self._scip.quicksum
        for term in terms:
            for t in range(len(term.epigraph)):
                comps = [q(float(v) * xs[int(c)] for c, v in zip(term.cols[t, k], term.vals[t, k]) if v != 0.0)
                         for k in range(term.cols.shape[1])]
                sq = q(e * e for e in comps)
                s = xs[int(term.epigraph[t])]
                m.addCons(s >= sq if term.norm == "squared" else s * s >= sq)
        m.optimize()
        word = m.getStatus()
        status = _STATUS.get(word)
        if status is None:
            status = SolveStatus.NUMERICAL
        has = m.getNSols() > 0 and status is not SolveStatus.INFEASIBLE
        x = np.array([m.getVal(v) for v in xs]) if has else None
        obj = float(m.getObjVal()) + problem.c0 if has else None
        bound = None
        if status is SolveStatus.OPTIMAL and (problem.n_integer or terms):
            bound = float(m.getDualbound()) + problem.c0
        if terms:
            mode = "floating point, nonlinear constraints"
        else:
            mode = "exact rational" if exact else "; ".join(x for x in ("floating point", self.exact_note) if x)
        return MILPResult(status, x, obj, bound, None, 0.0, f"SCIP ({mode}): {word}", int(m.getNNodes()))

    def feasible_point(self, A, b, lo, hi):
        raise SolverError("the SCIP backend only confirms MILP infeasibility")
