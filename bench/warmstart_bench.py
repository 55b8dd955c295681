"""Warm starts: linearised steps from the last accepted step, CEGIS re-solves from the last re-solve.

1. The linearised case studies are synthesised twice in this process, through HiGHS as
   usual and through the same backend with every start dropped (targets and absolute
   gaps kept), and the branch-and-bound nodes and CPU seconds of all their MILPs compared.
2. The CEGIS specs (the shipped ones with an alternation, and integer systems whose loops
   run many rounds) are decided with and without the partial start of each exact re-solve
   (``Hint.start_only``: the last re-solve's instances; linearised starts kept in both),
   interleaved, medians of 3 CPU seconds; nodes and MILP CPU from the last run. The loops run
   with counterexamples kept as points (no ties, ``cegis.Tied``): a tie ends the 'twin' loop
   in one round and shortens 'iff', and this section measures the starts of long loops.
Run: ``PYTHONPATH=$PWD python bench/warmstart_bench.py [--cegis-only]``.
"""

from __future__ import annotations

import dataclasses
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CASES = ["specs/paper/pre_opacity.hstl", "specs/paper/pre_opacity_visit.hstl", "specs/paper/anonymity3.hstl",
         "specs/paper/distinguishability.hstl"]


def _recording(inner, keep_start: bool, only_exact: bool = False):
    from hypercheck.solve.backends import SolverBackend

    class Recording(SolverBackend):
        name = inner.name

        def __init__(self):
            self.nodes = 0
            self.solve_cpu = 0.0
            self.solves = 0
            self.starts = 0  # starts handed to the solver
            # the solves of exact MILPs that came with a start (kept or dropped): (CPU s, nodes, solved)
            self.startable: list[tuple[float, int, bool]] = []

        def solve(self, problem, limits, *, hint=None):
            startable = hint is not None and hint.start_only and hint.start is not None
            # only_exact: drop only the starts of exact solves (CEGIS re-solves), keep the linearised steps'.
            if hint is not None and not keep_start and (hint.start_only or not only_exact):
                hint = dataclasses.replace(hint, start=None)
            if hint is not None and hint.start is not None:
                self.starts += 1
            c0 = time.process_time()
            res = inner.solve(problem, limits, hint=hint)
            self.solve_cpu += time.process_time() - c0
            self.nodes += res.nodes or 0
            self.solves += 1
            if startable:
                self.startable.append((time.process_time() - c0, res.nodes or 0, res.has_solution))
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


# CEGIS loops: the shipped specs with an alternation (few rounds), and integer systems whose loops
# run many (each counterexample rules out a candidate or a few).
CEGIS_SPECS = ["specs/paper/distinguishability.hstl", "specs/paper/distinguishability_reach.hstl",
               "specs/unicycle/leader_stays_ahead.hstl", "specs/examples/grid_walker.hstl"]
_JUMPY = """system jumpy
  state x in [-20, 20]
  input u in {-2, 0, 3}
  next x = x + u
  init x = 1
  output p = x
end
tolerance 0.5
"""
_PLANE = """system plane
  state x in [-10, 10], y in [-10, 10]
  input ux in {-1, 0, 1}, uy in {-1, 0, 1}
  next x = x + ux
  next y = y + uy - ux
  init x = 0, y = 0
  output p = (x, y)
end
tolerance 0.5
"""
_WALK = """system walk
  state x in [-10, 10]
  input u in {-1, 0, 1}
  next x = x + u
  init x = 0
  output p = x
end
tolerance 0.5
"""
CEGIS_TEXTS = {
    # every trace has a twin: one round per trace (3^4), each re-solve with one instance more
    "twin (jumpy, T=4)": _JUMPY + "horizon 4\nformula forall a. exists b. G[1, 4] (b.p == a.p)\n",
    "until (plane, T=3)": _PLANE + "horizon 3\nformula forall a. exists b. (a.p == b.p) U[1, 3] (b.y <= 2.0)\n",
    "iff (jumpy, T=4)": _JUMPY + "horizon 4\nformula exists a. forall b. F[1, 4] (!((a.x <= 0.5) <-> (a.p == b.p)))\n",
    "ahead (walk, T=5)": _WALK + "horizon 5\nformula exists a. forall b. F[1, 5] (a.x >= b.x + 0.5 | a.x <= -4.5)\n",
}


def _decide(spec, be):
    from hypercheck.core import QuantifierKind
    from hypercheck.solve import engine
    from hypercheck.solve.limits import Limits

    if spec.prefix[0].kind is QuantifierKind.EXISTS:
        out = engine.synthesise(spec, Limits.of(spec.options), be)
        return out.status.value, len(out.rounds)
    out = engine.model_check(spec, Limits.of(spec.options), be)
    return out.verdict.value, len(out.rounds)


def run_cegis(runs: int = 3) -> str:
    """Each CEGIS case with and without the re-solves' partial starts (interleaved runs)."""
    from hypercheck import api
    from hypercheck.solve import backends

    from hypercheck.solve import cegis

    cases = [(Path(p).stem, lambda p=p: api.load(ROOT / p)) for p in CEGIS_SPECS]
    cases += [(name, lambda t=t: api.loads(t)) for name, t in CEGIS_TEXTS.items()]
    # Counterexamples as points: the loops this section measures are the long ones (docstring).
    cegis._generalise = lambda cex, candidate: dict(cex)
    lines = ["| case | CEGIS rounds | starts | verdict | B&B nodes warm / cold | MILP CPU s warm / cold |"
             " re-solves with a start, solved: nodes, CPU s warm / cold | the same, no solution (a proof) |"
             " CPU s warm / cold (median) | ratio |", "|---|---|---|---|---|---|---|---|---|---|"]
    for name, load in cases:
        cpus: dict[bool, list[float]] = {True: [], False: []}
        last = {}
        for _ in range(runs):
            for keep in (True, False):
                spec = load()
                be = _recording(backends.get("highs"), keep, only_exact=True)
                c0 = time.process_time()
                verdict, rounds = _decide(spec, be)
                cpus[keep].append(time.process_time() - c0)
                last[keep] = (verdict, rounds, be)
        (vw, rw, bw), (vc, rc, bc) = last[True], last[False]
        assert vw == vc, f"{name}: the start changed the answer ({vw} against {vc})"
        w, c = statistics.median(cpus[True]), statistics.median(cpus[False])

        def part(be, solved):
            rows = [r for r in be.startable if r[2] == solved]
            return sum(r[1] for r in rows), sum(r[0] for r in rows)

        (nw, sw), (nc, sc) = part(bw, True), part(bc, True)
        (pw, qw), (pc, qc) = part(bw, False), part(bc, False)
        lines.append(f"| {name} | {rw} / {rc} | {bw.starts - bc.starts} | {vw} | {bw.nodes} / {bc.nodes} |"
                     f" {bw.solve_cpu:.2f} / {bc.solve_cpu:.2f} | {nw} / {nc}, {sw:.2f} / {sc:.2f} |"
                     f" {pw} / {pc}, {qw:.2f} / {qc:.2f} | {w:.2f} / {c:.2f} | {c / w:.2f}x |")
    return "\n".join(lines)


if __name__ == "__main__":
    import sys

    if "--cegis-only" not in sys.argv:
        print(run())
        print()
    print(run_cegis())
