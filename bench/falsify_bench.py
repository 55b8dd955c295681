"""Counterexample search: differential evolution vs the exact MILP, on violated forall-properties.

For each property (violated by construction) the falsifier runs with several
seeds; the table reports how often it found a confirmed counterexample and
its median time, next to the MILP on the negated body in the same run.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

from hypercheck import api
from hypercheck.solve.falsify import first_counterexample
from hypercheck.solve.portfolio import solve_plan
from hypercheck.solve.verdict import plan_status

ROOT = Path(__file__).resolve().parent.parent

# stlpy's 2-D double integrator, as shipped (its system block), with one obstacle.
DI = (ROOT / "specs/stlpy/reach_avoid.hstl").read_text().split("\nparam")[0] + """
horizon 10
region O = box(pos: [3, 5] x [4, 6])
"""


def _unicycle(formula: str, horizon: int):
    head = (ROOT / "specs/paper/pre_opacity.hstl").read_text().split("\nhorizon")[0]
    return api.loads(head + f"\nhorizon {horizon}\nformula {formula}\n")


CASES = [
    ("DI: never enter O (T=10)", lambda: api.loads(DI + "formula forall a. G[0, 10] (a.pos not in O)\n")),
    ("DI: never be at rest in a small box (T=10)", lambda: api.loads(
        DI + "formula forall a. G[0, 10] !(a.pos in box(pos: [6, 6.5] x [6, 6.5]) & a.vx <= 0.1 & a.vx >= -0.1)\n")),
    ("unicycle: stay below y=8.5 (T=20)", lambda: _unicycle("forall a. G[0, 20] (a.py <= 8.5)", 20)),
    ("unicycle: never be in A1 during [9, 11] (T=41)", lambda: _unicycle(
        "forall a. G[9, 11] (a.pos not in box(pos: [0, 2] x [8, 10]))", 41)),
    ("unicycle: not A1 at 10 and A2 at 23 (T=41)", lambda: _unicycle(
        "forall a. !(F[10, 10] (a.pos in box(pos: [0, 2] x [8, 10])) & F[23, 23] (a.pos in box(pos: [4, 6] x [4, 6])))",
        41)),
]

SEEDS = range(5)


def run(quick: bool = False) -> str:
    rows = []
    for name, make in CASES:
        spec = make()
        seeds = list(SEEDS)[:2] if quick else list(SEEDS)
        found, times, evals = 0, [], []
        for s in seeds:
            t0 = time.perf_counter()
            res = first_counterexample(spec, spec.body, {}, [0], seed=s)
            times.append(time.perf_counter() - t0)
            if res.counterexample is not None:
                found += 1
                evals.append(res.evaluations)
        t0 = time.perf_counter()
        from hypercheck import core as C

        out = solve_plan(spec, body=C.Not(spec.body), use_objective=False)
        t_milp = time.perf_counter() - t0
        milp = f"{plan_status(out)}{' (linearised)' if out.linearised else ''}"
        rows.append(f"| {name} | {found}/{len(seeds)} | {statistics.median(times):.3f} |"
                    f" {statistics.median(evals) if evals else '-'} | {milp} | {t_milp:.3f} |")
    return "\n".join([
        "## Counterexample search: differential evolution vs MILP",
        "",
        "Violated forall-properties; DE with several seeds (confirmed counterexamples only),",
        "the MILP on the negated body once, in the same run. Times in seconds (median for DE).",
        "",
        "| property | DE found | DE time | DE evaluations | MILP | MILP time |",
        "|---|---|---|---|---|---|",
        *rows,
    ])
