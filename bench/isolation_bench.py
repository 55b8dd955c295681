"""The cost of isolation: the falsification benchmark's black-box simulators run in a worker process of
their own (the command line's default) and in-process (`--in-process`), on equal work.

Each requirement of bench/falsification_vs_psy.py is falsified by a whole `hypercheck falsify
--allow-python` process, with and without `--in-process`, the two alternating (A B A B ...) so that a
drift of the machine's speed hits both alike. Equal work: the same seed gives the same search, so
both runs must give the same document (verdict, robustness, simulations), which is checked. CPU:
user + system of the process and its children (the worker's included), from the operating
system's accounting. The seeds are drawn afresh at each run (the first is printed, to replay it).
"""

from __future__ import annotations

import json
import os
import random
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

from falsification_vs_psy import MODELS_DIR, REQUIREMENTS  # noqa: E402


def _run(spec: Path, seed: int, budget: int, isolate: bool) -> tuple[float, float, dict]:
    """(wall, cpu, document) of one whole process."""
    args = [sys.executable, "-m", "hypercheck", "falsify", str(spec), "--allow-python", "--json", "--seed",
            str(seed), "--budget", str(budget), *([] if isolate else ["--in-process"])]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(HERE)])}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run(args, cwd=ROOT, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode not in (0, 1, 3):
        raise RuntimeError(f"{spec.name}: exit {out.returncode}: {out.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, json.loads(out.stdout)


def _same(a: dict, b: dict) -> bool:
    keys = ("falsified", "robustness", "simulations", "simulations_to_falsify", "traces")
    return all(a.get(k) == b.get(k) for k in keys)


def run(quick: bool = False) -> str:
    draw = random.SystemRandom().randrange(2**31)
    rng = random.Random(draw)
    pairs = 2 if quick else 5
    budget = 200 if quick else 500
    rows = []
    ratios_all_wall, ratios_all_cpu = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for req in REQUIREMENTS:
            print(f"  {req.name}", file=sys.stderr, flush=True)
            spec = Path(tmp) / f"{req.model.name}-{len(rows)}.hstl"
            spec.write_text((MODELS_DIR / req.model.hstl).read_text() + f"formula forall a. {req.hypercheck}\n")
            a, b = [], []
            for _ in range(pairs):
                seed = rng.randrange(10**6)
                wa, ca, da = _run(spec, seed, budget, False)
                wb, cb, db = _run(spec, seed, budget, True)
                if not _same(da, db):
                    raise AssertionError(f"{req.name}, seed {seed}: --isolate changed the answer")
                a.append((wa, ca))
                b.append((wb, cb))
            rw = statistics.median(y[0] / x[0] for x, y in zip(a, b))
            rc = statistics.median(y[1] / x[1] for x, y in zip(a, b))
            ratios_all_wall += [y[0] / x[0] for x, y in zip(a, b)]
            ratios_all_cpu += [y[1] / x[1] for x, y in zip(a, b)]
            rows.append(f"| {req.name} | {statistics.median(x[0] for x in a):.3f} / {statistics.median(x[1] for x in a):.3f}"
                        f" | {statistics.median(x[0] for x in b):.3f} / {statistics.median(x[1] for x in b):.3f}"
                        f" | {rw:.2f} / {rc:.2f} |")
    return "\n".join([
        "## Isolated simulators (the default) against `--in-process`",
        "",
        f"`hypercheck falsify --allow-python` on the black-box requirements of the PSY-TaLiRo comparison, a budget"
        f" of {budget} simulations, {pairs} seeds per requirement drawn afresh (generator seeded with {draw}),"
        " in-process and isolated alternating; whole processes, medians of wall / CPU seconds (CPU of the process"
        " and its children, the worker's included) and of the pairwise ratios (isolated / in-process). Every pair"
        " gave the same answer.",
        "",
        "| requirement | in-process: wall / CPU s | isolated: wall / CPU s | ratio wall / CPU |",
        "|---|---|---|---|",
        *rows,
        "",
        f"All {len(ratios_all_wall)} pairs: median ratio {statistics.median(ratios_all_wall):.2f} wall,"
        f" {statistics.median(ratios_all_cpu):.2f} CPU (range {min(ratios_all_cpu):.2f}-{max(ratios_all_cpu):.2f}).",
    ])


if __name__ == "__main__":
    print(run("--quick" in sys.argv))
