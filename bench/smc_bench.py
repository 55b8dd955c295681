"""Statistical model checking (issue 35): the sequential test against the fixed-sample estimate.

    python bench/smc_bench.py [--quick] [--seed N]

``specs/examples/drift_walk.hstl`` (two runs of a docking robot under random drift). The question
"does the formula hold with probability at least p?" answered two ways, in the same run: the
estimate (the Chernoff-Hoeffding sample count for a half-width 0.01 at confidence 0.99, its
Clopper-Pearson interval compared with p), and Wald's sequential test (indifference 0.01, each
error at most 0.01). Each is repeated over fresh seeds drawn from the seed printed; the
reference probability is a 400,000-sample estimate of the same run.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from hypercheck import api  # noqa: E402
from hypercheck.solve import statistical as S  # noqa: E402

SPEC = ROOT / "specs" / "examples" / "drift_walk.hstl"
ASKED = (0.80, 0.83, 0.86, 0.90)


def _cpu(f):
    c0 = time.process_time()
    out = f()
    return out, time.process_time() - c0


def run(quick: bool = False, seed: int | None = None) -> str:
    reps = 5 if quick else 30
    seed = int(np.random.SeedSequence().entropy % 2**32) if seed is None else seed
    seeds = np.random.default_rng(seed).integers(0, 2**31, size=reps + 1)
    spec = api.load(SPEC)
    ref = S.estimate(spec, 400_000, 0.999, int(seeds[-1]))
    n_est = S.okamoto_samples(0.01, 0.99)
    rows = []
    for p in ASKED:
        est_cpu, est_answers, sprt_cpu, sprt_samples, sprt_answers = [], [], [], [], []
        for s in seeds[:reps]:
            e, c = _cpu(lambda: S.estimate(spec, n_est, 0.99, int(s)))
            est_cpu.append(c)
            est_answers.append("at least" if e.lower >= p else "below" if e.upper < p else "undecided")
            t, c = _cpu(lambda: S.sprt(spec, p, 0.01, 0.99, int(s)))
            sprt_cpu.append(c)
            sprt_samples.append(t.samples)
            sprt_answers.append(t.decision or "undecided")

        def tally(xs):
            return ", ".join(f"{k} {xs.count(k)}" for k in ("at least", "below", "undecided") if xs.count(k))

        rows.append(f"| {p:.2f} | {n_est} | {statistics.median(est_cpu):.3f} | {tally(est_answers)} |"
                    f" {int(statistics.median(sprt_samples))} ({min(sprt_samples)}-{max(sprt_samples)}) |"
                    f" {statistics.median(sprt_cpu):.4f} | {tally(sprt_answers)} |")
    return "\n".join([
        "## Statistical model checking: the sequential test against the estimate (issue 35)",
        "",
        f"`{SPEC.relative_to(ROOT)}`: P[formula] for two independent runs, reference {ref.estimate:.4f}"
        f" (99.9% Clopper-Pearson [{ref.lower:.4f}, {ref.upper:.4f}], {ref.samples} samples). Each question"
        f" \"at least p?\" answered {reps} times over fresh seeds (seed {seed}): by the estimate ({n_est} samples,"
        " the Chernoff-Hoeffding count for a half-width 0.01 at confidence 0.99; 'at least' when its 99%"
        " interval lies above p, 'below' when under, else undecided) and by Wald's sequential test"
        " (indifference 0.01, each error at most 0.01). CPU seconds are medians; the sampled runs are"
        " simulated and monitored in batches by numpy.",
        "",
        "| p | estimate samples | estimate CPU s | estimate answers | test samples, median (range) | test CPU s"
        " | test answers |",
        "|---|---|---|---|---|---|---|",
        *rows,
    ])


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seed", type=int, default=None)
    a = ap.parse_args()
    print(run(a.quick, a.seed))
