"""Plans of a seed case study from N starts drawn fresh (issue 29: the linearisation that stalls below 0).

    python bench/stall_probe.py [SPEC] [-n 30] [--seed S] [--non-vacuous] [--time-limit 60]

Each start moves the spec's initial state (0.5, 6.5, pi/4) by a uniform draw in +-0.2
(positions) and +-0.1 (heading), from a seed drawn from the OS unless ``--seed`` replays
one; the seed is printed first.  Per start: the status, whether the plan shows the paper's
picture (pre-opacity: ``a`` enters A4, ``b`` never does and ends in A5; 3-anonymity: as in
``reliability_bench``), the CPU seconds of ``synth`` (``time.process_time``) and its MILP
solves.  A start without a plan is also checked for the task of ``a`` alone: only a start
from which that is proved infeasible does not count (one the linearisation merely fails to
plan counts as a failure: a linearisation proves nothing).  The summary gives successes / counted starts
with a 95% Wilson interval, and the median and largest CPU seconds.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from acceptance_bench import wilson  # noqa: E402
from reliability_bench import _at, anonymity_picture, pre_opacity_picture  # noqa: E402


def starts(seed: int, n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    base = np.array([0.5, 6.5, np.pi / 4])
    return [base + np.array([rng.uniform(-.2, .2), rng.uniform(-.2, .2), rng.uniform(-.1, .1)]) for _ in range(n)]


def task_alone(spec) -> str:
    """The status of the task of the first trace alone (its own conjuncts, the others absent)."""
    from hypercheck import core as C
    from hypercheck.solve.portfolio import solve_plan
    from hypercheck.solve.restrict import conjuncts
    from hypercheck.solve.verdict import plan_status

    own = [g for g in conjuncts(spec.body) if C.traces_used(g) == {0}]
    body = C.And(tuple(own)) if len(own) > 1 else own[0]
    zeros = np.zeros((spec.horizon + 1, len(spec.system.states)))
    out = solve_plan(spec, body=body, fixed={q: zeros for q in range(1, len(spec.prefix))}, use_objective=False)
    return str(plan_status(out))


def main(argv=None) -> int:
    from hypercheck import api
    from hypercheck.solve.verdict import SynthStatus

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("spec", nargs="?", default=str(HERE.parent / "specs/paper/pre_opacity_visit.hstl"))
    ap.add_argument("-n", type=int, default=30)
    ap.add_argument("--seed", type=int, default=None, help="replay a run (default: drawn from the OS)")
    ap.add_argument("--non-vacuous", action="store_true")
    ap.add_argument("--only", type=int, nargs="*", default=None, help="replay only these start indices of the draw")
    ap.add_argument("--time-limit", type=float, default=60.0, help="wall seconds per start (default 60)")
    args = ap.parse_args(argv)
    seed = args.seed if args.seed is not None else int.from_bytes(os.urandom(4), "little")
    import hypercheck
    print(f"seed {seed}  spec {args.spec}  n {args.n}  non_vacuous {args.non_vacuous}  ({hypercheck.__file__})",
          flush=True)
    spec0 = api.load(args.spec)
    picture = anonymity_picture if "anonymity" in Path(args.spec).name else pre_opacity_picture
    kw = {"non_vacuous": True} if args.non_vacuous else {}
    ok = counted = 0
    cpus = []
    for k, x0 in enumerate(starts(seed, args.n)):
        if args.only is not None and k not in args.only:
            continue
        spec = _at(spec0, x0)
        c0 = time.process_time()
        out = api.synth(spec, time_limit=args.time_limit, **kw)
        cpu = time.process_time() - c0
        plan = out.status is SynthStatus.PLAN
        shows = plan and picture(out)
        alone = "" if plan else task_alone(spec)
        counts = plan or alone != "infeasible"
        counted += counts
        ok += shows
        if counts:
            cpus.append(cpu)
        mark = "ok" if shows else ("PLAN, wrong picture" if plan else ("FAIL" if counts else "does not count"))
        print(f"{k:3d} ({x0[0]:.8f}, {x0[1]:.8f}, {x0[2]:.8f})  {mark:20s} cpu {cpu:6.2f}s  solves {len(out.solves):4d}"
              + ("" if plan else f"  [a alone: {alone}] {out.message[:90]}"), flush=True)
    lo, hi = wilson(ok, counted)
    med = statistics.median(cpus) if cpus else float("nan")
    ran = len(args.only) if args.only is not None else args.n
    print(f"seed {seed}: {ok}/{counted} with the picture (95% Wilson [{lo:.3f}, {hi:.3f}]), {ran - counted} not"
          f" counted; CPU median {med:.2f}s, max {max(cpus, default=float('nan')):.2f}s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
