"""Planning benchmark: MILP size and time of SolvePlan on the linear and nonlinear tasks.

Each task is solved ``runs`` times in this process; the tables report the
median and the spread (min to max) of the wall times, the MILP size of the
last solve and the true robustness of the plan (re-simulated, monitored).
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

from hypercheck import api
from hypercheck.solve.portfolio import solve_plan
from hypercheck.solve.verdict import Truth, plan_status

ROOT = Path(__file__).resolve().parent.parent

UNICYCLE_TASK = """
formula exists a. F[9, 11] (a.pos in A1) & G[22, 23] (a.pos in A2) & F[40, 41] (a.pos in DEST)
maximize robustness
"""


def _unicycle_single():
    text = (ROOT / "specs/paper/pre_opacity.hstl").read_text()
    head = text.split("\nformula")[0]
    return api.loads(head + UNICYCLE_TASK, "unicycle task (seed, one trace)")


TASKS = [
    ("ReachAvoid T=10 (stlpy)", lambda: api.load(ROOT / "specs/stlpy/reach_avoid.hstl"), 5, None),
    ("EitherOr T=20 (stlpy)", lambda: api.load(ROOT / "specs/stlpy/either_or.hstl"), 5, None),
    ("NarrowPassage T=25 (stlpy)", lambda: api.load(ROOT / "specs/stlpy/narrow_passage.hstl"), 5, None),
    ("unicycle task, one trace (seed)", _unicycle_single, 5, 1.0),
    ("pre-opacity, two traces (seed)", lambda: api.load(ROOT / "specs/paper/pre_opacity.hstl"), 3, 5.0),
]


def _fmt_s(xs: list[float]) -> str:
    return f"{statistics.median(xs):.3f} ({min(xs):.3f}-{max(xs):.3f})"


def run(quick: bool = False) -> str:
    """The markdown section with the measured figures."""
    rows = []
    for name, make, runs, target in TASKS:
        spec = make()
        runs = 1 if quick else runs
        totals, solves, encodes = [], [], []
        out = None
        for _ in range(runs):
            t0 = time.perf_counter()
            out = solve_plan(spec)
            totals.append(time.perf_counter() - t0)
            solves.append(sum(r.seconds for r in out.solves))
            encodes.append(sum(r.encode_seconds for r in out.solves))
        size = out.solves[-1].size
        rob = out.judged.robustness if out.judged is not None and out.truth is Truth.SAT else float("nan")
        verdict = f"{plan_status(out)}" + (" (linearised)" if out.linearised else "")
        met = "" if target is None else ("met" if statistics.median(totals) < target else "**missed**")
        rows.append(
            f"| {name} | {verdict} | {rob:.4g} | {size['variables']} | {size['binaries']} | {size['rows']} |"
            f" {len(out.solves)} | {_fmt_s(encodes)} | {_fmt_s(solves)} | {_fmt_s(totals)} |"
            f" {'' if target is None else f'< {target:g} s: {met}'} |"
        )
    head = (
        "| task | verdict | true robustness | vars | binaries | rows | MILP solves | encode s | solve s |"
        " total s (median, min-max) | target |\n|---|---|---|---|---|---|---|---|---|---|---|"
    )
    return "\n".join([
        "## Planning (SolvePlan)",
        "",
        "MILP size of the last solve; for linearised tasks every iteration has about that size.",
        "Times are wall seconds in this process: median over the runs, with min-max.",
        "",
        head,
        *rows,
    ])
