"""Start-up: a whole `hypercheck` process on a small spec, its parser from the shipped tables and
analysed from the grammar.

Each command runs as a fresh process, the two variants alternating (A B A B ...) so that a
drift of the machine's speed hits both alike; the table gives medians of wall and CPU seconds
(CPU: user + system of the child, from the operating system's accounting) and the median of the
pairwise ratios.  "Analysed" is what a process pays when the tables do not fit (another lark, or
a grammar edited without regenerating them): the same command with ``tables.load`` answering None.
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


# The command, with the shipped tables refused: the parser is analysed from the grammar.
_ANALYSED = ("import sys; import hypercheck.lang.tables as t; t.load = lambda *a, **k: None;"
             " sys.argv[0] = 'hypercheck'; from hypercheck.cli import run; run()")


def _run(args: list[str], tables: bool, extra_env: dict | None = None) -> tuple[float, float]:
    """(wall, cpu) seconds of one process."""
    env = {**os.environ, **(extra_env or {})}
    how = ["-m", "hypercheck"] if tables else ["-c", _ANALYSED]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, *how, *args], cwd=ROOT, env=env, check=False,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def run(quick: bool = False) -> str:
    runs = 3 if quick else 15
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, args in COMMANDS:
            _run(args, True)  # warms the file system
            a, b = [], []
            for _ in range(runs):
                a.append(_run(args, True))
                b.append(_run(args, False))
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
            _run(args, True, pyc)  # compiles everything into the private bytecode cache
            a, b = [], []
            for _ in range(runs):
                a.append(_run(args, True, pyc))
                b.append(_run(args, True))
            cpu_a = statistics.median(x[1] for x in a)
            cpu_b = statistics.median(x[1] for x in b)
            met = "" if target is None else (" met" if cpu_a < target else " missed")
            targets.append(f"| `hypercheck {' '.join(args)}` | {statistics.median(x[0] for x in a):.3f} / {cpu_a:.3f} |"
                           f" {statistics.median(x[0] for x in b):.3f} / {cpu_b:.3f} |"
                           f" {'' if target is None else f'< {target}'}{met} |")
    dont = os.environ.get("PYTHONDONTWRITEBYTECODE") or "unset"
    return "\n".join([
        "## Start-up: the shipped grammar tables",
        "",
        f"Whole processes, {runs} alternating pairs each; medians of wall / CPU seconds; the ratio is the median"
        " of the pairwise ratios (tables / analysed).",
        "",
        "| command | shipped tables: wall / CPU s | analysed: wall / CPU s | ratio wall / CPU |",
        "|---|---|---|---|",
        *rows,
        "",
        f"Against the start-up target (shipped tables; {runs} alternating pairs, medians of wall / CPU seconds):"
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
