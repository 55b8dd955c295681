"""Would a compiled kernel pay for itself? The monitor's numpy windows against numba, on equal work.

Issue 33 asks, if numpy cannot get close to the memory-bandwidth limit, what a compiled kernel
would give and whether it is worth the dependency. Measured here, in one process each:

- **one pass**: ``np.minimum`` of two shifted views into a preallocated array, the cost of reading
  the signal twice and writing it once: no window algorithm can do less;
- **numpy**: ``semantics.monitor.sliding_min`` (by doubling, ``O(n log w)``), what hypercheck runs;
- **numba**: van Herk / Gil-Werman (``O(n)``: a prefix and a suffix scan per block of ``w``), compiled
  with ``@njit`` (the compile is timed apart), the best-known kernel for this;
- the whole robustness signal of ``G[0, 50] F[0, 20] (x >= 0.5)``, the two windows and the atom,
  numpy (``trace_set_signal``) against the numba kernels composed.

Every figure is the median CPU time of 5 calls; outputs are checked equal. numba's import and
compile are timed in fresh processes, since a command-line run pays them each time. numba is a
benchmark-only dependency: without it, this section says so and measures numpy alone.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time

import numpy as np

WINDOWS = (10, 100, 1_000, 10_000)


def _cpu(fn, runs: int = 5) -> float:
    fn()
    times = []
    for _ in range(runs):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return statistics.median(times)


def _kernels():
    """The numba kernels, compiled; None without numba."""
    try:
        from numba import njit
    except ImportError:
        return None

    def make(less):
        @njit(cache=False)
        def sliding(x, w):  # van Herk / Gil-Werman: out[t] = the extreme of x[t .. t + w - 1]
            n = x.shape[0]
            g = np.empty(n)  # running extremes from each block's start
            h = np.empty(n)  # and from its end
            for s in range(0, n, w):
                e = min(n, s + w)
                acc = x[s]
                g[s] = acc
                for i in range(s + 1, e):
                    if less(x[i], acc):
                        acc = x[i]
                    g[i] = acc
                acc = x[e - 1]
                h[e - 1] = acc
                for i in range(e - 2, s - 1, -1):
                    if less(x[i], acc):
                        acc = x[i]
                    h[i] = acc
            out = np.empty(n - w + 1)
            for t in range(n - w + 1):
                a, b = h[t], g[t + w - 1]
                out[t] = a if less(a, b) else b
            return out
        return sliding

    sliding_min = make(njit(lambda a, b: a < b))
    sliding_max = make(njit(lambda a, b: a > b))

    t0 = time.process_time()
    sliding_min(np.arange(100.0), 7)
    sliding_max(np.arange(100.0), 7)
    compile_s = time.process_time() - t0
    return sliding_min, sliding_max, compile_s


def _ms(seconds: float) -> str:
    return f"{seconds * 1e3:.3g} ms"


def _import_cost() -> float | None:
    """CPU seconds of ``import numba`` in a fresh process, beyond a bare interpreter's start."""
    code = ("import resource, time\n"
            "t0 = time.process_time()\n"
            "import numba\n"
            "print(time.process_time() - t0)")
    try:
        out = [float(subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout)
               for _ in range(3)]
    except (subprocess.CalledProcessError, ValueError):
        return None
    return statistics.median(out)


def run(quick: bool = False, seed: int | None = None) -> str:
    from hypercheck.api import loads
    from hypercheck.semantics.monitor import sliding_min, trace_set_signal

    seed = int(np.random.SeedSequence().entropy % 2**32) if seed is None else seed
    rng = np.random.default_rng(seed)
    sizes = (100_000, 1_000_000) if quick else (1_000_000, 10_000_000)
    kernels = _kernels()
    lines = [f"Seed {seed} (random-walk signals drawn afresh). Median CPU time of 5 calls in one process;"
             " outputs checked equal.", ""]
    if kernels is None:
        lines.append("numba is not installed: numpy alone.")
        lines.append("")
    else:
        nb_min, nb_max, compile_s = kernels
        imp = _import_cost()
        import numba
        lines.append(f"numba {numba.__version__}: `import numba` costs {imp:.2f} CPU s in a fresh process"
                     f" and compiling the two kernels {compile_s:.2f} s, paid by every command-line run"
                     " (or cached on disk, which a read-only install cannot).")
        lines.append("")
    lines += ["| samples | window | one pass | numpy (doubling) | numba (van Herk) | numpy / one pass |"
              " numpy / numba |", "|---|---|---|---|---|---|---|"]
    for n in sizes:
        x = np.cumsum(rng.standard_normal(n)) * 0.01
        buf = np.empty(n - 1)
        one = _cpu(lambda: np.minimum(x[:-1], x[1:], out=buf))
        for w in WINDOWS:
            ours = sliding_min(x, 0, w - 1)
            t_np = _cpu(lambda: sliding_min(x, 0, w - 1))
            if kernels is not None:
                theirs = nb_min(x, w)
                assert np.array_equal(ours, theirs), "numba's window differs from numpy's"
                t_nb = _cpu(lambda: nb_min(x, w))
                nb_cells = [_ms(t_nb), f"{t_np / t_nb:.2f}x"]
            else:
                nb_cells = ["-", "-"]
            lines.append(f"| {n:,} | {w:,} | {_ms(one)} | {_ms(t_np)} | {nb_cells[0]} | {t_np / one:.1f}x |"
                         f" {nb_cells[1]} |")
    # A whole signal.
    spec = loads("system s\n  state x in [-10, 10]\n  input u in [-1, 1]\n  next x = x + u\n  init x = 0\nend\n"
                 "horizon 70\nformula exists a. G[0, 50] F[0, 20] (a.x >= 0.5)\n", "<bench>")
    lines += ["", "The whole signal of `G[0, 50] F[0, 20] (x >= 0.5)`:", "",
              "| samples | numpy (`trace_set_signal`) | numba kernels composed | numpy / numba |", "|---|---|---|---|"]
    for n in sizes:
        x = np.cumsum(rng.standard_normal(n)) * 0.01
        X = x[None, :, None]
        ours = trace_set_signal(spec.prefix, spec.body, X)[0]
        t_np = _cpu(lambda: trace_set_signal(spec.prefix, spec.body, X))
        if kernels is not None:
            def composed():
                return nb_min(nb_max(x - 0.5, 21), 51)
            assert np.array_equal(ours, composed()), "the composed numba signal differs"
            t_nb = _cpu(composed)
            lines.append(f"| {n:,} | {_ms(t_np)} | {_ms(t_nb)} | {t_np / t_nb:.2f}x |")
        else:
            lines.append(f"| {n:,} | {_ms(t_np)} | - | - |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(run(quick="--quick" in sys.argv))
