"""The cost of robustness (issue 35): robust plans against the nominal plan as the disturbance bound grows.

    python bench/robust_bench.py [--quick] [--seed N]

stlpy's reach-avoid on the double integrator (specs/examples/robust_reach_avoid.hstl) with a
bounded disturbance +-b on each velocity update. For each b: the nominal plan (the same spec
without disturbances) and the robust plan, each with and without the objective
``minimize effort(a, 1)``: CPU and wall seconds (medians over the runs, the nominal plan
measured in the same run), the plan's cost, and how often each plan breaks the body or a state
bound under M disturbance sequences drawn uniformly from the bounds (fresh draws from the seed
printed, the same draws for both plans; a Clopper-Pearson 95% interval on the rate).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from scipy.stats import beta

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from hypercheck import api  # noqa: E402
from hypercheck.semantics.monitor import satisfaction  # noqa: E402
from hypercheck.semantics.simulate import simulate  # noqa: E402
from hypercheck.semantics.traces import outside_state_bounds  # noqa: E402

SPEC = ROOT / "specs" / "examples" / "robust_reach_avoid.hstl"
BOUNDS = (0.0025, 0.005, 0.01, 0.02, 0.03, 0.04)
TIME_LIMIT = 120.0  # seconds per synth run: a robust plan not found by then is reported unknown
DECL = "  disturbance wx in [-0.01, 0.01], wy in [-0.01, 0.01]\n"


def _text(b: float | None, objective: bool) -> str:
    """The spec with disturbances of +-b (None: without disturbances, the nominal spec)."""
    text = SPEC.read_text().replace("expect sat\n", "")
    if b is None:
        text = text.replace(DECL, "").replace(" + wx", "").replace(" + wy", "")
    else:
        text = text.replace(DECL, f"  disturbance wx in [{-b}, {b}], wy in [{-b}, {b}]\n")
    return text + ("minimize effort(a, 1)\n" if objective else "")


def _timed(text: str, runs: int):
    walls, cpus, out = [], [], None
    for _ in range(runs):
        w0, c0 = time.perf_counter(), time.process_time()
        out = api.synth(api.loads(text, str(SPEC)), time_limit=TIME_LIMIT)
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    return out, statistics.median(walls), statistics.median(cpus)


def _violations(spec, controls: np.ndarray, W: np.ndarray) -> int:
    """Runs of ``controls (N, 2)`` under the disturbance sequences ``W (M, N, 2)`` that break the body or a bound."""
    u = np.zeros((len(W), spec.horizon, len(spec.system.inputs)))
    u[:, :, list(spec.system.controls)] = controls
    u[:, :, list(spec.system.disturbances)] = W
    tr = simulate(spec.system, np.array(spec.system.init.lo), u)
    ok = satisfaction(spec.body, [tr])[:, 0] & ~outside_state_bounds(spec.system, tr).any(axis=(1, 2))
    return int((~ok).sum())


def _rate(k: int, m: int) -> str:
    """``k/m (lo-hi%)``: the Clopper-Pearson 95% interval of a rate."""
    lo = 0.0 if k == 0 else beta.ppf(0.025, k, m - k + 1)
    hi = 1.0 if k == m else beta.ppf(0.975, k + 1, m - k)
    return f"{k}/{m} ({100 * lo:.2f}-{100 * hi:.2f}%)"


def run(quick: bool = False, seed: int | None = None) -> str:
    runs = 1 if quick else 3
    draws = 1000 if quick else 10_000
    seed = int(np.random.SeedSequence().entropy % 2**32) if seed is None else seed
    rng = np.random.default_rng(seed)
    _timed(_text(None, False), 1)  # warm-up: the first synth of a process pays for imports and caches
    rows = []
    for objective in (False, True):
        nominal, n_wall, n_cpu = _timed(_text(None, objective), runs)
        n_ctrl = nominal.inputs[0]
        for b in BOUNDS:
            spec = api.loads(_text(b, objective), str(SPEC))
            robust, r_wall, r_cpu = _timed(_text(b, objective), runs)
            W = rng.uniform(-b, b, size=(draws, spec.horizon, 2))
            k_nom = _violations(spec, n_ctrl, W)
            plan = robust.status == "plan"
            k_rob = _violations(spec, robust.inputs[0][:, list(spec.system.controls)], W) if plan else None
            cost = (lambda o: "-" if o.objective is None else f"{o.objective:.3f}")
            rows.append(
                f"| {'effort(a, 1)' if objective else 'none'} | {b:g} | {n_cpu:.2f} / {n_wall:.2f} | {cost(nominal)}"
                f" | {_rate(k_nom, draws)} | {robust.status} ({robust.how}) | {r_cpu:.2f} / {r_wall:.2f}"
                f" | {r_cpu / n_cpu:.1f}x | {cost(robust)} | "
                f"{robust.disturbed.scenarios if robust.disturbed and robust.disturbed.scenarios else '-'} | "
                f"{_rate(k_rob, draws) if k_rob is not None else '-'} |")
    return "\n".join([
        "## Robust plans: the cost of robustness (issue 35)",
        "",
        f"`{SPEC.relative_to(ROOT)}` (stlpy's reach-avoid on the double integrator) with a disturbance of +-b on"
        " each velocity update. Nominal: the same spec without disturbances (measured in the same run); robust:"
        " a plan for every disturbance sequence (each run limited to"
        f" {TIME_LIMIT:g} s). CPU / wall seconds are medians over"
        f" {runs} run(s). Violations: runs of the plan's inputs that break the body or a state bound under"
        f" {draws} disturbance sequences drawn uniformly from the bounds (seed {seed}; the same draws for both"
        " plans), with a Clopper-Pearson 95% interval. Scenarios: the disturbance sequences the robust plan was"
        " last re-solved against (the nominal one included).",
        "",
        "| objective | b | nominal CPU / wall s | nominal cost | nominal violations | robust | robust CPU / wall s"
        " | CPU ratio | robust cost | scenarios | robust violations |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
        *rows,
    ]) + "\n\n" + _pre_opacity(runs, draws, rng, seed)


PRE_NOMINAL = ROOT / "specs" / "paper" / "pre_opacity.hstl"
PRE_ROBUST = ROOT / "specs" / "examples" / "robust_pre_opacity.hstl"


def _shared_violations(spec, out, W: np.ndarray) -> int:
    """Runs of the plan and its companion, both drifting by ``W`` (M, N, 2), that break the body or a bound."""
    sysm = spec.system
    signals, bad = [], np.zeros(len(W), dtype=bool)
    for i in range(2):
        u = np.repeat(out.inputs[i][None, :, list(sysm.controls)], len(W), axis=0)
        full = np.zeros((len(W), spec.horizon, len(sysm.inputs)))
        full[:, :, list(sysm.controls)] = u
        full[:, :, list(sysm.disturbances)] = W
        tr = simulate(sysm, out.traces[i][0], full)
        bad |= outside_state_bounds(sysm, tr).any(axis=(1, 2))
        signals.append(tr)
    return int((bad | ~satisfaction(spec.body, signals)[:, 0]).sum())


def _pre_opacity(runs: int, draws: int, rng, seed: int) -> str:
    """The paper's pre-opacity on the unicycle: the nominal plan against the robust one under +-0.01 drift."""
    robust_spec = api.load(PRE_ROBUST)
    rows = []
    outs = {}
    for name, path, kw in (("nominal", PRE_NOMINAL, {"non_vacuous": True}), ("robust", PRE_ROBUST, {})):
        walls, cpus = [], []
        for _ in range(runs):
            w0, c0 = time.perf_counter(), time.process_time()
            outs[name] = api.synth(api.load(path), time_limit=TIME_LIMIT, **kw)
            walls.append(time.perf_counter() - w0)
            cpus.append(time.process_time() - c0)
        outs[name + "_t"] = (statistics.median(cpus), statistics.median(walls))
    W = np.concatenate([rng.uniform(-0.01, 0.01, size=(draws // 2, robust_spec.horizon, 2)),
                        rng.choice([-0.01, 0.01], size=(draws - draws // 2, robust_spec.horizon, 2))])
    for name in ("nominal", "robust"):
        o = outs[name]
        cpu, wall = outs[name + "_t"]
        k = _shared_violations(robust_spec, o, W) if o.status == "plan" else None
        rows.append(f"| {name} | {o.status} ({o.how}) | {cpu:.2f} / {wall:.2f} | "
                    f"{'-' if o.objective is None else f'{o.objective:.3f}'} | "
                    f"{_rate(k, draws) if k is not None else '-'} |")
    return "\n".join([
        "## Robust plans with a companion: pre-opacity under drift (issue 35)",
        "",
        f"The seed paper's pre-opacity on the unicycle, non-vacuous (`{PRE_NOMINAL.relative_to(ROOT)}`"
        " with `--non-vacuous`), against the same spec with a drift of +-0.01 per step on px and py"
        f" (`{PRE_ROBUST.relative_to(ROOT)}`, proved by shared drift). CPU / wall seconds: medians over"
        f" {runs} run(s), both measured in the same run. Violations: of {draws} drift sequences (half uniform,"
        f" half at the bounds at every step; seed {seed}, the same for both plans), those under which the plan"
        " and its companion, the companion taking the plan's drift, break the formula or a state bound, with a"
        " Clopper-Pearson 95% interval. For the nominal plan that is an upper bound on its true violation rate"
        " (another companion might explain some of those runs); for the robust one the proof says 0.",
        "",
        "| plan | answer | CPU / wall s | cost | violations with the companion drifting alike |",
        "|---|---|---|---|---|",
        *rows,
    ])


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seed", type=int, default=None)
    a = ap.parse_args()
    print(run(a.quick, a.seed))
