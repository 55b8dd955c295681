"""Quadratic input cost on stlpy's scenarios: hypercheck's outer approximation against SCIP's and Gurobi's MIQP.

    python bench/quadratic_bench.py [--time-limit 120]

For ReachAvoid (T = 10), EitherOr (T = 20) and NarrowPassage (T = 25), the spec in
``specs/stlpy/`` with its objective replaced by ``minimize effort(a, squared)``:

* **hypercheck**: ``api.synth`` end to end (phase 1, then the objective by outer
  approximation on HiGHS: tangent cuts until the proved gap is half the MIP gap of 1e-4);
* **SCIP** and **Gurobi** solve *the same problem*: hypercheck's phase-2 MILP (the formula
  held at robustness >= 1e-6, hypercheck's floor for "holds") with the squared norms stated
  exactly, as a MIQP (``s_t >= u_t . u_t``), MIP gap 1e-4, one thread each;
* **stlpy + Gurobi**: stlpy's own encoding (``GurobiMICPSolver``, ``AddQuadraticCost`` with
  R = I, robustness >= 0 instead of the 1e-6 floor), where the size-limited licence of
  PyPI's gurobipy allows the model (2,000 variables and rows).

CPU seconds are the process's (``time.process_time``) around each solve; wall beside them.
The optimum of each side and its proved gap are reported; hypercheck's must equal Gurobi's on
the same problem within 1e-3 relative (issue 31). Needs bench/requirements.txt (gurobipy,
stlpy) and the ``confirm`` extra (pyscipopt).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import re
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
GAP = 1e-4
CASES = [("ReachAvoid", "reach_avoid", 10), ("EitherOr", "either_or", 20), ("NarrowPassage", "narrow_passage", 25)]


def spec_of(file: str, T: int):
    from hypercheck import api

    text = (ROOT / "specs" / "stlpy" / f"{file}.hstl").read_text()
    text, n = re.subn(r"^param T = \d+$", f"param T = {T}", text, flags=re.M)
    assert n == 1
    text, n = re.subn(r"^(maximize|minimize) .*$", "minimize effort(a, squared)", text, flags=re.M)
    assert n == 1
    return api.loads(text, f"specs/stlpy/{file}.hstl (T={T}, minimize effort(a, squared))")


def phase_two(spec):
    """hypercheck's objective MILP (margins held at the floor) and its convex terms."""
    from hypercheck.solve.encode import Margins, encode
    from hypercheck.solve.plan import instances_of
    from hypercheck.solve.problem import Problem
    from hypercheck.tolerances import margin_floor

    n_dec, instances = instances_of(spec, None)
    problem = Problem(spec, spec.body, n_dec, instances, spec.objective)
    enc = encode(problem, margins=Margins("shared", margin_floor(0.0)), phase_one=False)
    return enc.milp, enc.convex


def timed(fn):
    c0, w0 = time.process_time(), time.perf_counter()
    out = fn()
    return out, time.process_time() - c0, time.perf_counter() - w0


def run_hypercheck(spec, limit):
    from hypercheck import api

    out, cpu, wall = timed(lambda: api.synth(spec, time_limit=limit, mip_gap=GAP))
    return {"objective": out.objective, "true": out.objective, "gap": out.relative_gap, "optimal": out.optimal,
            "cpu": cpu, "wall": wall, "note": f"{out.cuts} cuts; the objective is the cost on the plan's traces"}


def run_scip(spec, milp, terms, limit):
    from hypercheck.solve.backends.scip import Scip
    from hypercheck.solve.limits import Limits

    scip = Scip()
    lim = Limits.of(spec.options, solve_time_limit=limit, mip_gap=GAP)
    res, cpu, wall = timed(lambda: scip.solve_convex(milp, terms, lim))
    gap = true = None
    if res.x is not None:
        from hypercheck.solve.encode.convex import true_objective

        true = true_objective(milp, terms, res.x)
    if res.objective is not None and res.bound is not None and res.objective:
        gap = (res.objective - res.bound) / abs(res.objective)
    return {"objective": res.objective, "true": true, "gap": gap, "optimal": res.status.value == "optimal",
            "cpu": cpu, "wall": wall, "note": res.message}


def run_gurobi(milp, terms, limit):
    import gurobipy as gp

    m = gp.Model()
    m.Params.OutputFlag = 0
    m.Params.Threads = 1
    m.Params.MIPGap = GAP
    m.Params.TimeLimit = limit
    vtype = [gp.GRB.INTEGER if i else gp.GRB.CONTINUOUS for i in milp.integrality]
    lb = [v if np.isfinite(v) else -gp.GRB.INFINITY for v in milp.lb]
    ub = [v if np.isfinite(v) else gp.GRB.INFINITY for v in milp.ub]
    x = m.addMVar(milp.n_vars, lb=lb, ub=ub, vtype=vtype)
    A = milp.A.tocsr()
    lo, hi = milp.row_lo, milp.row_hi
    eq = np.isfinite(lo) & np.isfinite(hi) & (lo == hi)
    ge = np.isfinite(lo) & ~eq
    le = np.isfinite(hi) & ~eq
    if eq.any():
        m.addConstr(A[eq] @ x == lo[eq])
    if ge.any():
        m.addConstr(A[ge] @ x >= lo[ge])
    if le.any():
        m.addConstr(A[le] @ x <= hi[le])
    xs = x.tolist()
    for term in terms:
        for t in range(len(term.epigraph)):
            comps = [gp.quicksum(float(v) * xs[int(c)] for c, v in zip(term.cols[t, k], term.vals[t, k]) if v)
                     for k in range(term.cols.shape[1])]
            m.addQConstr(xs[int(term.epigraph[t])] >= gp.quicksum(e * e for e in comps))
    m.setObjective(milp.c @ x + milp.c0, gp.GRB.MINIMIZE)
    try:
        _, cpu, wall = timed(m.optimize)
    except gp.GurobiError as exc:  # the size-limited licence
        return {"objective": None, "true": None, "gap": None, "optimal": False, "cpu": None, "wall": None,
                "note": str(exc)}
    has = m.SolCount > 0
    true = None
    if has:
        from hypercheck.solve.encode.convex import true_objective

        true = true_objective(milp, terms, np.asarray(x.X))
    return {"objective": m.ObjVal if has else None, "true": true, "gap": m.MIPGap if has else None,
            "optimal": m.Status == gp.GRB.OPTIMAL, "cpu": cpu, "wall": wall,
            "note": f"status {m.Status}, {int(m.NodeCount)} nodes"}


def run_stlpy(name, T, limit):
    import sys

    sys.path.insert(0, str(ROOT / "bench"))
    import gurobipy as gp
    import stlpy_bench as SB
    from stlpy.solvers import GurobiMICPSolver

    row = next(s for s in SB.SCENARIOS if s[0] == name)
    _, _, make, x0, bounds, _ = row
    sc = make(T)
    stl = sc.GetSpecification()
    if name in SB.SIMPLIFY:
        stl.simplify()
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            solver = GurobiMICPSolver(stl, sc.GetSystem(), np.array(x0, float), T, robustness_cost=False,
                                      verbose=False)
            solver.AddControlBounds(np.array([-0.5, -0.5]), np.array([0.5, 0.5]))
            solver.AddStateBounds(np.array(bounds[0], float), np.array(bounds[1], float))
            solver.AddQuadraticCost(np.zeros((4, 4)), np.eye(2))
            solver.model.Params.Threads = 1
            solver.model.Params.MIPGap = GAP
            solver.model.Params.TimeLimit = limit
            (_, u, _, _), cpu, wall = timed(solver.Solve)
    except gp.GurobiError as exc:
        return {"objective": None, "true": None, "gap": None, "optimal": False, "cpu": None, "wall": None,
                "note": str(exc)}
    m = solver.model
    has = m.SolCount > 0
    # stlpy's cost sums u_t' R u_t over t = 0..T (its last input reaches no state; it is 0 at the optimum).
    return {"objective": m.ObjVal if has else None, "true": m.ObjVal if has else None,
            "gap": m.MIPGap if has else None, "optimal": m.Status == gp.GRB.OPTIMAL, "cpu": cpu, "wall": wall,
            "note": f"status {m.Status}, {m.NumVars} vars, {m.NumConstrs} rows"}


def _f(v, fmt="{:.6g}"):
    return "n/a" if v is None else fmt.format(v)


def run(limit: float = 120.0) -> str:
    lines = ["| scenario | T | solver | CPU s | wall s | objective (solver's) | true cost of its solution |"
             " proved gap (rel.) | optimal | true cost vs hypercheck's (rel.) | note |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, file, T in CASES:
        spec = spec_of(file, T)
        milp, terms = phase_two(spec)
        rows = [("hypercheck (HiGHS, outer approximation)", run_hypercheck(spec, limit)),
                ("SCIP MIQP, same problem", run_scip(spec, milp, terms, limit)),
                ("Gurobi MIQP, same problem", run_gurobi(milp, terms, limit)),
                ("stlpy + Gurobi (its encoding, rho >= 0)", run_stlpy(name, T, limit))]
        ref = rows[0][1]["true"]
        for label, r in rows:
            rel = None if ref is None or r["true"] is None else (r["true"] - ref) / abs(ref)
            lines.append(f"| {name} | {T} | {label} | {_f(r['cpu'], '{:.2f}')} | {_f(r['wall'], '{:.2f}')} |"
                         f" {_f(r['objective'], '{:.8g}')} | {_f(r['true'], '{:.8g}')} | {_f(r['gap'], '{:.1e}')} |"
                         f" {r['optimal']} | {_f(rel, '{:+.1e}')} | {r['note'][:90]} |")
        print("\n".join(lines[-4:]), flush=True)
    return "\n".join(lines)


def section(quick: bool = False) -> str:
    """The section of docs/performance.md (``quick``: a 20 s limit per solve)."""
    intro = ("## Quadratic costs: outer approximation against SCIP's and Gurobi's MIQP\n\n"
             "stlpy's scenarios with `minimize effort(a, squared)` in place of their objective (`bench/quadratic_bench.py`)."
             " hypercheck runs `api.synth` end to end (its outer approximation on HiGHS, MIP gap 1e-4, half of it"
             " proved); SCIP and Gurobi solve *the same problem*: hypercheck's objective MILP (robustness held at the"
             " 1e-6 floor) with the squared norms stated exactly as quadratic constraints, one thread, MIP gap 1e-4."
             " stlpy's own encoding through Gurobi (`AddQuadraticCost`) is tried where the size-limited licence of"
             " PyPI's gurobipy takes the model. CPU seconds of the process. A solver's objective holds each quadratic"
             " constraint to its feasibility tolerance, so the true cost of its solution (every epigraph at its"
             " input's true square) is given beside it, and compared with hypercheck's.\n\n")
    return intro + run(20.0 if quick else 120.0)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--time-limit", type=float, default=120.0)
    args = ap.parse_args()
    print(run(args.time_limit))
