"""Warm starts of linearised steps: each step's MILP starts from the last accepted step's solution.

The linearised case studies are synthesised twice in this process, through HiGHS as
usual and through the same backend with every start dropped (targets and absolute
gaps kept), and the branch-and-bound nodes and CPU seconds of all their MILPs compared.
Run: ``PYTHONPATH=$PWD python bench/warmstart_bench.py``.
"""

from __future__ import annotations

import dataclasses
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CASES = ["specs/paper/pre_opacity.hstl", "specs/paper/pre_opacity_visit.hstl", "specs/paper/anonymity3.hstl",
         "specs/paper/distinguishability.hstl"]


def _recording(inner, keep_start: bool):
    from hypercheck.solve.backends import SolverBackend

    class Recording(SolverBackend):
        name = inner.name

        def __init__(self):
            self.nodes = 0
            self.solve_cpu = 0.0
            self.solves = 0

        def solve(self, problem, limits, *, hint=None):
            if hint is not None and not keep_start:
                hint = dataclasses.replace(hint, start=None)
            c0 = time.process_time()
            res = inner.solve(problem, limits, hint=hint)
            self.solve_cpu += time.process_time() - c0
            self.nodes += res.nodes or 0
            self.solves += 1
            return res

        def feasible_point(self, A, b, lo, hi):
            return inner.feasible_point(A, b, lo, hi)

    return Recording()


def run(runs: int = 3) -> str:
    from hypercheck import api
    from hypercheck.solve import backends, engine
    from hypercheck.solve.limits import Limits

    lines = ["| case | start | verdict | MILPs | B&B nodes | MILP CPU s | synth CPU s (median) |", "|---|---|---|---|---|---|---|"]
    for path in CASES:
        for keep in (True, False):
            cpus, last = [], None
            for _ in range(runs):
                spec = api.load(ROOT / path)
                be = _recording(backends.get("highs"), keep)
                c0 = time.process_time()
                out = engine.synthesise(spec, Limits.of(spec.options), be)
                cpus.append(time.process_time() - c0)
                last = (out.status, be)
            status, be = last
            lines.append(f"| {Path(path).stem} | {'warm' if keep else 'cold'} | {status.value} | {be.solves} |"
                         f" {be.nodes} | {be.solve_cpu:.2f} | {statistics.median(cpus):.2f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(run())
