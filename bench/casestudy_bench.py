"""The seed paper's case studies end to end (api.synth, as `hypercheck synth` runs them).

Five runs each in this process: the median and spread of the wall time, the
median time per phase, the CEGIS rounds and MILP solves, and the verdict.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# spec, label, target seconds (issue 11: CPU, here the process's), synth's keyword arguments
CASES = [
    ("specs/paper/pre_opacity.hstl", "pre-opacity (literal)", 5.0, {}),
    ("specs/paper/pre_opacity.hstl", "pre-opacity (literal), --non-vacuous", 3.0, {"non_vacuous": True}),
    ("specs/paper/pre_opacity_visit.hstl", "pre-opacity, must visit A4", 2.0, {}),
    ("specs/paper/anonymity3.hstl", "3-anonymity", 10.0, {}),
    ("specs/paper/distinguishability.hstl", "distinguishability (literal)", 2.0, {}),
    ("specs/paper/distinguishability_reach.hstl", "distinguishability, must end in A3", 2.0, {}),
]
PHASES = ("parse", "check", "encode", "solve", "validate", "falsify", "other")


def run(quick: bool = False, runs: int = 5) -> str:
    from hypercheck import api
    from hypercheck.solve.verdict import Expect, expect_word

    def synth_word(o):
        return expect_word(o.status, o.certainty, o.inputs is not None)

    runs = 1 if quick else runs
    lines = ["## The seed case studies end to end", "",
             f"`api.synth` on each spec from its own start, {runs} run(s) in this process; wall seconds"
             " (median, min-max) and CPU seconds of the process (median, compared with the target); phases are"
             " medians. `verdict` is in the words of `expect` (`candidate`: a plan with no counterexample"
             " found, not proved)."
             " `lin. encode` is the encoding of the linearised steps' MILPs as a share of the total (issue 14's"
             " target: under 10%; a relaxation's one encoding, a proof step, is not in it).", "",
             "| case | verdict | total s | CPU s | " + " | ".join(PHASES) + " | lin. encode | MILP solves | CEGIS rounds |"
             " target | met |",
             "|---|---|---|---|" + "---|" * len(PHASES) + "---|---|---|---|---|"]
    for path, label, target, kw in CASES:
        totals, cpus, phases, outs, lin = [], [], {p: [] for p in PHASES}, [], []
        for _ in range(runs):
            t0, c0 = time.perf_counter(), time.process_time()
            spec = api.load(ROOT / path)
            out = api.synth(spec, **kw)
            totals.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
            for p in PHASES:
                phases[p].append(out.seconds.get(p, 0.0))
            outs.append(out)
            lin.append(sum(r.encode_seconds for r in out.solves if "linearised" in r.phase) / out.seconds["total"])
        out = outs[-1]
        verdicts = sorted({synth_word(o) for o in outs})
        med = statistics.median(cpus)
        decided = synth_word(out) is Expect.SAT
        met = ("met" if med < target else "**missed**") if decided else \
            ("met (time), verdict not proved" if synth_word(out) is Expect.CANDIDATE and med < target
             else "**missed**: no plan found")
        lines.append(f"| {label} | {'/'.join(verdicts)} | {statistics.median(totals):.2f} ({min(totals):.2f}-"
                     f"{max(totals):.2f}) | {med:.2f} | "
                     + " | ".join(f"{statistics.median(phases[p]):.3f}" for p in PHASES)
                     + f" | {100 * statistics.median(lin):.0f}% | {len(out.solves)} | {len(out.rounds)} | < {target:g}"
                       f" | {met} |")
    return "\n".join(lines)
