"""Start-up: a whole `hypercheck` process on a small spec, with the grammar cached and without.

Each command runs as a fresh process, the two variants alternating (A B A B ...) so that a
drift of the machine's speed hits both alike; the table gives medians of wall and CPU seconds
(CPU: user + system of the child, from the operating system's accounting) and the median of the
pairwise ratios.  "No cache" points the cache at a directory that cannot be created, which is
what every process paid before the grammar was cached.
"""

from __future__ import annotations

import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

COMMANDS = [
    ("check grid_walker", ["check", "specs/examples/grid_walker.hstl", "-q"]),
    ("synth reach_avoid (T=10)", ["synth", "specs/stlpy/reach_avoid.hstl", "-q"]),
]


# The start-up target of the performance issue (CPU seconds of a whole process).
TARGETS = [
    ("--help", ["--help"], None),
    ("check reach_avoid", ["check", "specs/stlpy/reach_avoid.hstl", "-q"], 0.25),
]


def _run(args: list[str], cache: str, extra_env: dict | None = None) -> tuple[float, float]:
    """(wall, cpu) seconds of one process."""
    env = {**os.environ, "HYPERCHECK_CACHE_DIR": cache, **(extra_env or {})}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "hypercheck", *args], cwd=ROOT, env=env, check=False,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def run(quick: bool = False) -> str:
    runs = 3 if quick else 15
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        warm = str(Path(tmp) / "cache")
        blocker = Path(tmp) / "file"
        blocker.write_text("")
        none = str(blocker / "cache")  # under a regular file: cannot be created, so no cache
        for label, args in COMMANDS:
            _run(args, warm)  # fills the cache (and warms the file system)
            a, b = [], []
            for _ in range(runs):
                a.append(_run(args, warm))
                b.append(_run(args, none))
            wall_a, cpu_a = (statistics.median(x[i] for x in a) for i in (0, 1))
            wall_b, cpu_b = (statistics.median(x[i] for x in b) for i in (0, 1))
            ratio_wall = statistics.median(x[0] / y[0] for x, y in zip(a, b))
            ratio_cpu = statistics.median(x[1] / y[1] for x, y in zip(a, b))
            rows.append(f"| `hypercheck {' '.join(args)}` | {wall_a:.3f} / {cpu_a:.3f} | {wall_b:.3f} / {cpu_b:.3f} |"
                        f" {ratio_wall:.2f} / {ratio_cpu:.2f} |")
        # Bytecode: compiled once into a private cache (as an installed package has it), or, as
        # this machine runs a checkout by default (PYTHONDONTWRITEBYTECODE), as the environment has it.
        pyc = {"PYTHONPYCACHEPREFIX": str(Path(tmp) / "pyc"), "PYTHONDONTWRITEBYTECODE": ""}
        targets = []
        for label, args, target in TARGETS:
            _run(args, warm, pyc)  # compiles everything into the private bytecode cache
            a, b = [], []
            for _ in range(runs):
                a.append(_run(args, warm, pyc))
                b.append(_run(args, warm))
            cpu_a = statistics.median(x[1] for x in a)
            cpu_b = statistics.median(x[1] for x in b)
            met = "" if target is None else (" met" if cpu_a < target else " missed")
            targets.append(f"| `hypercheck {' '.join(args)}` | {statistics.median(x[0] for x in a):.3f} / {cpu_a:.3f} |"
                           f" {statistics.median(x[0] for x in b):.3f} / {cpu_b:.3f} |"
                           f" {'' if target is None else f'< {target}'}{met} |")
    dont = os.environ.get("PYTHONDONTWRITEBYTECODE") or "unset"
    return "\n".join([
        "## Start-up: the grammar cache",
        "",
        f"Whole processes, {runs} alternating pairs each; medians of wall / CPU seconds; the ratio is the median"
        " of the pairwise ratios (cached / not cached).",
        "",
        "| command | cached: wall / CPU s | no cache: wall / CPU s | ratio wall / CPU |",
        "|---|---|---|---|",
        *rows,
        "",
        f"Against the start-up target (grammar cached; {runs} alternating pairs, medians of wall / CPU seconds):"
        " with every module's bytecode compiled (as an installed package has it), and with bytecode as this"
        f" environment leaves it (PYTHONDONTWRITEBYTECODE is {dont}, so a checkout's sources are compiled in"
        " every process).",
        "",
        "| command | compiled: wall / CPU s | as the environment has it: wall / CPU s | CPU target |",
        "|---|---|---|---|",
        *targets,
    ])


if __name__ == "__main__":
    print(run("--quick" in sys.argv))
