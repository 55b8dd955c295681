"""Falsification of black-box Python simulators: hypercheck's `falsify` against PSY-TaLiRo.

Three simulators in bench/falsification_models/ (numpy, batched over traces): a damped pendulum
with a bounded torque (nonlinear), a bang-bang thermostat (a switching controller) and a
simplified automatic transmission after ARCH-COMP's AT benchmark (throttle and brake signals that
must be shaped over time). Each has several requirements, written once for hypercheck (a
`forall a.` formula over the .hstl black-box system) and once for PSY-TaLiRo (RTAMT's discrete-time
STL, which PSY-TaLiRo ships as `staliro.specifications.rtamt`), over the same signals.

Both tools search the same input space: every input signal is piecewise constant on K equal
segments of the horizon (hypercheck `control_points=K, interpolation="constant"`; PSY-TaLiRo a
`SignalInput` of K control points with `signals.piecewise_constant`, sampled by a `Blackbox` model
once per sample), and the initial states range over the same boxes. Both get the same budget of
simulations per run and stop at the first trace of negative robustness. A simulation is one trace
rolled out; the simulators count them themselves (bench/falsification_models/__init__.py), so the
two tools' figures are counted in the same place. PSY-TaLiRo runs its own simulated annealing
(`DualAnnealing(min_cost=0)`, what its examples use) and its uniform random search as a floor.
"""

from __future__ import annotations

import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from falsification_models import SIMULATIONS  # noqa: E402
from falsification_models import pendulum, thermostat, transmission  # noqa: E402

MODELS_DIR = HERE / "falsification_models"


@dataclass(frozen=True)
class Model:
    name: str
    hstl: str                                     # file in bench/falsification_models/
    simulate: object                              # the batched simulator
    states: tuple[str, ...]
    horizon: int
    inputs: tuple[tuple[str, float, float], ...]  # (name, lo, hi)
    init: tuple[tuple[str, float, float], ...]    # (state, lo, hi); lo == hi: a fixed value
    control_points: int


@dataclass(frozen=True)
class Requirement:
    name: str
    model: Model
    hypercheck: str   # the body of `formula forall a. ...`
    rtamt: str        # the same requirement in RTAMT's discrete-time STL (bounds in samples)
    source: str       # where it comes from


PENDULUM = Model("pendulum", "pendulum.hstl", pendulum.simulate, ("th", "om"), 100,
                 (("tau", -1.0, 1.0),), (("th", -0.1, 0.1), ("om", -0.1, 0.1)), 10)
THERMOSTAT = Model("thermostat", "thermostat.hstl", thermostat.simulate, ("T", "h"), 120,
                   (("To", -10.0, 15.0), ("q", 0.0, 0.5)), (("T", 19.0, 21.0), ("h", 0.0, 0.0)), 6)
TRANSMISSION = Model("transmission", "transmission.hstl", transmission.simulate, ("speed", "rpm", "gear"), 150,
                     (("throttle", 0.0, 100.0), ("brake", 0.0, 325.0)),
                     (("speed", 0.0, 0.0), ("rpm", 1000.0, 1000.0), ("gear", 1.0, 1.0)), 5)

REQUIREMENTS = [
    Requirement("PEN1 swing stays within 0.6 rad", PENDULUM,
                "G[0, 100] (a.th <= 0.6 & a.th >= -0.6)",
                "always[0,100]((th <= 0.6) and (th >= -0.6))", "resonant pumping"),
    Requirement("PEN2 angular speed stays within 1.6 rad/s", PENDULUM,
                "G[0, 100] (a.om <= 1.6 & a.om >= -1.6)",
                "always[0,100]((om <= 1.6) and (om >= -1.6))", "resonant pumping"),
    Requirement("PEN3 no swing right past 0.35 then left past -0.35 within 2 s", PENDULUM,
                "G[0, 60] (a.th >= 0.35 -> G[0, 40] (a.th >= -0.35))",
                "always[0,60]((th >= 0.35) implies (always[0,40](th >= -0.35)))", "timed response"),
    Requirement("TH1 room stays at 16.5 C or above", THERMOSTAT,
                "G[0, 120] (a.T >= 16.5)",
                "always[0,120](T >= 16.5)", "undershoot of the hysteresis"),
    Requirement("TH2 room stays at 24.2 C or below", THERMOSTAT,
                "G[0, 120] (a.T <= 24.2)",
                "always[0,120](T <= 24.2)", "overshoot of the hysteresis"),
    Requirement("TH3 below 17.5 C, back to 19 C within 8 min", THERMOSTAT,
                "G[0, 112] (a.T <= 17.5 -> F[0, 8] (a.T >= 19))",
                "always[0,112]((T <= 17.5) implies (eventually[0,8](T >= 19)))", "recovery"),
    Requirement("AT1 G[0,20 s] speed < 110 mph", TRANSMISSION,
                "G[0, 100] (a.speed < 110)",
                "always[0,100](speed < 110)", "ARCH-COMP AT1 (G[0,20] speed < 120), threshold adapted"),
    Requirement("AT2 G[0,10 s] rpm < 4650", TRANSMISSION,
                "G[0, 50] (a.rpm < 4650)",
                "always[0,50](rpm < 4650)", "ARCH-COMP AT2 (G[0,10] rpm < 4750), threshold adapted"),
    Requirement("AT51 after a shift into 1st, stay in 1st for 2.4 s", TRANSMISSION,
                "G[0, 137] ((a.gear >= 1.5 & F[1, 1] (a.gear <= 1.5)) -> G[1, 12] (a.gear <= 1.5))",
                "always[0,137](((gear >= 1.5) and (next(gear <= 1.5))) implies (always[1,12](gear <= 1.5)))",
                "ARCH-COMP AT51 (dwell 2.5 s in gear 1)"),
    Requirement("AT6a rpm < 3000 throughout -> speed < 24 mph for 4 s", TRANSMISSION,
                "G[0, 150] (a.rpm < 3000) -> G[0, 20] (a.speed < 24)",
                "(always[0,150](rpm < 3000)) implies (always[0,20](speed < 24))",
                "ARCH-COMP AT6a ((G[0,30] rpm < 3000) -> G[0,4] speed < 35), thresholds adapted"),
]

SEEDS = range(20)
BUDGET = 500


@dataclass(frozen=True)
class RunResult:
    falsified: bool
    simulations: int   # counted inside the simulator
    robustness: float
    wall: float
    cpu: float


def _timed(fn):
    SIMULATIONS["count"] = 0
    w0, c0 = time.perf_counter(), time.process_time()
    falsified, rob = fn()
    return RunResult(falsified, SIMULATIONS["count"], rob, time.perf_counter() - w0, time.process_time() - c0)


# --- PSY-TaLiRo -------------------------------------------------------------------------------

def _psy_run(req: Requirement, seed: int, budget: int, optimizer: str) -> RunResult:
    from staliro import SignalInput, TestOptions, Trace, blackbox, signals, staliro
    from staliro.optimizers import DualAnnealing, UniformRandom
    from staliro.specifications import rtamt

    m = req.model
    free = [(s, lo, hi) for s, lo, hi in m.init if hi > lo]
    fixed = {s: lo for s, lo, hi in m.init if hi == lo}
    options = TestOptions(
        tspan=(0, m.horizon),
        static_inputs={s: (lo, hi) for s, lo, hi in free},
        signals={name: SignalInput(control_points=[(lo, hi)] * m.control_points, factory=signals.piecewise_constant)
                 for name, lo, hi in m.inputs},
        iterations=budget,
        runs=1,
        seed=seed + 1,   # PSY-TaLiRo wants a positive seed
    )

    @blackbox(step_size=1.0)
    def model(inputs):
        x0 = np.array([[inputs.static[s] if s in inputs.static else fixed[s] for s in m.states]])
        times = sorted(inputs.times)[: m.horizon]   # u[t] holds over [t, t+1): the samples 0..N-1
        u = np.array([[[inputs.times[t][name] for name, _, _ in m.inputs] for t in times]])
        traj = m.simulate(x0, u)[0]
        return Trace(times=list(range(m.horizon + 1)), states=traj.tolist())

    spec = rtamt.parse_discrete(req.rtamt, {s: i for i, s in enumerate(m.states)})
    opt = DualAnnealing(min_cost=0.0) if optimizer == "dual_annealing" else UniformRandom(min_cost=0.0)

    def go():
        (run,) = staliro(model, spec, opt, options)
        best = min(e.cost for e in run.evaluations)
        return best < 0, best

    return _timed(go)


# --- hypercheck -------------------------------------------------------------------------------

def _hypercheck_spec(req: Requirement):
    from hypercheck import api

    path = MODELS_DIR / req.model.hstl
    text = path.read_text() + f"formula forall a. {req.hypercheck}\n"
    # bench/ is searched first for the simulator's module, the one this script imported (one counter).
    return api.loads(text, str(path), allow_python=True, folder=HERE)


def _hypercheck_run(spec, req: Requirement, seed: int, budget: int) -> RunResult:
    from hypercheck import api

    def go():
        out = api.falsify(spec, budget=budget, seed=seed, optimizer="de",
                          control_points=req.model.control_points, interpolation="constant")
        if out.falsified:
            # The other tool's monitor must agree that the counterexample violates the requirement.
            rho = _rtamt_robustness(req, out.traces[0])
            if not rho < 0:
                raise AssertionError(f"{req.name}: RTAMT gives {rho} on hypercheck's counterexample (seed {seed})")
        return out.falsified, out.robustness

    return _timed(go)


def _rtamt_robustness(req: Requirement, trace: np.ndarray) -> float:
    from staliro import Trace
    from staliro.specifications import rtamt

    spec = rtamt.parse_discrete(req.rtamt, {s: i for i, s in enumerate(req.model.states)})
    return spec.evaluate(Trace(times=list(range(req.model.horizon + 1)), states=np.asarray(trace).tolist())).value


def hypercheck_available() -> bool:
    try:
        from hypercheck import api
    except ImportError:
        return False
    return hasattr(api, "falsify")


# --- the table --------------------------------------------------------------------------------

def _summary(results: list[RunResult]) -> tuple[str, str, str, str]:
    hits = [r for r in results if r.falsified]
    rate = f"{len(hits)}/{len(results)}"
    if not hits:
        return rate, "-", "-", "-"
    sims = statistics.median(r.simulations for r in hits)
    wall = statistics.median(r.wall for r in hits)
    cpu = statistics.median(r.cpu for r in hits)
    return rate, f"{sims:g}", f"{wall:.3f}", f"{cpu:.3f}"


def run(quick: bool = False, random_floor: bool = True) -> str:
    seeds = list(SEEDS)[:2] if quick else list(SEEDS)
    budget = 200 if quick else BUDGET
    with_hc = hypercheck_available()
    rows = []
    for req in REQUIREMENTS:
        print(f"  {req.name}", file=sys.stderr, flush=True)
        cells = []
        if with_hc:
            spec = _hypercheck_spec(req)
            cells.append(_summary([_hypercheck_run(spec, req, s, budget) for s in seeds]))
        cells.append(_summary([_psy_run(req, s, budget, "dual_annealing") for s in seeds]))
        if random_floor:
            cells.append(_summary([_psy_run(req, s, budget, "random") for s in seeds]))
        rows.append(f"| {req.name} | " + " | ".join(" | ".join(c) for c in cells) + " |")
    tools = (["hypercheck DE"] if with_hc else []) + ["PSY-TaLiRo SA"] + (["PSY-TaLiRo random"] if random_floor else [])
    head = "| requirement | " + " | ".join(f"{t} rate | sims | wall s | CPU s" for t in tools) + " |"
    return "\n".join([
        "## Falsification vs PSY-TaLiRo",
        "",
        f"Black-box Python simulators (bench/falsification_models/), {len(seeds)} seeds per tool and requirement,"
        f" a budget of {budget} simulations per run, inputs piecewise constant on the same K segments for both"
        " tools. Rate: runs that found a trace of negative robustness. Sims, wall and CPU seconds: medians over"
        " the falsifying runs; a simulation is one trace rolled out, counted inside the simulator (for hypercheck"
        " every simulation it ran: the rest of the last population and the counterexample's re-simulation too)."
        " Every hypercheck counterexample is re-checked by PSY-TaLiRo's RTAMT monitor. Time per simulation differs"
        " by design: hypercheck hands each population to the batched simulator in one call and monitors it"
        " vectorised; PSY-TaLiRo simulates one trace per call and parses the RTAMT formula at every evaluation.",
        "",
        head,
        "|---|" + "---|" * (4 * len(tools)),
        *rows,
    ])


if __name__ == "__main__":
    print(run("--quick" in sys.argv, random_floor="--no-random" not in sys.argv))
