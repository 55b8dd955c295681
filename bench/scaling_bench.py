"""The scaling table of issue 29: K-anonymity's CPU seconds against K and against the horizon.

    python bench/scaling_bench.py                            # K = 2..5, horizons x1, x1.5, x2; 5 fresh starts each
    python bench/scaling_bench.py --seed 123 --k 3 4 --stretch 1 2 --starts 3
    python bench/scaling_bench.py --out /tmp/scaling.md      # also write the section

The specs are `specs/paper/anonymity{K}.hstl` (K = 2..5 over K + 1 destinations; their
geometries are documented in each file and in docs/case-studies.md).  A stretched spec
multiplies the task's times and the horizon by the factor (a window ``[lo, hi]`` becomes
``[floor(lo s), ceil(hi s)]``, the horizon ``ceil(41 s)``) and the guard runs to the
horizon minus the prediction time DT = 4, which stays 4 steps: the observer predicts as far
as before, the robot has longer to do its task.  Everything else is the spec's own.

Starts are drawn fresh at every run from a printed seed (``--seed`` replays it), as in
``bench/acceptance_bench.py``: the spec's initial state plus offsets uniform in +-0.2
(positions) and +-0.1 (heading); cell ``(K, s)`` takes the first ``--starts`` offsets.  Each
start runs ``api.synth`` with ``time_limit`` in one worker process (warm), and a success is a
plan re-simulated and re-checked by the monitor with the paper's picture (the acceptance
bench's checks).  CPU seconds are ``time.process_time`` of the worker around the call, over
every start (failures included, at the time they took).
"""

from __future__ import annotations

import argparse
import math
import re
import secrets
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT))

import acceptance_bench as A  # noqa: E402  (the same starts, checks and interval)

DT = A.DT
BASE_HORIZON = 41


def stretched(text: str, s: float) -> str:
    """The spec text with the task's times and the horizon multiplied by ``s`` (DT unchanged)."""
    if s == 1:
        return text
    horizon = math.ceil(BASE_HORIZON * s)

    def window(m: re.Match) -> str:
        lo, hi = int(m.group(2)), int(m.group(3))
        return f"{m.group(1)}[{math.floor(lo * s)}, {math.ceil(hi * s)}]"

    out, n = re.subn(r"^horizon 41$", f"horizon {horizon}", text, flags=re.M)
    if n != 1:
        raise ValueError("no 'horizon 41' line")
    lines = out.splitlines()
    k = next(i for i, line in enumerate(lines) if line.startswith("define task(r)"))
    lines[k] = re.sub(r"([FG])\[(\d+), (\d+)\]", window, lines[k])
    out = "\n".join(lines) + "\n"
    out, n = re.subn(r"G\[0, 37\] \(F\[DT, DT\]", f"G[0, {horizon - DT}] (F[DT, DT]", out)
    if n != 1:
        raise ValueError("no guard G[0, 37]")
    return out


def _run(text: str, label: str, x0: tuple, time_limit: float) -> dict:
    from hypercheck import api

    spec = A._at(api.loads(text, path=label), np.array(x0))
    c0, w0 = time.process_time(), time.perf_counter()
    try:
        out = api.synth(spec, time_limit=time_limit)
    except Exception as exc:  # noqa: BLE001 - reported, never hidden
        return {"cpu": time.process_time() - c0, "wall": time.perf_counter() - w0, "ok": False,
                "why": f"{type(exc).__name__}: {exc}"}
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    if out.status != "plan":
        return {"cpu": cpu, "wall": wall, "ok": False, "why": f"{out.status.value}: {' '.join(out.message.split())[:160]}"}
    ok, why = A._checked(spec, out)
    if ok:
        ok, why = A.anonymity_picture(spec, out)
        why = "" if ok else "picture: " + why
    return {"cpu": cpu, "wall": wall, "ok": ok, "why": why}


def run(quick: bool = False, seed: int | None = None, ks=(2, 3, 4, 5), stretches=(1.0, 1.5, 2.0),
        starts: int | None = None, time_limit: float = 60.0, log=None) -> str:
    """The section of docs/performance.md (``quick``: K = 2 and 3 at x1 and x2, 2 starts each)."""
    from hypercheck import api

    if quick:
        ks, stretches = (2, 3), (1.0, 2.0)
    starts = starts if starts is not None else (2 if quick else 5)
    seed = secrets.randbelow(2 ** 32) if seed is None else seed
    log = log or (lambda s: print(s, file=sys.stderr, flush=True))
    log(f"scaling bench: seed {seed} (replay with --seed {seed})")
    offs = A.offsets(seed, starts)
    rows = []
    t_run = time.perf_counter()
    with ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn")) as pool:
        for k in ks:
            path = ROOT / "specs" / "paper" / f"anonymity{k}.hstl"
            base = path.read_text()
            x00 = np.array(api.load(path).system.init.lo)
            for s in stretches:
                text = stretched(base, s)
                label = f"specs/paper/anonymity{k}.hstl x{s:g}"
                res = []
                for j in range(starts):
                    x0 = tuple(map(float, x00 + offs[j]))
                    r = pool.submit(_run, text, label, x0, time_limit).result()
                    log(f"  K={k} x{s:g} start {j} ({x0[0]:.4f}, {x0[1]:.4f}, {x0[2]:.4f}): "
                        f"{'ok' if r['ok'] else 'FAIL ' + r['why']} cpu {r['cpu']:.2f} wall {r['wall']:.2f}")
                    res.append(r)
                rows.append((k, s, math.ceil(BASE_HORIZON * s), res))
    total = time.perf_counter() - t_run
    lines = ["## Scaling: K-anonymity against K and the horizon", "",
             f"Seed **{seed}**, drawn at random for this run (replay: `python bench/scaling_bench.py --seed {seed}"
             f" --starts {starts} --time-limit {time_limit:g}`); {starts} fresh starts per cell"
             " (the acceptance bench's offsets: cell `k` takes offset `k`), each `synth` with"
             f" `time_limit={time_limit:g}`; a success is a validated plan with the paper's picture. The specs are"
             " `specs/paper/anonymity{K}.hstl` over K + 1 destinations; a horizon x1.5 or x2 multiplies the"
             " task's times and the horizon (the prediction time DT stays 4 steps; `bench/scaling_bench.py` says how)."
             " CPU seconds of the worker process over every start (failures at the time they took); 95% intervals"
             f" are Wilson's. The whole run took {total / 60:.1f} min of wall time.", "",
             "| K | destinations | horizon | successes | 95% CI | CPU s median | CPU s min | CPU s max | wall s median |",
             "|---|---|---|---|---|---|---|---|---|"]
    for k, s, h, res in rows:
        n, ok = len(res), sum(r["ok"] for r in res)
        lo, hi = A.wilson(ok, n)
        cpu = [r["cpu"] for r in res]
        wall = [r["wall"] for r in res]
        lines.append(f"| {k} | {k + 1} | {h} (x{s:g}) | {ok}/{n} | {lo:.2f}-{hi:.2f} | {statistics.median(cpu):.2f} |"
                     f" {min(cpu):.2f} | {max(cpu):.2f} | {statistics.median(wall):.2f} |")
    fails = [f"- K={k} x{s:g} start {j}: {r['why']} after {r['cpu']:.1f} CPU s"
             for k, s, _, res in rows for j, r in enumerate(res) if not r["ok"]]
    if fails:
        lines += ["", "Failures:", ""] + fails
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=None, help="replay the run of this seed (default: drawn at random)")
    ap.add_argument("--k", type=int, nargs="+", default=[2, 3, 4, 5], choices=[2, 3, 4, 5])
    ap.add_argument("--stretch", type=float, nargs="+", default=[1.0, 1.5, 2.0])
    ap.add_argument("--starts", type=int, default=5)
    ap.add_argument("--time-limit", type=float, default=60.0, help="seconds of each synth (default 60)")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    text = run(seed=args.seed, ks=args.k, stretches=args.stretch, starts=args.starts, time_limit=args.time_limit)
    print(text)
    if args.out is not None:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
