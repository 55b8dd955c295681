"""Monitoring: hypercheck's monitor vs RTAMT on single traces, and HyperSTL over trace sets.

Single-trace part: RTAMT's discrete-time offline monitor (standard semantics)
against what a hypercheck user calls, on the same formula and signal, in this
process: ``api.monitor`` (the public API: its checks of the traces, the
monitor, the state-bound scan) and ``hypercheck monitor`` (the command line,
a whole process reading the traces from a file). RTAMT computes the whole
robustness signal, which its API needs for the value at time 0; api.monitor
computes the verdict at time 0 and reads only the samples the formula looks
at (0 .. depth), but checks every sample against the state bounds. The
tables give medians and check that the robustness values at time 0 are
equal. The random part draws nested formulas (G, F, &, |, ! over atoms
x >= c, no until) and gives the median speed-up over them.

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


def _time_hypercheck(spec, x: np.ndarray, runs: int):
    """Seconds of ``api.monitor`` on the one trace ``x`` (the public API, as a user calls it), and its robustness."""
    from hypercheck import api

    X = x[None, :, None]
    api.monitor(spec, X)  # the first call imports the monitor
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        out = api.monitor(spec, X)
        times.append(time.perf_counter() - t0)
    return times, out.robustness


def _time_rtamt(formula: str, x: np.ndarray, runs: int):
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
        value = float(out[0][1])
    return times, value


def single_trace(quick: bool = False, rtamt_budget: float = 60.0) -> str:
    sizes = SIZES[:2] if quick else SIZES
    lines = ["## Monitoring one trace: hypercheck vs RTAMT", "",
             f"RTAMT {_version('rtamt')} (`StlDiscreteTimeOfflineSpecification`, the whole robustness signal) vs"
             " hypercheck's public `api.monitor` (the verdict at time 0, with its checks of every sample);"
             " medians over the runs (3, or 1 where RTAMT takes more than 10 s); `agree` compares the"
             " robustness at time 0 exactly (==).", "",
             "| formula | samples | api.monitor s | RTAMT s | speed-up | robustness at 0 | agree |",
             "|---|---|---|---|---|---|---|"]
    for label, body, formula in FORMULAS:
        skip_rtamt = False
        for n in sizes:
            x = _signal(n)
            spec = _spec(body, n - 1)
            runs = 1 if quick else 3
            ht, hv = _time_hypercheck(spec, x, runs)
            if skip_rtamt:
                lines.append(f"| {label} | {n:,} | {statistics.median(ht):.4f} | not run (RTAMT over"
                             f" {rtamt_budget:g} s at the previous size) | | {hv:.6g} | |")
                continue
            rt, rv = _time_rtamt(formula, x, 1)
            if rt[0] < 10 and not quick:
                rt += _time_rtamt(formula, x, 2)[0]
            skip_rtamt = rt[0] * 10 > rtamt_budget
            speed = statistics.median(rt) / statistics.median(ht)
            lines.append(f"| {label} | {n:,} | {statistics.median(ht):.4f} | {statistics.median(rt):.3f} |"
                         f" {speed:,.0f}x | {hv:.6g} | {'yes' if hv == rv else f'**NO** (RTAMT {rv:.6g})'} |")
    # Window independence: the same formula with growing windows over 1e5 (1e4 quick) samples.
    n = 10_000 if quick else 100_000
    x = _signal(n)
    lines += ["", f"Window length vs time, `G[0,w] F[0,w] x >= 0.5` over {n:,} samples (hypercheck's"
              " internal `robustness`, the whole signal; van Herk/Gil-Werman sliding min/max):", "",
              "| w | hypercheck s (median of 5) |", "|---|---|"]
    for w in WINDOWS:
        if 2 * w >= n:
            continue
        spec = _spec(f"G[0, {w}] (F[0, {w}] (a.x >= 0.5))", n - 1)
        ht, _ = _time_signal(spec, x, 1 if quick else 5)
        lines.append(f"| {w:,} | {statistics.median(ht):.4f} |")
    return "\n".join(lines) + "\n\n" + random_formulas(quick)


def _time_signal(spec, x: np.ndarray, runs: int):
    """Seconds of the internal monitor computing the whole robustness signal of ``x``."""
    from hypercheck.semantics.monitor import robustness

    sig = [x[None, :, None]]
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        r = robustness(spec.body, sig)
        times.append(time.perf_counter() - t0)
    return times, float(r[0, 0])


def _random_formula(rng, depth: int) -> tuple[str, str]:
    """A random nested formula as (hypercheck body, RTAMT text): G, F, &, |, ! over atoms x >= c."""
    if depth == 0 or rng.random() < 0.15:
        c = round(float(rng.uniform(-1.0, 1.0)), 2)
        return f"(a.x >= {c})", f"(x >= {c})"
    kind = rng.choice(["G", "F", "and", "or", "not"], p=[0.3, 0.3, 0.15, 0.15, 0.1])
    if kind in ("G", "F"):
        lo = int(rng.integers(0, 20))
        hi = lo + int(rng.integers(0, 60))
        h, r = _random_formula(rng, depth - 1)
        word = "always" if kind == "G" else "eventually"
        return f"{kind}[{lo}, {hi}] ({h})", f"{word}[{lo}:{hi}]({r})"
    if kind == "not":
        h, r = _random_formula(rng, depth - 1)
        return f"!({h})", f"not({r})"
    (h1, r1), (h2, r2) = _random_formula(rng, depth - 1), _random_formula(rng, depth - 1)
    op = "&" if kind == "and" else "|"
    return f"({h1} {op} {h2})", f"(({r1}) {kind} ({r2}))"


def _cli_cpu(args: list[str], runs: int) -> float:
    """Median CPU seconds (user + system) of a whole ``hypercheck`` process."""
    import os
    import resource
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    env = {**os.environ, "PYTHONPATH": str(root)}
    times = []
    for _ in range(runs + 1):  # the first run warms the file system
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run([sys.executable, "-m", "hypercheck", *args], cwd=root, env=env, check=False,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        times.append((after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime))
    return statistics.median(times[1:])


def _cli_call(args: list[str]) -> float:
    """CPU seconds of one ``hypercheck.cli.main(args)`` call in this process (its output swallowed)."""
    import contextlib
    import io

    from hypercheck.cli import main

    out = io.StringIO()
    c0 = time.process_time()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
        code = main(args)
    seconds = time.process_time() - c0
    assert code in (0, 1), f"hypercheck {' '.join(args)} exited {code}: {out.getvalue()[-500:]}"
    return seconds


_PAIR = """
import sys, json
sys.path.insert(0, sys.argv[1])
from monitor_bench import _cli_call
full, short = json.loads(sys.argv[2]), json.loads(sys.argv[3])
_cli_call(short)  # imports, the parser tables, the file system: what every invocation's start-up pays
a = _cli_call(full)
b = _cli_call(short)
print(json.dumps([a, b]))
"""


def _cli_after_startup(full: list[str], short: list[str], runs: int) -> tuple[float, float]:
    """The CLI entry point after start-up: (median CPU s of a call on ``full``, median extra over ``short``).

    A call is everything one invocation does (argument parsing, reading and checking the spec,
    reading the traces, monitoring, the report) without the interpreter's start-up and the
    imports. ``short`` is the same command on the shortest trace the formula accepts: the
    extra CPU of ``full`` over it is what the command costs per trace beyond its fixed costs
    (the arguments and the spec), which is what RTAMT's figure is (its ``parse()`` is not timed).

    Each of the ``runs`` pairs is measured in a new process, after one call on ``short`` that
    pays the start-up: the call on ``full`` is then the first to allocate arrays of the trace's
    size, as in a real invocation. (In a long-lived process the allocator keeps such memory
    mapped after the first large arrays, and the same call costs less: 0.5 against 2.3 ms
    per trace when it was measured so.) The
    extra is the median of the pairs' differences.
    """
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    here = Path(__file__).resolve().parent
    env = {**os.environ, "PYTHONPATH": str(here.parent)}
    calls, extras = [], []
    for _ in range(runs):
        out = subprocess.run([sys.executable, "-c", _PAIR, str(here), json.dumps(full), json.dumps(short)],
                             env=env, check=True, capture_output=True, text=True).stdout
        a, b = json.loads(out.strip().splitlines()[-1])
        calls.append(a)
        extras.append(a - b)
    return statistics.median(calls), statistics.median(extras)


def _depth(spec) -> int:
    from hypercheck import core

    return core.depth(spec.body)


def random_formulas(quick: bool = False, count: int = 12, n: int = 100_000) -> str:
    """Median speed-up over RTAMT of api.monitor and of `hypercheck monitor` on random nested formulas."""
    import tempfile
    from pathlib import Path

    from hypercheck.traceio import SignalSet, write_signals

    count = 3 if quick else count
    n = 10_000 if quick else n
    runs = 1 if quick else 3
    rng = np.random.default_rng(1)
    x = _signal(n)
    api_up, warm_up, extra_up, rows, disagree = [], [], [], [], 0
    with tempfile.TemporaryDirectory() as tmp:
        traces = {ext: str(Path(tmp) / f"x.{ext}") for ext in ("npz", "csv")}
        for path in traces.values():
            write_signals(path, SignalSet(("0",), ("x",), x[None, :, None]))
        short = str(Path(tmp) / "short.npz")
        for i in range(count):
            body, formula = _random_formula(rng, int(rng.integers(2, 5)))
            spec = _spec(body, n - 1)
            ht, hv = _time_hypercheck(spec, x, 5 * runs)
            rt, rv = _time_rtamt(formula, x, runs)
            disagree += hv != rv
            spec_path = Path(tmp) / "spec.hstl"
            spec_path.write_text(SYSTEM + f"horizon {n - 1}\nformula exists a. {body}\n")
            # Start-up: the same command on the shortest trace the formula accepts (depth + 1 samples).
            write_signals(short, SignalSet(("0",), ("x",), x[None, : _depth(spec) + 1, None]))
            cmd = ["monitor", str(spec_path), "--traces"]
            start = _cli_cpu([*cmd, short, "-q"], runs)
            whole = {ext: _cli_cpu([*cmd, p, "-q"], runs) for ext, p in traces.items()}
            warm, extra = _cli_after_startup([*cmd, traces["npz"], "-q"], [*cmd, short, "-q"], 5 * runs)
            r = statistics.median(rt)
            h = statistics.median(ht)
            api_up.append(r / h)
            warm_up.append(r / warm)
            # A trace this short can cost less than the noise of a pair: no figure then, and none in the median.
            per_trace = f"{r / extra:,.0f}x" if extra > 0 else "not measurable (extra <= 0)"
            if extra > 0:
                extra_up.append(r / extra)
            rows.append(f"| {i + 1} | `{body if len(body) <= 70 else body[:67] + '...'}` | {h:.5f} | {r:.3f} |"
                        f" {r / h:,.0f}x | {warm:.4f} | {r / warm:,.0f}x | {extra:.4f} | {per_trace} |"
                        f" {start:.3f} | {whole['npz']:.3f} | {whole['csv']:.3f} | {'yes' if hv == rv else '**NO**'} |")
    return "\n".join([
        f"### Random nested formulas over {n:,} samples: api.monitor and `hypercheck monitor` vs RTAMT", "",
        f"{count} random formulas (seed 1). api.monitor: median of {5 * runs} calls; RTAMT: median of {runs}"
        " `evaluate` calls (its `parse()` is not timed). `CLI call` is the command line's entry point,"
        " `hypercheck.cli.main([\"monitor\", spec, \"--traces\", x.npz, \"-q\"])`, after the start-up: everything"
        " an invocation does (its arguments, reading and checking the spec, reading the traces, the monitor,"
        " the report) but the interpreter's start-up and the imports; `CLI per trace` is what such a call"
        " costs beyond the same call on the shortest trace the formula accepts (depth + 1 samples): the"
        " command's cost for the trace, without its fixed costs (the arguments and the spec), as RTAMT's"
        f" figure is without its parse. Both are medians over {5 * runs} new processes, each of which pays"
        " its start-up with a call on the short trace and then times one call on the whole trace and one on"
        " the short one (the extra is the median of the differences): the call on the whole trace is the"
        " process's first with arrays of its size, as in a real invocation. The last three columns are whole processes (median CPU"
        f" seconds, user + system, of {runs} after a warm-up): on the shortest trace (`start-up`), and on the"
        " whole trace in an .npz and in a CSV file.", "",
        f"Median speed-up over RTAMT: **api.monitor {statistics.median(api_up):,.0f}x**, **the CLI per trace"
        f" {statistics.median(extra_up) if extra_up else float('nan'):,.0f}x**, the CLI call with its fixed costs"
        f" {statistics.median(warm_up):,.0f}x; robustness at 0 agrees on {count - disagree} of {count}.", "",
        "| # | formula | api.monitor s | RTAMT s | speed-up | CLI call CPU s | speed-up | CLI per trace CPU s |"
        " speed-up | start-up CPU s | CLI .npz CPU s | CLI .csv CPU s | agree |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        *rows,
    ])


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


def _version(pkg):
    from importlib.metadata import version

    return version(pkg)


def run(quick: bool = False) -> str:
    return single_trace(quick) + "\n\n" + trace_sets(quick)
