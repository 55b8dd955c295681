"""hypercheck's MILP encoding vs stlpy's, on the same HiGHS, in one process.

For each stlpy scenario and horizon:

* hypercheck: the spec in specs/stlpy/ is encoded (phase 1 of SolvePlan: one
  shared margin, maximised, rho >= 0) and the MILP handed to highspy directly;
* stlpy: its GurobiMICPSolver builds the model (robustness_cost=True, no
  quadratic cost, the examples' state and input bounds), gurobipy writes it as
  MPS (the size-limited licence of PyPI's gurobipy allows that), and highspy
  reads and solves it.

Both solves use the same highspy, the same options (MIP gap 1e-4, the same time
limit, HiGHS's default threads) and run back to back.  hypercheck's own path
(solve_plan: encode, the default backend, decode, validation by the monitor) is
timed as well, and its plan is then fixed in stlpy's model: solved, that must
give the plan the robustness hypercheck gives it, or the two models are not of
the same problem.

Needs bench/requirements.txt.
"""

from __future__ import annotations

import re
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
MIP_GAP = 1e-4

# name, spec file, stlpy scenario factory (T -> scenario), x0, state bounds (lo, hi), horizons of the main table
SCENARIOS = [
    ("ReachAvoid", "reach_avoid", lambda T: _stlpy().ReachAvoid((7, 8, 8, 9), (3, 5, 4, 6), T), (1, 2, 0, 0),
     ((0, 0, -1, -1), (10, 10, 1, 1)), (10, 40)),
    ("EitherOr", "either_or",
     lambda T: _stlpy().EitherOr((7, 8, 8, 9), (1, 2, 6, 7), (7, 8, 4.5, 5.5), (3, 5, 4, 6), T, 5), (2, 2, 0, 0),
     ((0, 0, -1, -1), (10, 10, 1, 1)), (20,)),
    ("NarrowPassage", "narrow_passage", lambda T: _stlpy().NarrowPassage(T), (3, 3.6, 0, 0),
     ((0, 0, -1, -1), (10, 10, 1, 1)), (25,)),
    ("RandomMultitarget", "random_multitarget", lambda T: _stlpy().RandomMultitarget(1, 5, 2, T, seed=0),
     (5, 2, 0, 0), ((0, 0, -1, -1), (10, 10, 1, 1)), (25,)),
    ("DoorPuzzle", "door_puzzle", lambda T: _stlpy().DoorPuzzle(T, 2), (6, 1, 0, 0),
     ((0, 0, -2, -2), (15, 10, 2, 2)), (25,)),
    ("SteppingStones", "stepping_stones", lambda T: _stlpy().SteppingStones(15, T, seed=1), (2, 1.3, 0, 0),
     ((0, 0, -1, -1), (10, 10, 1, 1)), (15,)),
]
# Variants of the scenarios (other horizons, seeds, door counts; all feasible), the same tuple shape.
# Issue 14: the "always in one of these boxes" tasks were where hypercheck lost.
VARIANTS = [
    ("SteppingStones", "stepping_stones", SCENARIOS[5][2], (2, 1.3, 0, 0), ((0, 0, -1, -1), (10, 10, 1, 1)), (20,)),
    ("SteppingStones seed 2", "stepping_stones_seed2", lambda T: _stlpy().SteppingStones(15, T, seed=2), (2.5, 1.5, 0, 0),
     ((0, 0, -1, -1), (10, 10, 1, 1)), (15,)),
    ("DoorPuzzle 1 door", "door_puzzle_1doors", lambda T: _stlpy().DoorPuzzle(T, 1), (6, 1, 0, 0),
     ((0, 0, -2, -2), (15, 10, 2, 2)), (25,)),
    ("DoorPuzzle 3 doors", "door_puzzle_3doors", lambda T: _stlpy().DoorPuzzle(T, 3), (6, 1, 0, 0),
     ((0, 0, -2, -2), (15, 10, 2, 2)), (25,)),
    ("RandomMultitarget", "random_multitarget", SCENARIOS[3][2], (5, 2, 0, 0), ((0, 0, -1, -1), (10, 10, 1, 1)),
     (30,)),
    ("ReachAvoid", "reach_avoid", SCENARIOS[0][2], (1, 2, 0, 0), ((0, 0, -1, -1), (10, 10, 1, 1)), (30,)),
]
SIMPLIFY = {"EitherOr", "NarrowPassage", "DoorPuzzle", "SteppingStones"}
SWEEP = ("ReachAvoid", "EitherOr"), (10, 20, 30, 40, 50, 60)


def _stlpy():
    import stlpy.benchmarks as B

    return B


# ------------------------------------------------------------------ building the two models

def hypercheck_spec(file: str, T: int):
    from hypercheck import api

    text = (ROOT / "specs" / "stlpy" / f"{file}.hstl").read_text()
    text, n = re.subn(r"^param T = \d+$", f"param T = {T}", text, flags=re.M)
    assert n == 1, f"{file}: no 'param T' line"
    return api.loads(text, f"specs/stlpy/{file}.hstl (T={T})")


def hypercheck_milp(spec):
    """Phase 1 of SolvePlan as it runs in synth: (MILP, Python-side encode seconds)."""
    from hypercheck.solve.encode import Margins, encode
    from hypercheck.solve.plan import instances_of
    from hypercheck.solve.problem import Problem

    t0 = time.perf_counter()
    n_dec, instances = instances_of(spec, None)
    enc = encode(Problem(spec, spec.body, n_dec, instances), margins=Margins("shared", 0.0), phase_one=True)
    return enc.milp, time.perf_counter() - t0


def stlpy_mps(name: str, make, x0, bounds, T: int, path: Path, plan=None) -> tuple[float, dict]:
    """Build stlpy's model and write it as MPS; (Python-side build seconds, its size).

    ``plan``: ``(states (T+1, nx), inputs (T, nu))`` to fix in the model (its last input, which
    reaches no state, stays free), so that solving it asks stlpy's encoding what the plan is worth.
    """
    import contextlib
    import io

    from stlpy.solvers import GurobiMICPSolver

    t0 = time.perf_counter()
    sc = make(T)
    spec = sc.GetSpecification()
    if name.split()[0] in SIMPLIFY:
        spec.simplify()
    with contextlib.redirect_stdout(io.StringIO()):
        # stlpy's horizon T is x_0 .. x_T (its solvers add the 1 themselves), as hypercheck's is.
        solver = GurobiMICPSolver(spec, sc.GetSystem(), np.array(x0, float), T, robustness_cost=True,
                                  verbose=False)
        solver.AddControlBounds(np.array([-0.5, -0.5]), np.array([0.5, 0.5]))
        solver.AddStateBounds(np.array(bounds[0], float), np.array(bounds[1], float))
        # stlpy sets its objective (-rho) only in Solve(); set it here the same way.
        import gurobipy as gp

        solver.model.setObjective(solver.cost, gp.GRB.MINIMIZE)
        if plan is not None:
            states, inputs = plan
            solver.model.addConstr(solver.x == np.asarray(states, float).T)
            solver.model.addConstr(solver.u[:, :T] == np.asarray(inputs, float).T)
        solver.model.update()
    build = time.perf_counter() - t0
    m = solver.model
    solver.model.write(str(path))
    return build, {"variables": m.NumVars, "binaries": m.NumIntVars, "rows": m.NumConstrs}


# ------------------------------------------------------------------ solving with highspy

def _highs(time_limit: float, seed: int = 0):
    import highspy

    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    h.setOptionValue("mip_rel_gap", MIP_GAP)
    h.setOptionValue("time_limit", float(time_limit))
    h.setOptionValue("random_seed", int(seed))
    return h


def _result(h, t0, c0):
    import highspy

    seconds = time.perf_counter() - t0
    cpu = time.process_time() - c0  # HiGHS's threads run in this process
    status = h.getModelStatus()
    info = h.getInfo()
    names = {highspy.HighsModelStatus.kOptimal: "optimal", highspy.HighsModelStatus.kTimeLimit: "time limit",
             highspy.HighsModelStatus.kInfeasible: "infeasible"}
    has = info.primal_solution_status == 2  # kSolutionStatusFeasible
    obj = info.objective_function_value if has else None
    return {"seconds": seconds, "cpu": cpu, "nodes": int(info.mip_node_count), "status": names.get(status, h.modelStatusToString(status)),
            "rho": None if obj is None else -obj, "bound": -info.mip_dual_bound if has else None}


def solve_hypercheck_on_highs(milp, time_limit: float, seed: int = 0) -> dict:
    import highspy

    h = _highs(time_limit, seed)
    A = milp.A.tocsc()
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = milp.n_vars, milp.n_rows
    lp.col_cost_ = np.asarray(milp.c, float)
    lp.offset_ = float(milp.c0)
    lp.col_lower_, lp.col_upper_ = np.asarray(milp.lb, float), np.asarray(milp.ub, float)
    lp.row_lower_, lp.row_upper_ = np.asarray(milp.row_lo, float), np.asarray(milp.row_hi, float)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = A.indptr, A.indices, A.data
    lp.integrality_ = [highspy.HighsVarType.kInteger if i else highspy.HighsVarType.kContinuous
                       for i in milp.integrality]
    h.passModel(lp)
    t0, c0 = time.perf_counter(), time.process_time()
    h.run()
    return _result(h, t0, c0)


def solve_mps_on_highs(path: Path, time_limit: float, seed: int = 0) -> dict:
    h = _highs(time_limit, seed)
    h.readModel(str(path))
    t0, c0 = time.perf_counter(), time.process_time()
    h.run()
    return _result(h, t0, c0)


# ------------------------------------------------------------------ one comparison

def compare(name, file, make, x0, bounds, T, time_limit, runs, check_plan=True):
    from hypercheck.solve.limits import Limits
    from hypercheck.solve.portfolio import solve_plan
    from hypercheck.solve.verdict import plan_status

    spec = hypercheck_spec(file, T)
    hc, st, enc_times, build_times, e2e = [], [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        mps = Path(tmp) / "stlpy.mps"
        for k in range(runs):
            milp, enc = hypercheck_milp(spec)
            enc_times.append(enc)
            build, ssize = stlpy_mps(name, make, x0, bounds, T, mps)
            build_times.append(build)
            # Run k uses HiGHS's random seed k on both models: HiGHS is deterministic for a seed, so
            # repeats with one seed measure only the machine's noise, while the seeds' median measures
            # the encoding rather than the luck of one branching path.  The order alternates, so that
            # neither always runs on a warm cache; a side cut off at the limit is not run again (its
            # figure is a bound, and more runs would say the same at the limit's cost).
            jobs = [("hc", lambda: solve_hypercheck_on_highs(milp, time_limit, k)),
                    ("st", lambda: solve_mps_on_highs(mps, time_limit, k))]
            for side, job in (jobs if k % 2 == 0 else jobs[::-1]):
                done = hc if side == "hc" else st
                if not any(r["status"] == "time limit" for r in done):
                    done.append(job())
        t0 = time.perf_counter()
        out = solve_plan(spec, limits=Limits.of(spec.options, time_limit=time_limit))
        e2e.append(time.perf_counter() - t0)
        in_stlpy = None
        if check_plan and out.judged is not None:
            # The same problem on both sides: hypercheck's plan, fixed in stlpy's model, must be a
            # solution there of the robustness hypercheck's monitor gives it.
            tr = out.judged.traces[0]
            stlpy_mps(name, make, x0, bounds, T, mps, plan=(tr.states, tr.inputs))
            in_stlpy = solve_mps_on_highs(mps, 60.0)
    return {"name": name, "T": T, "hsize": milp.size(), "ssize": ssize, "hc": hc, "st": st, "enc": enc_times,
            "build": build_times, "e2e": e2e[0], "e2e_status": plan_status(out),
            "e2e_rho": out.judged.robustness if out.judged is not None else None, "limit": time_limit,
            "in_stlpy": in_stlpy}


def _med(rs, key="seconds"):
    return statistics.median(r[key] for r in rs)


def _limited(rs) -> bool:
    """A side cut off at the time limit in any of its runs (its figures are then bounds)."""
    return any(r["status"] == "time limit" for r in rs)


def _last(rs) -> dict:
    """The run whose result a cell shows: the one cut off, if any, else the last."""
    return next((r for r in rs if r["status"] == "time limit"), rs[-1])


def _nodes(rs) -> str:
    return f"{statistics.median(r['nodes'] for r in rs):.0f}"


def _cell(rs, limit):
    r = _last(rs)
    t = _med(rs)
    spread = f" ({min(x['seconds'] for x in rs):.3g}-{max(x['seconds'] for x in rs):.3g})" if len(rs) > 1 else ""
    if _limited(rs):
        return f">{limit:g} (limit)", f"time limit, incumbent {_r(r['rho'])}, bound {_r(r['bound'])}"
    return f"{t:.3g}{spread}", f"{r['status']}, rho {_r(r['rho'])}"


def _r(v):
    return "none" if v is None else f"{v:.4g}"


def _agree(c) -> str:
    a, b = _last(c["hc"]), _last(c["st"])
    if a["status"] == b["status"] == "infeasible":
        return "both infeasible"
    if "infeasible" in (a["status"], b["status"]) and "optimal" in (a["status"], b["status"]):
        return f"**NO** (hc {a['status']}, stlpy {b['status']})"
    if a["status"] == b["status"] == "optimal":
        ok = all(abs(x["rho"] - y["rho"]) <= 2 * MIP_GAP * max(1.0, abs(x["rho"])) + 1e-6
                 for x in c["hc"] for y in c["st"])
        return "yes" if ok else f"**NO** ({_r(a['rho'])} vs {_r(b['rho'])})"
    if a["status"] == "optimal" and b["rho"] is not None:
        # stlpy's run was cut off: its incumbent must not beat the proved optimum, its bound must not undercut it.
        ok = b["rho"] <= a["rho"] + 1e-6 and (b["bound"] is None or b["bound"] >= a["rho"] - 1e-6)
        return "consistent (stlpy cut off)" if ok else "**NO**"
    return "n/a"


def _plan_in_stlpy(c) -> str:
    """What stlpy's model makes of hypercheck's end-to-end plan."""
    r = c["in_stlpy"]
    if r is None:
        return "n/a"
    if r["status"] != "optimal":
        return f"**{r['status']}**"
    same = abs(r["rho"] - c["e2e_rho"]) <= 1e-6 * max(1.0, abs(c["e2e_rho"]))
    return f"rho {_r(r['rho'])}" if same else f"**rho {_r(r['rho'])}** (hc {_r(c['e2e_rho'])})"


def _ratio(c) -> str:
    """stlpy's CPU seconds over hypercheck's (medians), the target's measure."""
    a, b = _last(c["hc"]), _last(c["st"])
    ta, tb = max(_med(c["hc"], "cpu"), 1e-6), _med(c["st"], "cpu")
    if b["status"] == "time limit" and a["status"] == "optimal":
        return f">{tb / ta:.0f}x"
    if a["status"] == b["status"] == "optimal":
        return f"{tb / ta:.1f}x"
    return "n/a"


def run(quick: bool = False, main_limit: float = 120.0, sweep_limit: float = 60.0) -> tuple[str, list]:
    runs = 1 if quick else 3
    rows = []
    for name, file, make, x0, bounds, horizons in SCENARIOS + ([] if quick else VARIANTS):
        for T in horizons:
            if quick and T > 25:
                continue
            rows.append(compare(name, file, make, x0, bounds, T, 20.0 if quick else main_limit, runs))
    lines = [
        "## STL planning: hypercheck's encoding vs stlpy's, same HiGHS",
        "",
        f"Both MILPs solved by highspy {_highs_version()} in this process, MIP gap {MIP_GAP:g}, same time limit,"
        " HiGHS's default threads; solve times and node counts are medians over up to "
        f"{runs} runs, run k with HiGHS's random seed k on both models (HiGHS is deterministic for a seed, so"
        " the seeds' median measures the encoding, not the luck of one branching path; a side that hits the"
        " time limit is not run again)."
        f" stlpy {_version('stlpy')}, its model"
        " exported as MPS by gurobipy. `hc` is hypercheck, `stlpy` stlpy's encoding; `end to end` is `hypercheck"
        " synth`'s own path (encode, HiGHS through highspy on one thread, decode, re-simulation, monitor). `speed-up` is the ratio of"
        " the CPU seconds of the solves (medians), `nodes` the branch-and-bound nodes HiGHS reports (hc / stlpy)."
        " `hc plan in stlpy` is stlpy's model solved with the end-to-end plan's states and inputs fixed: the"
        " robustness stlpy's encoding gives that plan (it must be hypercheck's, so that both sides solve the same"
        " problem)."
        " The rows after the six scenarios are variants (other horizons, seeds, door counts).",
        "",
        "| scenario | T | hc vars / bin / rows | stlpy vars / bin / rows | hc solve s | hc result | stlpy solve s |"
        " stlpy result | speed-up | nodes | optima agree | hc plan in stlpy | hc encode s (% of solve) |"
        " stlpy build s | end to end s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in rows:
        hs, ss = c["hsize"], c["ssize"]
        ht, hr = _cell(c["hc"], c["limit"])
        st_, sr = _cell(c["st"], c["limit"])
        enc = statistics.median(c["enc"])
        share = 100 * enc / max(_med(c["hc"]), 1e-9)
        lines.append(
            f"| {c['name']} | {c['T']} | {hs['variables']} / {hs['binaries']} / {hs['rows']} |"
            f" {ss['variables']} / {ss['binaries']} / {ss['rows']} | {ht} | {hr} | {st_} | {sr} | {_ratio(c)} |"
            f" {_nodes(c['hc'])} / {_nodes(c['st'])} |"
            f" {_agree(c)} | {_plan_in_stlpy(c)} | {enc:.3f} ({share:.0f}%) | {statistics.median(c['build']):.2f} |"
            f" {c['e2e']:.2f} ({c['e2e_status']}, rho {_r(c['e2e_rho'])}) |")
    return "\n".join(lines), rows


def sweep(quick: bool = False, limit: float = 60.0) -> tuple[str, list]:
    names, horizons = SWEEP
    if quick:
        horizons = horizons[:2]
    out = []
    for name, file, make, x0, bounds, _ in SCENARIOS:
        if name not in names:
            continue
        for T in horizons:
            out.append(compare(name, file, make, x0, bounds, T, 20.0 if quick else limit, 1, check_plan=False))
    lines = ["### Time vs horizon (one run each, time limit {:g} s)".format(20.0 if quick else limit), "",
             "| scenario | T | hc binaries | stlpy binaries | hc solve s | stlpy solve s | speed-up | hc / stlpy nodes |"
             " optima agree |",
             "|---|---|---|---|---|---|---|---|---|"]
    for c in out:
        ht, _ = _cell(c["hc"], c["limit"])
        st_, _ = _cell(c["st"], c["limit"])
        lines.append(f"| {c['name']} | {c['T']} | {c['hsize']['binaries']} | {c['ssize']['binaries']} | {ht} | {st_} |"
                     f" {_ratio(c)} | {c['hc'][-1]['nodes']} / {c['st'][-1]['nodes']} | {_agree(c)} |")
    return "\n".join(lines), out


def plot_sweep(points, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=110)
    for name, colour in (("ReachAvoid", "#1f4e9c"), ("EitherOr", "#c0392b")):
        pts = [c for c in points if c["name"] == name]
        if not pts:
            continue
        T = [c["T"] for c in pts]
        ax.plot(T, [c["hc"][-1]["seconds"] for c in pts], "o-", color=colour, label=f"{name}, hypercheck")
        ax.plot(T, [c["st"][-1]["seconds"] for c in pts], "s--", color=colour, alpha=0.7, label=f"{name}, stlpy")
        for c in pts:
            if c["st"][-1]["status"] == "time limit":
                ax.annotate("limit", (c["T"], c["st"][-1]["seconds"]), fontsize=7, xytext=(3, 3),
                            textcoords="offset points")
    ax.set_yscale("log")
    ax.set_xlabel("horizon T")
    ax.set_ylabel("HiGHS solve time (s)")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=8)
    ax.set_title("MILP solve time vs horizon (same highspy, same options)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _version(pkg):
    from importlib.metadata import version

    return version(pkg)


def _highs_version():
    import highspy

    h = highspy.Highs()
    return f"{h.versionMajor()}.{h.versionMinor()}.{h.versionPatch()}"
