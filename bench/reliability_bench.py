"""The seed case studies from 10 perturbed starts, on both backends, against the joint linearisation.

Each start moves the spec's initial state (0.5, 6.5, pi/4) by a uniform draw in
+-0.2 (positions) and +-0.1 (heading), from a fixed seed; the starts are listed.
A start counts only if the single-trace task of `a` alone can be planned from it
(a validated plan of the conjuncts that mention `a` only); the table says so per
start.  Per case: how many starts give a validated plan, how many of those show
the paper's picture (checked on the traces), and the median CPU and wall
seconds of `synth` in this process.  The baseline, measured in the same run, is
the planner without the leader strategy (the joint linearisation it replaced).
"""

from __future__ import annotations

import dataclasses
import statistics
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SEED = 2026
A3, A4, A5, A6 = (8, 10, 8, 10), (8, 10, 2.5, 4.5), (8, 10, 0, 2), (6, 7.5, 0, 2)


def starts(n: int = 10) -> list[np.ndarray]:
    rng = np.random.default_rng(SEED)
    base = np.array([0.5, 6.5, np.pi / 4])
    return [base + np.array([rng.uniform(-.2, .2), rng.uniform(-.2, .2), rng.uniform(-.1, .1)]) for _ in range(n)]


def _box(p, r):
    x0, x1, y0, y1 = r
    return (p[..., 0] >= x0) & (p[..., 0] <= x1) & (p[..., 1] >= y0) & (p[..., 1] <= y1)


def pre_opacity_picture(out) -> bool:
    """a enters A4; b avoids A4 and ends in A5 (the paper's Figure 2)."""
    a, b = out.traces[0][:, :2], out.traces[1][:, :2]
    return bool(_box(a, A4).any() and not _box(b, A4).any() and _box(b[40:42], A5).any())


def anonymity_picture(out) -> bool:
    """a ends in XA, and at every premise time three distinct destinations are reached within four steps."""
    a, b, c = (x[:, :2] for x in out.traces)
    dests = (A3, A4, A5, A6)
    xa = lambda p: np.any([_box(p, r) for r in dests], axis=0)  # noqa: E731
    premises = [t for t in range(38) if xa(a[t + 4])]
    if not xa(a[40:42]).any() or not premises:
        return False
    for t in premises:
        reached = [{k for k, r in enumerate(dests) if _box(p[t:t + 5], r).any()} for p in (a, b, c)]
        if not any(len({i, j, k}) == 3 for i in reached[0] for j in reached[1] for k in reached[2]):
            return False
    return True


# label, spec, synth's keyword arguments, what the paper shows (None: a candidate is the answer)
CASES = [
    ("pre-opacity, must visit A4", "specs/paper/pre_opacity_visit.hstl", {}, pre_opacity_picture, 2.0),
    ("pre-opacity (literal), --non-vacuous", "specs/paper/pre_opacity.hstl", {"non_vacuous": True},
     pre_opacity_picture, 3.0),
    ("3-anonymity", "specs/paper/anonymity3.hstl", {}, anonymity_picture, 10.0),
    ("distinguishability (literal)", "specs/paper/distinguishability.hstl", {}, None, 2.0),
    ("distinguishability, must end in A3", "specs/paper/distinguishability_reach.hstl", {}, None, 2.0),
]


def _at(spec, x0):
    init = dataclasses.replace(spec.system.init, lo=tuple(map(float, x0)), hi=tuple(map(float, x0)))
    return dataclasses.replace(spec, system=dataclasses.replace(spec.system, init=init))


def _task_alone(spec) -> bool:
    """Whether the single-trace task of the first trace (its own conjuncts) has a validated plan."""
    from hypercheck import core as C
    from hypercheck.solve.portfolio import solve_plan
    from hypercheck.solve.restrict import conjuncts
    from hypercheck.solve.verdict import Truth

    own = [g for g in conjuncts(spec.body) if C.traces_used(g) == {0}]
    body = C.And(tuple(own)) if len(own) > 1 else own[0]
    return solve_plan(spec, body=body, fixed={q: np.zeros((spec.horizon + 1, len(spec.system.states)))
                                              for q in range(1, len(spec.prefix))},
                      use_objective=False).truth is Truth.SAT


def _one(spec, kw, picture, solver, baseline=False):
    from hypercheck import api
    from hypercheck.solve.strategies import leader
    from hypercheck.solve.verdict import SynthStatus

    saved = leader.by_leader
    if baseline:
        leader.by_leader = lambda planner, iterations: None  # the joint linearisation alone
    try:
        c0, w0 = time.process_time(), time.perf_counter()
        out = api.synth(spec, solver=solver, **kw)
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    finally:
        leader.by_leader = saved
    if picture is None:
        ok = out.status is SynthStatus.UNKNOWN and out.how.value == "no counterexample found"
        ok = ok or out.status is SynthStatus.PLAN
        shows = out.status is SynthStatus.PLAN and out.how.value == "proved"  # no counterexample exists
    else:
        ok = out.status is SynthStatus.PLAN
        shows = ok and picture(out)
    return ok, shows, cpu, wall


def run(quick: bool = False) -> str:
    from hypercheck import api

    n = 3 if quick else 10
    xs = starts(n)
    lines = ["## The seed case studies from perturbed starts", "",
             f"{n} starts drawn from seed {SEED} (positions within +-0.2, heading within +-0.1 of"
             " (0.5, 6.5, pi/4)); `synth` once per start and backend in this process. `plans`: validated plans"
             " (for distinguishability also a plan with no counterexample found, `candidate`); `picture`: of those,"
             " how many show what the paper shows, checked on the traces (pre-opacity: `a` enters A4, `b` never"
             " does and ends in A5; 3-anonymity: three distinct destinations within four steps at every premise"
             " time; distinguishability: how many are proved, no counterexample existing). Seconds are medians over the starts that count. The baseline is the joint linearisation"
             " without the leader strategy, measured in the same run.", "",
             "| start | x | y | heading | task of `a` alone |", "|---|---|---|---|---|"]
    counted = []
    spec0 = api.load(ROOT / CASES[0][1])
    for k, x0 in enumerate(xs):
        alone = _task_alone(_at(spec0, x0))
        counted.append(alone)
        lines.append(f"| {k} | {x0[0]:.4f} | {x0[1]:.4f} | {x0[2]:.4f} | "
                     + ("planned (counts)" if alone else "no plan found: the start does not count") + " |")
    lines += ["", "| case | planner | plans | picture | CPU s (median) | wall s (median) | target CPU | met |",
              "|---|---|---|---|---|---|---|---|"]
    runs = [("highs", False), ("scipy", False)]
    for label, path, kw, picture, target in CASES:
        spec = api.load(ROOT / path)
        todo = list(runs)
        if label in ("pre-opacity, must visit A4", "3-anonymity"):
            todo.append(("highs", True))
        for solver, baseline in todo:
            use = [x for x, c in zip(xs, counted) if c]
            if baseline and label == "3-anonymity":
                use = use[:3]  # each joint run takes about half a minute
            res = [_one(_at(spec, x), kw, picture, solver, baseline) for x in use]
            plans = sum(r[0] for r in res)
            shows = sum(r[1] for r in res)
            cpu = statistics.median(r[2] for r in res)
            wall = statistics.median(r[3] for r in res)
            name = ("joint linearisation (baseline), " if baseline else "leader first, ") + solver
            reliable = plans >= 0.9 * len(res)
            met = "" if baseline else ("met" if reliable and cpu < target else
                                       "**missed**" + (" (reliability)" if not reliable else " (time)"))
            pic = f"{shows}/{len(res)}" if picture else f"{shows}/{len(res)} proved"
            lines.append(f"| {label} | {name} | {plans}/{len(res)} | {pic} |"
                         f" {cpu:.2f} | {wall:.2f} | < {target:g} | {met} |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(run())
