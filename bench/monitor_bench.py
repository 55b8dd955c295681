"""Monitoring: hypercheck's monitor vs RTAMT on single traces, and HyperSTL over trace sets.

Single-trace part, equal work: RTAMT's discrete-time offline monitor (standard semantics) and
hypercheck's ``api.monitor(..., signal=True)`` each compute the robustness at every time of the
same signal; the tables give medians, the peak memory of each tool's process, and check that the
two signals are equal (==) wherever both are defined. The value at time 0 alone (``api.monitor``
without the signal, which reads only the samples 0 .. depth) is different work and shown as
such. The command line is timed as a whole process, the trace file read and the signal written.
Random nested formulas (G, F, until, &, |, !) are drawn afresh at each run.

Until: RTAMT's is Maler-Nickovic's (phi on [t, t')), hypercheck's the seed
paper's (phi on [t, t']).  They coincide when psi <= phi at every sample (then
min(phi(t'), psi(t')) = psi(t')), so the until row uses phi = x >= -0.5 and
psi = x >= 0.9, for which that holds.

Trace-set part: HyperSTL with two and three trace quantifiers over n recorded
traces of 100 steps: the pruned search (the default) against the full grid of
tuples (the previous implementation, kept as method='grid'), in CPU seconds.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

SIZES = (1_000, 10_000, 100_000, 1_000_000)
# (label, hypercheck body, RTAMT formula)
FORMULAS = [
    ("G[0,10] x >= 0.2", "G[0, 10] (a.x >= 0.2)", "always[0:10](x >= 0.2)"),
    ("F[0,100] x >= 0.9", "F[0, 100] (a.x >= 0.9)", "eventually[0:100](x >= 0.9)"),
    ("G[0,50] F[0,20] x >= 0.5", "G[0, 50] (F[0, 20] (a.x >= 0.5))", "always[0:50](eventually[0:20](x >= 0.5))"),
    ("G[0,20] (x >= -0.5 U[0,20] x >= 0.9)", "G[0, 20] ((a.x >= -0.5) U[0, 20] (a.x >= 0.9))",
     "always[0:20]((x >= -0.5) until[0:20] (x >= 0.9))"),
]
WINDOWS = (10, 100, 1_000, 10_000)

SYSTEM = """system s
  state x in [-10, 10]
  input u in [-1, 1]
  next x = x + u
  init x = 0
end
"""


def _spec(body: str, horizon: int):
    from hypercheck import api

    return api.loads(SYSTEM + f"horizon {horizon}\nformula exists a. {body}\n", "<bench>")


def _signal(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(n)
    return np.sin(t * 0.013) + 0.3 * np.sin(t * 0.17) + 0.05 * rng.standard_normal(n)


def _time_hypercheck(spec, x: np.ndarray, runs: int, signal: bool = True):
    """Seconds of ``api.monitor`` on the one trace ``x`` (the public API, as a user calls it), and what it gave:
    the robustness signal (``signal``: equal work to RTAMT's), or the value at 0 alone (different work)."""
    from hypercheck import api

    X = x[None, :, None]
    api.monitor(spec, X, signal=signal)  # the first call imports the monitor
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        out = api.monitor(spec, X, signal=signal)
        times.append(time.perf_counter() - t0)
    return times, (out.signal.robustness if signal else out.robustness)


def _time_rtamt(formula: str, x: np.ndarray, runs: int):
    """Seconds of RTAMT's offline discrete-time monitor on ``x`` and its whole robustness signal."""
    import rtamt

    times = []
    value = None
    data = {"time": list(range(len(x))), "x": x.tolist()}
    for _ in range(runs):
        spec = rtamt.StlDiscreteTimeOfflineSpecification()
        spec.declare_var("x", "float")
        spec.spec = formula
        spec.parse()
        t0 = time.perf_counter()
        out = spec.evaluate(data)
        times.append(time.perf_counter() - t0)
        value = np.array([v for _, v in out], dtype=float)
    return times, value


def _agree(ours: np.ndarray, theirs: np.ndarray) -> bool:
    """The signals are equal (==) at every time where both are defined (hypercheck's 0 .. T-1-depth)."""
    return len(theirs) >= len(ours) and bool(np.array_equal(ours, theirs[: len(ours)]))


# A measurement in a process of its own, for its peak memory (ru_maxrss): prints JSON.
_CHILD = """
import json, resource, sys
import numpy as np
sys.path.insert(0, sys.argv[1])
import monitor_bench as B
tool, text, n, runs, out = sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5]), sys.argv[6]
x = B._signal(n)
if tool == "rtamt":
    times, value = B._time_rtamt(text, x, runs)
else:
    times, value = B._time_hypercheck(B._spec(text, n - 1), x, runs, signal=tool == "signal")
np.save(out, np.atleast_1d(value))
print(json.dumps({"times": times, "peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def _measured(tool: str, text: str, n: int, runs: int) -> tuple[list[float], np.ndarray, float]:
    """(seconds per run, the result, peak MiB of the process) of ``tool`` ('signal', 'zero', 'rtamt') in a child."""
    import json
    import os
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    here = Path(__file__).resolve().parent
    env = {**os.environ, "PYTHONPATH": str(here.parent)}
    with tempfile.TemporaryDirectory() as tmp:
        out = str(Path(tmp) / "value.npy")
        proc = subprocess.run([sys.executable, "-c", _CHILD, str(here), tool, text, str(n), str(runs), out],
                              env=env, check=True, capture_output=True, text=True)
        got = json.loads(proc.stdout.strip().splitlines()[-1])
        return got["times"], np.load(out), got["peak_mib"]


def _baseline_mib() -> float:
    """Peak MiB of a child that imports hypercheck and monitors 1,000 samples: what every row includes."""
    return _measured("signal", FORMULAS[0][1], 1_000, 1)[2]


def single_trace(quick: bool = False, rtamt_budget: float = 60.0) -> str:
    sizes = SIZES[:2] if quick else SIZES + (10_000_000,)
    base = _baseline_mib()
    lines = ["## Monitoring one trace: the robustness signal, hypercheck vs RTAMT", "",
             f"Equal work: RTAMT {_version('rtamt')} (`StlDiscreteTimeOfflineSpecification`, discrete time, offline)"
             " and hypercheck's public `api.monitor(..., signal=True)` (with its checks of every sample) each give"
             " the robustness at every time of the trace. Each tool and size runs in a process of its own; seconds"
             " are medians over the runs (3, or 1 where a run takes more than 10 s), `peak MiB` the process's peak"
             f" resident memory (a process that imports hypercheck and monitors 1,000 samples peaks at {base:.0f} MiB)."
             " `agree`: the two signals are equal (==) at every time where both are defined (RTAMT also gives"
             " values where the windows run past the end). `value at 0` is different work, kept for reference:"
             " `api.monitor` without the signal reads only the samples 0 .. depth.", "",
             "| formula | samples | signal s | peak MiB | RTAMT s | RTAMT peak MiB | speed-up | agree |"
             " value at 0 s (different work) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for label, body, formula in FORMULAS:
        skip_rtamt = False
        for n in sizes:
            runs = 1 if quick or n >= 10_000_000 else 3
            ht, hv, hm = _measured("signal", body, n, runs)
            zt, _, _ = _measured("zero", body, n, runs)
            h = statistics.median(ht)
            if skip_rtamt or n >= 10_000_000:
                why = "RTAMT over {:g} s at the previous size".format(rtamt_budget) if skip_rtamt else "RTAMT not run at 1e7"
                lines.append(f"| {label} | {n:,} | {h:.4f} | {hm:.0f} | not run ({why}) | | | |"
                             f" {statistics.median(zt):.5f} |")
                continue
            rt, rv, rm = _measured("rtamt", formula, n, 1)
            if rt[0] < 10 and not quick:
                rt += _measured("rtamt", formula, n, 2)[0]
            skip_rtamt = rt[0] * 10 > rtamt_budget
            r = statistics.median(rt)
            lines.append(f"| {label} | {n:,} | {h:.4f} | {hm:.0f} | {r:.3f} | {rm:.0f} | {r / h:,.0f}x |"
                         f" {'yes' if _agree(hv, rv) else '**NO**'} | {statistics.median(zt):.5f} |")
    # Window independence: the same formula with growing windows over 1e5 (1e4 quick) samples.
    n = 10_000 if quick else 100_000
    x = _signal(n)
    lines += ["", f"Window length vs time, `G[0,w] F[0,w] x >= 0.5` over {n:,} samples (`api.monitor(...,"
              " signal=True)`; sliding min/max by doubling, O(L log w)):", "",
              "| w | hypercheck s (median of 5) |", "|---|---|"]
    for w in WINDOWS:
        if 2 * w >= n:
            continue
        spec = _spec(f"G[0, {w}] (F[0, {w}] (a.x >= 0.5))", n - 1)
        ht, _ = _time_hypercheck(spec, x, 1 if quick else 5)
        lines.append(f"| {w:,} | {statistics.median(ht):.4f} |")
    return "\n".join(lines) + "\n\n" + cli_rows(quick) + "\n\n" + random_formulas(quick)


def _random_formula(rng, depth: int) -> tuple[str, str]:
    """A random nested formula as (hypercheck body, RTAMT text): G, F, U, &, |, ! over atoms x >= c.

    An until is ``x >= c1 U[0, b] x >= c2`` with ``c1 < c2`` and its window from 0: there the right
    side implies the left at every sample, and RTAMT's until (Maler-Nickovic: the left on [t, t'))
    and the seed paper's (the left on [t + a, t']) coincide. (With a window from a > 0 they do not:
    RTAMT asks the left side from t, the seed paper from t + a.)
    """
    if depth == 0 or rng.random() < 0.15:
        c = round(float(rng.uniform(-1.0, 1.0)), 2)
        return f"(a.x >= {c})", f"(x >= {c})"
    kind = rng.choice(["G", "F", "U", "and", "or", "not"], p=[0.27, 0.27, 0.1, 0.13, 0.13, 0.1])
    if kind in ("G", "F"):
        lo = int(rng.integers(0, 20))
        hi = lo + int(rng.integers(0, 60))
        h, r = _random_formula(rng, depth - 1)
        word = "always" if kind == "G" else "eventually"
        return f"{kind}[{lo}, {hi}] ({h})", f"{word}[{lo}:{hi}]({r})"
    if kind == "U":
        lo = 0  # where the two untils coincide (above)
        hi = int(rng.integers(1, 40))
        c1 = round(float(rng.uniform(-1.0, 0.5)), 2)
        c2 = round(c1 + float(rng.uniform(0.05, 1.0)), 2)
        return (f"((a.x >= {c1}) U[{lo}, {hi}] (a.x >= {c2}))",
                f"((x >= {c1}) until[{lo}:{hi}] (x >= {c2}))")
    if kind == "not":
        h, r = _random_formula(rng, depth - 1)
        return f"!({h})", f"not({r})"
    (h1, r1), (h2, r2) = _random_formula(rng, depth - 1), _random_formula(rng, depth - 1)
    op = "&" if kind == "and" else "|"
    return f"({h1} {op} {h2})", f"(({r1}) {kind} ({r2}))"


_PEAK = """
import resource, subprocess, sys, time
t0 = time.perf_counter()
code = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL).returncode
wall = time.perf_counter() - t0
use = resource.getrusage(resource.RUSAGE_CHILDREN)
print(use.ru_utime + use.ru_stime, use.ru_maxrss / 1024, code, wall)
"""


def _cli_cpu_peak(args: list[str], runs: int) -> tuple[float, float, float]:
    """Median CPU seconds (user + system), peak MiB and median wall seconds of a whole ``hypercheck`` process."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    env = {**os.environ, "PYTHONPATH": str(root)}
    cpu, peak, wall = [], [], []
    for _ in range(runs + 1):  # the first run warms the file system
        out = subprocess.run([sys.executable, "-c", _PEAK, sys.executable, "-m", "hypercheck", *args], cwd=root,
                             env=env, check=True, capture_output=True, text=True).stdout.split()
        assert out[2] in ("0", "1"), f"hypercheck {' '.join(args)} exited {out[2]}"
        cpu.append(float(out[0]))
        peak.append(float(out[1]))
        wall.append(float(out[3]))
    return statistics.median(cpu[1:]), max(peak[1:]), statistics.median(wall[1:])


def cli_rows(quick: bool = False) -> str:
    """`hypercheck monitor --signal` as a whole process: the trace file read, the signal written."""
    import tempfile
    from pathlib import Path

    from hypercheck.traceio import SignalSet, write_signals

    label, body, _ = FORMULAS[2]
    sizes = (10_000, 100_000) if quick else (100_000, 1_000_000, 10_000_000)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            x = _signal(n)
            spec = Path(tmp) / "spec.hstl"
            spec.write_text(SYSTEM + f"horizon {n - 1}\nformula exists a. {body}\n")
            for ext, digits, out_ext in (("npz", None, "npz"), ("csv", None, "npz"), ("csv", 6, "npz"),
                                         ("csv", None, "csv")):
                traces = Path(tmp) / f"x.{ext}"
                if ext == "csv" and digits is not None:  # a logger's six decimals: the reader's exact fast path
                    traces.write_text("trace,t,x\n" + "".join(f"0,{t},{v:.{digits}f}\n" for t, v in enumerate(x.tolist())))
                else:  # repr's 17 digits (what hypercheck writes): the long-double path
                    write_signals(traces, SignalSet(("0",), ("x",), x[None, :, None]))
                size = traces.stat().st_size
                out = Path(tmp) / f"signal.{out_ext}"
                cpu, peak, wall = _cli_cpu_peak(["monitor", str(spec), "--traces", str(traces), "--signal", str(out),
                                                 "-q"], 1 if quick or n >= 10_000_000 else 3)
                what = "." + ext + ("" if ext == "npz" else f", {'6 decimals' if digits else 'repr'}")
                rows.append(f"| {n:,} | {what} | {size / 2**20:.0f} | .{out_ext} | {wall:.2f} | {cpu:.2f} | {peak:.0f} |")
    return "\n".join([
        f"### The command line: `hypercheck monitor --traces FILE --signal OUT` on `{label}`", "",
        "Whole processes (start-up, reading the trace file, the monitor, writing the signal): median wall and CPU"
        " seconds (user + system) of 3 runs after a warm-up (1 at 1e7), and the peak resident memory. A CSV is read"
        " a block of 1 MiB at a time, scanned with numpy (`hypercheck/csvblocks.py`); the signal is evaluated over"
        " spans of time that overlap by the formula's depth, and written a block at a time.", "",
        "| samples | trace file | MiB | signal | wall s | CPU s | peak MiB |", "|---|---|---|---|---|---|---|", *rows])


def random_formulas(quick: bool = False, count: int = 12, big: int = 6) -> str:
    """Median speed-up over RTAMT of the robustness signal on random nested formulas, at 1e5 and 1e6 samples."""
    import random

    draw = random.SystemRandom().randrange(2**31)
    rng = np.random.default_rng(draw)
    count, big = (3, 1) if quick else (count, big)
    sections = []
    for n, how_many in ((10_000 if quick else 100_000, count), (100_000 if quick else 1_000_000, big)):
        runs = 1 if quick or n >= 1_000_000 else 3
        x = _signal(n)
        ups, rows, agree = [], [], 0
        for i in range(how_many):
            body, formula = _random_formula(rng, int(rng.integers(2, 5)))
            ht, hv = _time_hypercheck(_spec(body, n - 1), x, 3 * runs)
            rt, rv = _time_rtamt(formula, x, runs)
            h, r = statistics.median(ht), statistics.median(rt)
            ok = _agree(hv, rv)
            agree += ok
            ups.append(r / h)
            rows.append(f"| {i + 1} | `{body if len(body) <= 80 else body[:77] + '...'}` | {h:.4f} | {r:.3f} |"
                        f" {r / h:,.0f}x | {'yes' if ok else '**NO**'} |")
        sections.append("\n".join([
            f"**{n:,} samples, {how_many} formulas:** median speed-up **{statistics.median(ups):,.0f}x**"
            f" (range {min(ups):,.0f}x-{max(ups):,.0f}x); the signals agree on {agree} of {how_many}.", "",
            "| # | formula | signal s | RTAMT s | speed-up | agree |", "|---|---|---|---|---|---|", *rows]))
    return "\n".join([
        "### Random nested formulas: the robustness signal vs RTAMT", "",
        f"Formulas drawn afresh at each run (generator seeded with {draw}, to replay it): G, F, until, &, |, !"
        " over atoms x >= c, windows up to 80 and nesting depth up to 4. Equal work: `api.monitor(...,"
        f" signal=True)` (median of {3 * (1 if quick else 3)} calls; 3 at 1e6) against RTAMT's `evaluate`"
        " (median of 3, one at 1e6; its `parse()` is not timed), in this process.", "",
        *[x for sec in sections for x in (sec, "")]]).rstrip()


TRACESET = [
    ("forall a. exists b. G[0,20] |a.x - b.x| <= 0.5 & F[0,50] b.x >= 1", 2,
     "formula forall a. exists b. G[0, 20] (b.x - a.x <= 0.5 & a.x - b.x <= 0.5) & F[0, 50] (b.x >= 1)"),
    ("forall a. exists b. exists c. G[0,20] (b.x - a.x <= 0.5 & c.x - a.x >= -0.5) & F[0,50] (b.x >= 1 & c.x <= -1)",
     3, "formula forall a. exists b. exists c. G[0, 20] (b.x - a.x <= 0.5 & c.x - a.x >= -0.5)"
        " & F[0, 50] (b.x >= 1 & c.x <= -1)"),
]
COUNTS = (100, 300, 1_000, 3_000, 10_000)


def _cpu_run(fn):
    """``(cpu seconds, wall seconds, result)`` of one call."""
    c0, w0 = time.process_time(), time.perf_counter()
    res = fn()
    return time.process_time() - c0, time.perf_counter() - w0, res


def trace_sets(quick: bool = False, budget: float = 120.0) -> str:
    from hypercheck import api
    from hypercheck.semantics.monitor import evaluate_trace_set

    lines = ["## HyperSTL over trace sets", "",
             "n recorded traces of 100 steps (random walks); each quantifier ranges over all n, so a k-trace"
             " formula has n^k tuples. `search` (the default, `method='prune'`) is the alpha-beta search over the"
             " quantifier nest with per-trace atom bounds; `grid` (`method='grid'`) evaluates every tuple,"
             " vectorised over blocks of bounded memory: the baseline, measured in the same run. CPU seconds"
             " (process time) are medians of 3 runs (1 for the grid when it takes over 10 s); `agree` compares"
             " robustness, truth and choices exactly. A method is not run where its previous size predicts more"
             f" than {budget:g} s (n^k scaling, pessimistic for the search).", "",
             "| formula | traces | tuples | search CPU s | search wall s | grid CPU s | speed-up | robustness | agree |",
             "|---|---|---|---|---|---|---|---|---|"]
    rng = np.random.default_rng(0)
    for label, k, formula in TRACESET:
        spec = api.loads(SYSTEM + "horizon 99\n" + formula + "\n", "<bench>")
        cell = label.replace("|", "\\|")  # a table cell
        last_grid = last_search = 0.0
        counts = COUNTS[:2] if quick else COUNTS
        for j, n in enumerate(counts):
            X = np.cumsum(rng.uniform(-0.3, 0.3, (n, 100, 1)), axis=1)
            ratio = (n / counts[j - 1]) ** k if j else 1.0
            if last_search * ratio > budget:
                lines.append(f"| {cell} | {n:,} | {n ** k:.1e} | not run (about {last_search * ratio:,.0f} s"
                             " predicted) | | | | | |")
                break
            runs = [_cpu_run(lambda: evaluate_trace_set(spec.prefix, spec.body, X)) for _ in range(1 if quick else 3)]
            cpu = statistics.median(r[0] for r in runs)
            wall = statistics.median(r[1] for r in runs)
            res = runs[0][2]
            last_search = cpu
            if last_grid * ratio > budget:
                lines.append(f"| {cell} | {n:,} | {n ** k:.1e} | {cpu:.3f} | {wall:.3f} | not run"
                             f" (about {last_grid * ratio:,.0f} s predicted) | | {res.robustness:.4g} | |")
                last_grid *= ratio
                continue
            grun = [_cpu_run(lambda: evaluate_trace_set(spec.prefix, spec.body, X, method="grid"))]
            if grun[0][0] < 10 and not quick:
                grun += [_cpu_run(lambda: evaluate_trace_set(spec.prefix, spec.body, X, method="grid"))
                         for _ in range(2)]
            gcpu = statistics.median(r[0] for r in grun)
            last_grid = gcpu
            agree = grun[0][2] == res
            lines.append(f"| {cell} | {n:,} | {n ** k:.1e} | {cpu:.3f} | {wall:.3f} | {gcpu:.3f} |"
                         f" {gcpu / cpu:,.1f}x | {res.robustness:.4g} | {'yes' if agree else '**NO**'} |")
    return "\n".join(lines)


SYSTEM_XY = """system s
  state x in [-100, 100], y in [-100, 100]
  input u in [-1, 1]
  next x = x + u
  next y = y + u
  init x = 0, y = 0
end
"""


def _three_formula(rng) -> str:
    """A random three-quantifier formula with exists innermost (forall forall exists) or in the middle
    (forall exists forall), over random windows and thresholds, in one of three shapes."""
    kinds = ("forall", "forall", "exists") if rng.random() < 0.5 else ("forall", "exists", "forall")
    w1, w2 = int(rng.integers(3, 12)), int(rng.integers(2, 7))
    d1, d2 = round(float(rng.uniform(0.5, 3.0)), 2), round(float(rng.uniform(0.2, 1.5)), 2)
    shape = int(rng.integers(3))
    if shape == 0:
        body = f"G[0, {w1}] (a.x - c.x <= {d1} | F[0, {w2}] (b.y - c.y >= {d2}))"
    elif shape == 1:
        body = f"F[0, {w1}] (c.x - a.x >= {-d1} & G[0, {w2}] (c.y - b.y <= {d2}))"
    else:
        body = f"G[0, {w1}] (a.x - b.x <= {d1}) | F[0, {w2}] (c.y - a.y >= {d2} & b.x - c.x <= {d1})"
    return " ".join(f"{k} {v}." for k, v in zip(kinds, "abc")) + " " + body


def three_quantifiers(quick: bool = False) -> str:
    """Three quantifiers with exists innermost or in the middle, over 1,000 random walks: formulas and
    traces drawn afresh at each run; the search against the grid of every tuple at 100 traces."""
    import random

    from hypercheck import api
    from hypercheck.semantics.monitor import evaluate_trace_set

    draw = random.SystemRandom().randrange(2**31)
    rng = np.random.default_rng(draw)
    count = 2 if quick else 8
    big = 200 if quick else 1_000
    rows, cpus = [], []
    for i in range(count):
        formula = _three_formula(rng)
        spec = api.loads(SYSTEM_XY + f"horizon 19\nformula {formula}\n", "<bench>")
        small = np.cumsum(rng.uniform(-1, 1, (100, 20, 2)), axis=1)
        X = np.cumsum(rng.uniform(-1, 1, (big, 20, 2)), axis=1)
        got = evaluate_trace_set(spec.prefix, spec.body, small)
        grid = evaluate_trace_set(spec.prefix, spec.body, small, method="grid")
        cpu, wall, res = _cpu_run(lambda: evaluate_trace_set(spec.prefix, spec.body, X))
        cpus.append(cpu)
        rows.append(f"| {i + 1} | `{formula}` | {'yes' if got == grid else '**NO**'} | {cpu:.2f} | {wall:.2f} |"
                    f" {res.robustness:.4g} | {'holds' if res.satisfied else 'violated'} |")
    return "\n".join([
        f"### Three quantifiers, exists innermost or in the middle, over {big:,} traces ({big ** 3:.0e} tuples)", "",
        f"Random formulas and random walks of 20 samples (x, y), drawn afresh at each run (generator seeded with"
        f" {draw}). `agree`: the search gives the robustness, truth and choices of evaluating every tuple, on"
        f" 100 traces of the same kind (10^6 tuples). CPU and wall seconds of one search over {big:,} traces.", "",
        f"Median {statistics.median(cpus):.2f} CPU s, slowest {max(cpus):.2f}.", "",
        "| # | formula | agree (100 traces) | CPU s | wall s | robustness | verdict |",
        "|---|---|---|---|---|---|---|", *rows])


def _version(pkg):
    from importlib.metadata import version

    return version(pkg)


def run(quick: bool = False) -> str:
    return single_trace(quick) + "\n\n" + trace_sets(quick) + "\n\n" + three_quantifiers(quick)
