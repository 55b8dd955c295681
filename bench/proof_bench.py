"""Proofs over nonlinear dynamics: `verify` on the unicycle's properties and the distinguishability plans.

Each spec is verified five times in this process with the sound relaxation (the
default) and five times without it (``strategies.relaxation.relaxed`` switched off: what
`verify` answered before the relaxation existed), the baseline measured in the
same run.  Reported: the verdict and its certainty, CPU and wall seconds
(medians), the relaxed MILPs solved in the last run and the most refinements one
decision needed.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

SPECS = sorted(str(p.relative_to(ROOT)) for p in (ROOT / "specs/unicycle").glob("*.hstl")) + [
    "specs/paper/distinguishability_reach.hstl",
    "specs/paper/distinguishability.hstl",
]


def _runs(path: str, runs: int, relax: bool):
    from hypercheck import api
    from hypercheck.solve.strategies import relaxation

    original = relaxation.relaxed
    if not relax:
        relaxation.relaxed = lambda planner: None
    try:
        cpus, walls, out = [], [], None
        for _ in range(runs):
            t0, c0 = time.perf_counter(), time.process_time()
            spec = api.load(ROOT / path)
            out = api.verify(spec)
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
    finally:
        relaxation.relaxed = original
    relaxed = [r for r in out.solves if r.phase.startswith("relaxation ")]
    refinements = max((int(r.phase.split()[1]) for r in relaxed), default=0)  # the most any one decision needed
    return out, statistics.median(cpus), statistics.median(walls), len(relaxed), refinements


def run(quick: bool = False, runs: int = 5) -> str:
    runs = 1 if quick else runs
    lines = ["## Proofs over nonlinear dynamics", "",
             f"`api.verify` on each spec, {runs} run(s) per row in this process; CPU and wall seconds are medians."
             " `relaxation`: the default; `baseline`: the same run with the sound relaxation switched off (what"
             " verify answered before it existed). `relaxed MILPs`: solved in the last run; `refinements`: the most one"
             " decision needed.", "",
             "| spec | mode | verdict | certainty | CPU s | wall s | relaxed MILPs | refinements |",
             "|---|---|---|---|---|---|---|---|"]
    for path in SPECS:
        for mode, relax in (("relaxation", True), ("baseline", False)):
            out, cpu, wall, n_rel, n_ref = _runs(path, runs, relax)
            lines.append(f"| {path} | {mode} | {out.verdict.value} | {out.certainty.value} | {cpu:.2f} | {wall:.2f}"
                         f" | {n_rel} | {n_ref} |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(run())
