"""The acceptance benchmark of issue 29: the case studies from starts drawn fresh at every run.

    python bench/acceptance_bench.py                       # every case, the issue's counts, a fresh seed
    python bench/acceptance_bench.py --seed 123456789      # replay a run (the seed is printed)
    python bench/acceptance_bench.py --cases anon4 anon5 --starts 5 --time-limit 60
    python bench/acceptance_bench.py --geometry            # the reach of each destination from the hub

Every run draws its seed at random unless ``--seed`` is given, and prints it; the
starts are never a fixed list.  One stream of offsets is drawn from the seed (x
and y uniform in +-0.2, the heading in +-0.1) and each case takes the first N of
them, added to its spec's own initial state, so a case run alone with the same
seed sees the same starts.

Per start and case, in a worker process (one for the whole run, so that timings
are of a warm process; a start that overruns its budget by far is killed and the
worker replaced):

1. the task of `a` alone (the conjuncts of the body that mention `a` only, the
   other traces fixed) is planned, bounded by the time limit.  A start is left out
   only when that is proved infeasible; one the planner merely fails to plan counts
   (a failure to plan proves nothing).  The table says what it gave.
2. ``api.synth`` (``api.verify`` for the walker) runs with ``time_limit`` set to
   ``--time-limit`` (the whole run's budget, passed through the API's limits); CPU
   seconds (``time.process_time`` of the worker) and wall seconds are taken around
   that call alone.
3. a success is a plan (status ``plan``) that is checked again here: every trace
   starts at the start, the traces are the rollouts of the plan's inputs on the
   true dynamics (``api.simulate``), the monitor finds the original body satisfied
   on them (``api.monitor``), and the traces show the paper's picture.  For
   distinguishability the success is a plan proved to have no counterexample
   (``how`` is ``proved``).  A time-out or an ``unknown`` is a failure.

The share of successes is given with its 95% Wilson score interval.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import math
import multiprocessing as mp
import secrets
import statistics
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
DT = 4  # the anonymity specs' prediction horizon (param DT)


# ----------------------------------------------------------------------------- pictures

def _box(p, lo, hi):
    return (p[..., 0] >= lo[0]) & (p[..., 0] <= hi[0]) & (p[..., 1] >= lo[1]) & (p[..., 1] <= hi[1])


def _region(spec, name):
    return next(r for r in spec.regions if r.name == name)


def _traces(out):
    """The outcome's traces by trace variable."""
    return {n: out.traces[i][:, :2] for i, n in enumerate(out.names)}


def pre_opacity_picture(spec, out) -> tuple[bool, str]:
    """a enters A4; b never does and ends in A5 (the paper's Figure 2)."""
    a4, a5 = _region(spec, "A4"), _region(spec, "A5")
    t = _traces(out)
    a, b = t["a"], t["b"]
    checks = {"a enters A4": _box(a, a4.lo, a4.hi).any(), "b avoids A4": not _box(b, a4.lo, a4.hi).any(),
              "b ends in A5": _box(b[40:42], a5.lo, a5.hi).any()}
    bad = [k for k, v in checks.items() if not v]
    return not bad, "not: " + ", ".join(bad) if bad else ""


def anonymity_picture(spec, out) -> tuple[bool, str]:
    """a ends in XA and, at every premise time, the K traces reach K distinct destinations within DT steps."""
    dests = [(r.lo, r.hi) for r in _region(spec, "XA").members]
    names = [q.name for q in spec.prefix]
    t = _traces(out)
    paths = [t[n] for n in names]
    a = paths[0]
    xa = lambda p: np.any([_box(p, lo, hi) for lo, hi in dests], axis=0)  # noqa: E731
    H = spec.horizon  # the guard is G[0, H - DT] (in stretched specs too)
    premises = [s for s in range(H - DT + 1) if xa(a[s + DT])]
    if not xa(a[H - 2:H + 1]).any():  # the task ends F[H - 1, H] (F[H - 2, H] stretched)
        return False, "a does not end in XA"
    if not premises:
        return False, "no premise time"
    for s in premises:
        # The chain a.pos == b.pos == c.pos ...: each adjacent pair within the tolerance (max-norm).
        if max(np.abs(p[s] - q[s]).max() for p, q in zip(paths, paths[1:])) > spec.tolerance + 1e-9:
            return False, f"not all at one place at step {s}"
        reached = [{k for k, (lo, hi) in enumerate(dests) if _box(p[s:s + DT + 1], lo, hi).any()} for p in paths]
        if not any(len(set(c)) == len(c) for c in itertools.product(*reached)):
            return False, f"no {len(paths)} distinct destinations at step {s}"
    return True, f"premise at {','.join(map(str, premises))}"


# ----------------------------------------------------------------------------- cases

@dataclass(frozen=True)
class Case:
    key: str
    label: str
    path: str
    kind: str  # "plan": a validated plan with the picture; "proof": a plan proved; "verify": holds
    starts: int  # the count
    need: tuple[int, int]  # successes of starts the issue requires
    median: float  # CPU seconds
    slowest: float | None = None
    kw: dict = field(default_factory=dict)
    picture: object = None


CASES = [
    Case("visit", "pre-opacity, must visit A4", "specs/paper/pre_opacity_visit.hstl", "plan", 30, (29, 30),
         2.0, 10.0, picture=pre_opacity_picture),
    Case("literal", "pre-opacity (literal), non-vacuous", "specs/paper/pre_opacity.hstl", "plan", 30, (29, 30),
         2.0, 10.0, kw={"non_vacuous": True}, picture=pre_opacity_picture),
    Case("anon3", "3-anonymity", "specs/paper/anonymity3.hstl", "plan", 30, (29, 30), 5.0,
         picture=anonymity_picture),
    Case("anon4", "4-anonymity, 5 destinations", "specs/paper/anonymity4.hstl", "plan", 10, (9, 10), 10.0,
         picture=anonymity_picture),
    Case("anon5", "5-anonymity, 6 destinations", "specs/paper/anonymity5.hstl", "plan", 10, (9, 10), 20.0,
         picture=anonymity_picture),
    Case("dist", "distinguishability (literal)", "specs/paper/distinguishability.hstl", "proof", 30, (30, 30), 2.0),
    Case("dist_reach", "distinguishability, must end in A3", "specs/paper/distinguishability_reach.hstl", "proof",
         30, (30, 30), 2.0),
    Case("walker", "forall-exists walker (verify)", "bench/specs/walker_forall_exists.hstl", "verify", 3, (3, 3),
         1.0),
]
BY_KEY = {c.key: c for c in CASES}


def wilson(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The 95% Wilson score interval of a proportion."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def offsets(seed: int, n: int) -> np.ndarray:
    """n offsets (dx, dy, dheading) drawn from the seed: +-0.2, +-0.2, +-0.1."""
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-.2, .2, n), rng.uniform(-.2, .2, n), rng.uniform(-.1, .1, n)])


# ----------------------------------------------------------------------------- the worker's side

def _at(spec, x0):
    init = dataclasses.replace(spec.system.init, lo=tuple(map(float, x0)), hi=tuple(map(float, x0)))
    return dataclasses.replace(spec, system=dataclasses.replace(spec.system, init=init))


def _task_alone(spec, time_limit: float) -> tuple[str, str, float]:
    """What planning the first trace's own conjuncts gives (the other traces fixed): status, message, CPU s."""
    from hypercheck import core as C
    from hypercheck.solve.limits import Limits
    from hypercheck.solve.portfolio import solve_plan
    from hypercheck.solve.restrict import conjuncts
    from hypercheck.solve.verdict import plan_status

    own = [g for g in conjuncts(spec.body) if C.traces_used(g) == {0}]
    body = C.And(tuple(own)) if len(own) > 1 else own[0]
    c0 = time.process_time()
    out = solve_plan(spec, body=body, fixed={q: np.zeros((spec.horizon + 1, len(spec.system.states)))
                                             for q in range(1, len(spec.prefix))},
                     limits=Limits.of(spec.options, time_limit=time_limit).started(), use_objective=False)
    return str(plan_status(out)), out.message, time.process_time() - c0


def _checked(spec, out) -> tuple[bool, str]:
    """The plan checked again: it starts at the start, re-simulates to its traces, and satisfies the body."""
    from hypercheck import api

    x0 = np.array(spec.system.init.lo)
    if out.traces is None or out.inputs is None:
        return False, "no traces"
    if not np.allclose(out.traces[:, 0, :], x0, atol=1e-9):
        return False, "a trace does not start at the start"
    sim = api.simulate(spec, out.inputs, x0=out.traces[:, 0, :])
    gap = float(np.max(np.abs(np.asarray(sim.traces.values) - out.traces)))
    if not gap <= 1e-6:
        return False, f"the traces are not the rollouts of the inputs (gap {gap:.2g})"
    mon = api.monitor(spec, out.traces)
    if not mon.satisfied:
        return False, f"the monitor finds the body violated ({mon.robustness:.3g})"
    return True, ""


def _run_start(key: str, x0, time_limit: float, task_limit: float) -> dict:
    from hypercheck import api

    case = BY_KEY[key]
    spec = _at(api.load(ROOT / case.path), x0)
    res = {"counted": True, "task": None}
    try:
        res["task"] = _task_alone(spec, task_limit)
    except Exception as exc:  # noqa: BLE001 - reported, never hidden
        res["task"] = ("error", f"{type(exc).__name__}: {exc}", float("nan"))
    if res["task"][0] == "infeasible":  # proved: no plan of a's own task exists from this start
        res["counted"] = False
        return res
    c0, w0 = time.process_time(), time.perf_counter()
    try:
        out = api.synth(spec, time_limit=time_limit, **case.kw)
    except Exception as exc:  # noqa: BLE001
        res.update(cpu=time.process_time() - c0, wall=time.perf_counter() - w0, status="error", how="",
                   message=f"{type(exc).__name__}: {exc}", ok=False, why="raised")
        return res
    res.update(cpu=time.process_time() - c0, wall=time.perf_counter() - w0, status=str(out.status.value),
               how=str(out.how.value), message=" ".join(out.message.split()))
    res["timed_out"] = res["status"] != "plan" and (res["wall"] >= 0.97 * time_limit
                                                   or "time limit" in res["message"] and "ran out" in res["message"])
    if out.status != "plan":
        res.update(ok=False, why="time-out" if res["timed_out"] else res["status"])
        return res
    ok, why = _checked(spec, out)
    if ok and case.kind == "proof" and res["how"] != "proved":
        ok, why = False, f"plan not proved ({res['how']})"
    if ok and case.picture is not None:
        ok, why = case.picture(spec, out)
        res["picture_note"] = why if ok else ""
        why = "" if ok else "picture " + why
    res.update(ok=ok, why=why)
    return res


def _run_verify(key: str, time_limit: float) -> dict:
    from hypercheck import api

    spec = api.load(ROOT / BY_KEY[key].path)
    c0, w0 = time.process_time(), time.perf_counter()
    out = api.verify(spec, time_limit=time_limit)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    rounds = len(out.rounds)
    ok = out.verdict == "holds"
    return {"counted": True, "cpu": cpu, "wall": wall, "status": str(out.verdict.value),
            "how": str(out.certainty.value), "message": " ".join(out.message.split()), "ok": ok,
            "why": "" if ok else str(out.verdict.value), "rounds": rounds,
            "timed_out": not ok and wall >= 0.97 * time_limit}


def _serve(conn):
    sys.path.insert(0, str(ROOT))
    while True:
        job = conn.recv()
        if job is None:
            return
        fn, args = job
        try:
            conn.send(("ok", {"start": _run_start, "verify": _run_verify}[fn](*args)))
        except Exception as exc:  # noqa: BLE001
            conn.send(("error", f"{type(exc).__name__}: {exc}"))


class Worker:
    """One worker process; a job that overruns its hard bound is killed and the worker replaced."""

    def __init__(self):
        self.ctx = mp.get_context("spawn")
        self.proc = None

    def _spawn(self):
        self.conn, child = self.ctx.Pipe()
        self.proc = self.ctx.Process(target=_serve, args=(child,), daemon=True)
        self.proc.start()

    def call(self, fn, args, hard: float) -> dict:
        if self.proc is None or not self.proc.is_alive():
            self._spawn()
        w0 = time.perf_counter()
        self.conn.send((fn, args))
        if not self.conn.poll(hard):
            self.proc.kill()
            self.proc.join()
            self.proc = None
            return {"counted": True, "cpu": float("nan"), "wall": time.perf_counter() - w0, "status": "killed",
                    "how": "", "message": f"killed by the bench after {hard:.0f} s", "ok": False,
                    "why": "killed", "timed_out": True, "task": ("plan", "", float("nan"))}
        kind, value = self.conn.recv()
        if kind == "error":
            return {"counted": True, "cpu": float("nan"), "wall": time.perf_counter() - w0, "status": "error",
                    "how": "", "message": value, "ok": False, "why": "error", "timed_out": False,
                    "task": ("plan", "", float("nan"))}
        return value

    def close(self):
        if self.proc is not None and self.proc.is_alive():
            self.conn.send(None)
            self.proc.join(10)
            if self.proc.is_alive():
                self.proc.kill()


# ----------------------------------------------------------------------------- the geometry check

def geometry(path: str, hub: tuple[float, float]) -> str:
    """For each destination of XA: the farthest-in point reachable from ``hub`` in DT straight steps.

    A straight run (om = 0) at speed v moves 0.5 v per step, so DT steps reach up to 2.0 in any
    heading (the companions may arrive at the hub with any heading).  For each destination the
    point of the box nearest the hub, pushed 0.1 inside, is the target; the run is simulated on
    the spec's dynamics and the box's robustness at the last step is given (> 0: reached inside).
    """
    from hypercheck import api

    spec = api.load(ROOT / path)
    rows = [f"Destinations of `{path}` from the hub ({hub[0]}, {hub[1]}), {DT} straight steps on the true dynamics:",
            "", "| destination | box | distance to the box | target (0.1 inside) | v | robustness at step 4 |",
            "|---|---|---|---|---|---|"]
    hub_ = np.array(hub, float)
    for r in _region(spec, "XA").members:
        lo, hi = np.array(r.lo), np.array(r.hi)
        near = np.clip(hub_, lo, hi)
        target = np.clip(hub_, lo + 0.1, hi - 0.1)
        d = float(np.linalg.norm(target - hub_))
        th = math.atan2(*(target - hub_)[::-1]) if d > 0 else 0.0
        v = min(1.0, d / (DT * 0.5))
        inputs = np.zeros((spec.horizon, 2))
        inputs[:DT, 0] = v
        sim = api.simulate(_at(spec, (hub[0], hub[1], th)), inputs, x0=np.array([hub[0], hub[1], th]))
        p = np.asarray(sim.traces.values)[0, DT, :2]
        rob = float(min(np.min(p - lo), np.min(hi - p)))
        rows.append(f"| {r.name} | [{lo[0]:g}, {hi[0]:g}] x [{lo[1]:g}, {hi[1]:g}] |"
                    f" {np.linalg.norm(near - hub_):.2f} | ({target[0]:.2f}, {target[1]:.2f}) | {v:.2f} | {rob:.3f} |")
    return "\n".join(rows)


HUBS = {"specs/paper/anonymity3.hstl": (7.75, 2.25), "specs/paper/anonymity4.hstl": (7.75, 2.25),
        "specs/paper/anonymity5.hstl": (7.75, 2.25)}


# ----------------------------------------------------------------------------- the run

def _cell(r: dict) -> str:
    if not r["counted"]:
        st, msg, _ = r["task"]
        return f"not counted: task alone {st}"
    if r["ok"]:
        return f"ok {r['cpu']:.2f}"
    return f"**{r['why']}** {r['cpu']:.1f}"


def _fmt(x: float) -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.2f}"


def run(quick: bool = False, seed: int | None = None, starts: int | None = None, cases: list[str] | None = None,
        time_limit: float = 60.0, log=None) -> str:
    """The section of docs/performance.md (``quick``: 2 starts per case)."""
    seed = secrets.randbelow(2 ** 32) if seed is None else seed
    chosen = [BY_KEY[k] for k in cases] if cases else list(CASES)
    counts = {c.key: (starts if starts is not None else (2 if quick else c.starts)) for c in chosen}
    n_max = max([counts[c.key] for c in chosen if c.kind != "verify"], default=0)
    offs = offsets(seed, n_max)
    log = log or (lambda s: print(s, file=sys.stderr, flush=True))
    log(f"acceptance bench: seed {seed} (replay with --seed {seed})")
    worker = Worker()
    results: dict[str, list[dict]] = {}
    t_run = time.perf_counter()
    try:
        from hypercheck import api

        for case in chosen:
            res = []
            if case.kind == "verify":
                for k in range(counts[case.key]):
                    r = worker.call("verify", (case.key, time_limit), hard=time_limit * 1.5 + 60)
                    log(f"  {case.key} run {k}: {r['status']} {r.get('how', '')} cpu {_fmt(r['cpu'])}"
                        f" wall {_fmt(r['wall'])}")
                    res.append(r)
            else:
                init = np.array(api.load(ROOT / case.path).system.init.lo)
                for k in range(counts[case.key]):
                    x0 = init + offs[k]
                    r = worker.call("start", (case.key, tuple(x0), time_limit, time_limit),
                                    hard=time_limit * 2.5 + 60)
                    r["x0"] = x0
                    log(f"  {case.key} start {k} ({x0[0]:.4f}, {x0[1]:.4f}, {x0[2]:.4f}): "
                        + (f"not counted (task alone: {r['task'][0]}: {r['task'][1][:100]})" if not r["counted"]
                           else f"{'ok' if r['ok'] else 'FAIL ' + r['why']} {r['status']}/{r['how']}"
                                f" cpu {_fmt(r['cpu'])} wall {_fmt(r['wall'])}"
                                + ("" if r["ok"] else f" -- {r['message'][:160]}")))
                    res.append(r)
            results[case.key] = res
    finally:
        worker.close()
    total = time.perf_counter() - t_run
    return _section(seed, chosen, counts, offs, results, time_limit, total, starts)


def _section(seed, chosen, counts, offs, results, time_limit, total, starts=None) -> str:
    lines = ["## Acceptance: the case studies from fresh starts", "",
             f"Seed **{seed}**, drawn at random for this run (replay: `python bench/acceptance_bench.py --seed {seed}"
             f" --time-limit {time_limit:g}"
             + (f" --cases {' '.join(c.key for c in chosen)}" if len(chosen) < len(CASES) else "")
             + (f" --starts {starts}" if starts is not None else "") + "`). "
             "Starts: the spec's initial state plus offsets drawn from the seed (positions uniform in +-0.2, heading in"
             " +-0.1), case `k` of a row takes offset `k`. A start is left out only when the task of `a` alone"
             " (its own conjuncts, the other traces fixed) is proved infeasible. A success is a plan re-simulated and"
             " re-checked by the monitor against the spec's body here, with the paper's picture on its traces"
             " (pre-opacity: `a` enters A4, `b` never does and ends in A5; K-anonymity: at every premise time the K"
             " traces are at one place (the chain of `==`) and reach K distinct destinations within 4 steps); for distinguishability"
             " a plan proved to have no counterexample; for the walker `holds`. Each `synth`/`verify` has"
             f" `time_limit={time_limit:g}` (wall seconds, the API's budget); a time-out or `unknown` is a failure."
             " CPU seconds are `time.process_time` of the worker process around the call, over every counted start"
             f" (failures included); 95% intervals are Wilson's. The whole run took {total / 60:.1f} min of wall time.",
             "", "| case | counted / drawn | successes | 95% CI | CPU s median | CPU s max | wall s median |"
             " wall s max | target | met |", "|---|---|---|---|---|---|---|---|---|---|"]
    failures = []
    for case in chosen:
        res = results.get(case.key, [])
        used = [r for r in res if r["counted"]]
        s, n = sum(r["ok"] for r in used), len(used)
        lo, hi = wilson(s, n)
        cpu = [r["cpu"] for r in used if not math.isnan(r["cpu"])]
        wall = [r["wall"] for r in used]
        med = statistics.median(cpu) if cpu else float("nan")
        mx = max(cpu) if cpu else float("nan")
        need_s, need_n = case.need
        target = f">= {need_s}/{need_n}, median < {case.median:g} s" + (
            f", slowest < {case.slowest:g} s" if case.slowest else "")
        misses = []
        if n < need_n:
            misses.append(f"only {n} starts")
        elif s < n - (need_n - need_s):
            misses.append("reliability")
        if not med < case.median:
            misses.append("median")
        if case.slowest and not mx < case.slowest:
            misses.append("slowest")
        met = "met" if not misses else "**missed** (" + ", ".join(misses) + ")"
        lines.append(f"| {case.label} | {n} / {len(res)} | {s}/{n} | {lo:.2f}-{hi:.2f} | {_fmt(med)} | {_fmt(mx)} |"
                     f" {_fmt(statistics.median(wall) if wall else float('nan'))} | {_fmt(max(wall) if wall else float('nan'))} |"
                     f" {target} | {met} |")
        for k, r in enumerate(res):
            if r["counted"] and not r["ok"]:
                where = "run" if case.kind == "verify" else "start"
                failures.append(f"- {case.label}, {where} {k}"
                                + (f" ({r['x0'][0]:.4f}, {r['x0'][1]:.4f}, {r['x0'][2]:.4f})" if "x0" in r else "")
                                + f": {r['why']}, `{r['status']}`/{r['how']} after {_fmt(r['cpu'])} CPU s,"
                                  f" {_fmt(r['wall'])} wall s: \"{r['message'][:240]}\"")
    if failures:
        lines += ["", "Failures:", ""] + failures
    tasks = []
    for case in chosen:
        rs = [r for r in results.get(case.key, []) if r.get("task") and not math.isnan(r["task"][2])]
        if rs:
            kinds = {}
            for r in rs:
                kinds[r["task"][0]] = kinds.get(r["task"][0], 0) + 1
            cpu = [r["task"][2] for r in rs]
            tasks.append(f"{case.key} " + ", ".join(f"{v} {k}" for k, v in sorted(kinds.items()))
                         + f" ({min(cpu):.2f}-{max(cpu):.2f} CPU s)")
    if tasks:
        lines += ["", "The task of `a` alone, per case (what planning it gave, over the starts drawn): "
                  + "; ".join(tasks) + ". Only a start whose task alone is proved `infeasible` is left out."]
    walker = [c for c in chosen if c.kind == "verify"]
    for case in walker:
        rs = results.get(case.key, [])
        rounds = [r.get("rounds") for r in rs if r.get("rounds") is not None]
        if rounds:
            lines += ["", f"{case.label}: CEGIS iterations per run: {', '.join(map(str, rounds))}."]
    planned = [c for c in chosen if c.kind != "verify"]
    if planned:
        lines += ["", "Per start: `ok` and its CPU seconds, or the failure and its CPU seconds, or why the start does"
                      " not count.", "",
                  "| start | dx | dy | dheading | " + " | ".join(c.key for c in planned) + " |",
                  "|---" * (4 + len(planned)) + "|"]
        for k in range(max(len(results.get(c.key, [])) for c in planned)):
            cells = [(_cell(results[c.key][k]) if k < len(results.get(c.key, [])) else "") for c in planned]
            lines.append(f"| {k} | {offs[k][0]:+.4f} | {offs[k][1]:+.4f} | {offs[k][2]:+.4f} | "
                         + " | ".join(cells) + " |")
        lines += ["", "Case keys: " + "; ".join(f"`{c.key}` {c.label}" for c in planned) + "."]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=None, help="replay the run of this seed (default: drawn at random)")
    ap.add_argument("--starts", type=int, default=None, help="starts per case (default: the issue's count)")
    ap.add_argument("--cases", nargs="+", choices=list(BY_KEY), default=None, help="run only these cases")
    ap.add_argument("--time-limit", type=float, default=60.0, help="seconds of each synth/verify (default 60)")
    ap.add_argument("--geometry", action="store_true", help="print the reach of the anonymity destinations and exit")
    ap.add_argument("--out", default=None, help="also write the section to this file")
    args = ap.parse_args(argv)
    if args.geometry:
        sys.path.insert(0, str(ROOT))
        print("\n\n".join(geometry(p, h) for p, h in HUBS.items() if (ROOT / p).exists()))
        return 0
    text = run(seed=args.seed, starts=args.starts, cases=args.cases, time_limit=args.time_limit)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
