"""SolvePlan: exact agreement with brute force on integer systems, known optima, sizes, nonlinear plans."""

from __future__ import annotations

import dataclasses
import itertools
import random
from pathlib import Path

import numpy as np
import pytest

from hypercheck import api
from hypercheck.core import depth
from hypercheck.solve.encode import encode
from hypercheck.solve.limits import Limits
from hypercheck.solve.problem import Decision, Instance, Problem
from hypercheck.solve.verdict import Truth
from systems import SYSTEMS, FormulaGen, all_traces, double_integrator, system_of
from hypercheck.semantics.monitor import evaluate_trace_set
from hypercheck.solve.portfolio import solve_plan
from hypercheck.semantics.simulate import simulate
import lanes

ROOT = Path(__file__).resolve().parent.parent

# ---------------------------------------------------------------------------- brute force


def _cases():
    rng = random.Random(20261213)
    cases = []
    for i in range(160):
        name = rng.choice(list(SYSTEMS))
        text, states, dim = SYSTEMS[name]
        n_traces = 1 if dim == 2 else rng.choice([1, 1, 2])
        horizon = {1: rng.choice([3, 4, 5]), 2: 3}[dim] if n_traces == 1 else rng.choice([3, 4])
        traces = ["a", "b"][:n_traces]
        gen = FormulaGen(rng, traces, states, dim, horizon)
        body = gen.formula(horizon, rng.randint(1, 6))
        prefix = " ".join(f"exists {t}." for t in traces)
        spec = (text + f"horizon {horizon}\ntolerance 0.5\nformula {prefix} {body}\nmaximize robustness\n")
        cases.append(pytest.param(spec, id=f"{i}-{name}-{n_traces}"))
    return cases


@pytest.mark.family
@pytest.mark.parametrize("text", lanes.family(_cases(), "test_exists_only_agrees_with_brute_force"))
def test_exists_only_agrees_with_brute_force(text, solver):
    spec = api.loads(text)
    assert depth(spec.body) <= spec.horizon
    traces = all_traces(spec)
    truth = evaluate_trace_set(spec.prefix, spec.body, traces)
    out = solve_plan(spec, limits=Limits.of(spec.options, solver=solver))
    best = truth.robustness
    if best > 1e-9:
        assert out.truth is Truth.SAT, (out.message, best)
        # maximize robustness: the MILP optimum is the true optimum over all traces.
        assert out.judged.robustness == pytest.approx(best, abs=1e-6)
        assert out.judged.satisfied
    elif best < -1e-9:
        assert out.truth is Truth.UNSAT and out.exact, (out.message, best)
    else:
        # Robustness 0 at best: integer states and dyadic constants, so the Boolean semantics
        # decides it exactly (the plan satisfies it, or none does).
        assert out.truth is (Truth.SAT if truth.satisfied else Truth.UNSAT), (out.message, truth.satisfied)
        assert out.exact
        if out.truth is Truth.SAT:
            assert out.judged.satisfied
    if out.truth is Truth.SAT:
        cand = out.judged
        # The plan's inputs are in the input domain, and its traces are real rollouts.
        sysm = spec.system
        for k, u in enumerate(sysm.inputs):
            allowed = u.values if u.domain == "set" else range(int(u.lo), int(u.hi) + 1)
            assert set(cand.inputs[:, :, k].ravel()) <= set(float(v) for v in allowed)
        assert np.array_equal(cand.states, simulate(sysm, cand.x0, cand.inputs))


# ---------------------------------------------------------------------------- double integrator

REGIONS = """
region G = box(pos: [7, 8] x [8, 9])
region O = box(pos: [3, 5] x [4, 6])
region T1 = box(pos: [1, 2] x [6, 7])
region T2 = box(pos: [7, 8] x [4.5, 5.5])
"""


def di(formula: str, T: int = 10, x0=(1, 2), extra: str = "maximize robustness") -> api.C.Spec:
    return api.loads(double_integrator(x0) + f"horizon {T}\n" + REGIONS + f"formula exists a. {formula}\n{extra}\n")


def _on(solver: str) -> Limits:
    return Limits.of(api.C.Options(), solver=solver)


def test_reach_avoid_matches_the_known_optimum(solver):
    # stlpy's ReachAvoid (T=10) has optimal robustness 0.5 (see shared/peers/stlpy-benchmarks.md).
    out = solve_plan(di("G[0, 10] (a.pos not in O) & F[0, 10] (a.pos in G)"), limits=_on(solver))
    assert out.truth is Truth.SAT and out.judged.robustness == pytest.approx(0.5, abs=1e-6)
    # The solver's margin is the true robustness of its plan (linear dynamics: exact).
    assert -out.solves[0].value == pytest.approx(out.judged.robustness, abs=1e-6)


def test_either_or_task(solver):
    f = ("F[0, 15] (G[0, 5] (a.pos in T1) | G[0, 5] (a.pos in T2)) & G[0, 20] (a.pos not in O) & "
         "F[0, 20] (a.pos in G)")
    out = solve_plan(di(f, T=20, x0=(2, 2)), limits=_on(solver))
    # stlpy's EitherOr (T=20) optimum is 0.5 too.
    assert out.truth is Truth.SAT and out.judged.robustness == pytest.approx(0.5, abs=1e-6)


@pytest.mark.slow
def test_multi_target_task(solver):
    f = "(F[0, 25] (a.pos in T1)) & (F[0, 25] (a.pos in T2)) & (F[0, 25] (a.pos in G)) & G[0, 25] (a.pos not in O)"
    out = solve_plan(di(f, T=25, x0=(5, 2)), limits=_on(solver))
    assert out.truth is Truth.SAT and out.judged.robustness > 0 and out.judged.satisfied
    tr = out.judged.states[0]
    for lo, hi in (((1, 6), (2, 7)), ((7, 4.5), (8, 5.5)), ((7, 8), (8, 9))):
        assert (((tr[:, :2] >= lo) & (tr[:, :2] <= hi)).all(axis=1)).any()


def test_unreachable_goal_is_proved_infeasible(solver):
    # From (1, 2) at rest with |a| <= 0.5, four steps cover at most 0.5+1+1+1 = 3 (velocity capped at 1).
    out = solve_plan(di("F[0, 4] (a.pos in G)", T=4), limits=_on(solver))
    assert out.truth is Truth.UNSAT and out.exact
    # The claim is about all plans: check it against a coarse sweep of bang-bang plans.
    spec = di("F[0, 4] (a.pos in G)", T=4)
    corners = np.array(list(itertools.product([-0.5, 0.5], repeat=8))).reshape(-1, 4, 2)
    traces = simulate(spec.system, np.array(spec.system.init.lo), corners)
    assert not ((traces[:, :, 0] >= 7) & (traces[:, :, 1] >= 8)).any()


def test_cost_objective_keeps_the_plan_valid_and_shortens_it(solver):
    f = "G[0, 10] (a.pos not in O) & F[0, 10] (a.pos in G)"
    robust = solve_plan(di(f), limits=_on(solver))
    short = solve_plan(di(f, extra="minimize pathlength(a.pos) - 0.01 * robustness"), limits=_on(solver))
    assert short.truth is Truth.SAT and short.judged.satisfied and short.judged.robustness > 0
    length = lambda c: np.abs(np.diff(c.states[0][:, :2], axis=0)).sum()  # noqa: E731
    assert length(short.judged) <= length(robust.judged) + 1e-6
    assert short.judged.cost == pytest.approx(length(short.judged) - 0.01 * short.judged.robustness)


def test_initial_set_gives_each_trace_its_own_start():
    text = """
system cart
  state p in [0, 10], v in [-2, 2]
  input a in [-1, 1]
  next p = p + v
  next v = v + a
  init p in [0, 4], v = 0
end
horizon 3
formula exists x. exists y. G[0, 3] (x.p - y.p >= 3)
maximize robustness
"""
    out = solve_plan(api.loads(text))
    assert out.truth is Truth.SAT
    x0 = out.judged.x0
    assert 0 <= x0[1, 0] and x0[0, 0] <= 4 and x0[0, 0] - x0[1, 0] >= 3


# ---------------------------------------------------------------------------- encoding size


def _binaries(spec) -> int:
    n = len(spec.prefix)
    enc = encode(Problem(spec, spec.body, n, (Instance(tuple(Decision(q) for q in range(n))),)))
    return enc.milp.n_binary


def test_encoding_size_is_pinned():
    # F[0,10] over a box: 11 alternatives -> 10 binaries (the last indicator is continuous),
    # one indicator per box, not one per face.
    assert _binaries(di("F[0, 10] (a.pos in G)")) == 10
    # Avoiding a box at 11 steps: 4 faces -> 3 binaries per step.
    assert _binaries(di("G[0, 10] (a.pos not in O)")) == 33
    # A conjunction or G at the top level costs nothing; a single-step F neither.
    assert _binaries(di("G[0, 10] (a.pos in box(pos: [0, 10] x [0, 10])) & F[3, 3] (a.pos in G)")) == 0
    # A box in a disjunction: one binary for the two alternatives.
    assert _binaries(di("F[5, 5] (a.pos in G | a.pos in T2)")) == 1
    # Shared subformula: G[0,2] F[0,3] p requests p at times 0..5 under several indicators,
    # encoded once per time (plus 3 binaries per F window of 4).
    assert _binaries(di("G[0, 2] F[0, 3] (a.pos in G)")) == 9


# ---------------------------------------------------------------------------- nonlinear


@pytest.mark.slow
def test_unicycle_single_trace_task_of_the_seed():
    text = (ROOT / "specs/paper/pre_opacity.hstl").read_text()
    system = system_of("specs/paper/pre_opacity.hstl")
    regions = "\n".join(line for line in text.splitlines() if line.startswith("region"))
    spec = api.loads(system + "horizon 41\n" + regions + "\nformula exists a. F[9, 11] (a.pos in A1) & "
                     "G[22, 23] (a.pos in A2) & F[40, 41] (a.pos in DEST)\nmaximize robustness\n")
    out = solve_plan(spec)
    assert out.truth is Truth.SAT and out.linearised
    c = out.judged
    assert c.satisfied and c.robustness > 0
    # Re-simulate independently with plain loops over the unicycle equations.
    x = list(spec.system.init.lo)
    for v, om in c.inputs[0]:
        x = [x[0] + 0.5 * v * np.cos(x[2]), x[1] + 0.5 * v * np.sin(x[2]), x[2] + 0.5 * om]
    assert np.allclose(x, c.states[0][-1])


@pytest.mark.slow
def test_pre_opacity_two_traces_of_the_seed():
    spec = api.load(ROOT / "specs/paper/pre_opacity.hstl")
    out = solve_plan(spec)
    assert out.truth is Truth.SAT and out.linearised
    c = out.judged
    assert c.satisfied and c.robustness > 0
    # Independent check of the hyperproperty on the two true traces: whenever a is in A4
    # four steps later (t <= 37), b is within the tolerance of a now and out of A4 for 4 steps.
    a, b = c.states[0][:, :2], c.states[1][:, :2]
    in_a4 = lambda p: (p[..., 0] >= 8) & (p[..., 0] <= 10) & (p[..., 1] >= 2.5) & (p[..., 1] <= 4.5)  # noqa: E731
    for t in range(38):
        if in_a4(a[t + 4]):
            assert np.abs(a[t] - b[t]).max() <= 0.01
            assert not in_a4(b[t:t + 5]).any()
    # Both traces do the task (the literal formula may hold vacuously: a need not enter A4).
    box = lambda p, x0, x1, y0, y1: (p[..., 0] >= x0) & (p[..., 0] <= x1) & (p[..., 1] >= y0) & (p[..., 1] <= y1)  # noqa: E731
    for p in (a, b):
        assert box(p[9:12], 0, 2, 8, 10).any() and box(p[22:24], 4, 6, 4, 6).all()
        assert (box(p[40:42], 8, 10, 8, 10) | in_a4(p[40:42]) | box(p[40:42], 8, 10, 0, 2)).any()


def test_an_infeasible_answer_needs_a_second_opinion(monkeypatch):
    # If HiGHS with presolve says 'infeasible' but without presolve finds a solution, the
    # solution wins: 'infeasible' is a proof in the verdicts, so it must not rest on one path.
    from types import SimpleNamespace

    from hypercheck.solve.backends import scipy_highs as backend

    spec = di("F[0, 10] (a.pos in G)")
    enc = encode(Problem(spec, spec.body, 1, (Instance((Decision(0),)),)))
    real = backend.optimize.milp
    calls = []

    def flaky(*args, options=None, **kw):
        calls.append(options.get("presolve"))
        if options.get("presolve", True):
            return SimpleNamespace(status=2, message="infeasible (simulated presolve bug)", x=None, fun=None)
        return real(*args, options=options, **kw)

    monkeypatch.setattr(backend.optimize, "milp", flaky)
    res = backend.ScipyHighs().solve(enc.milp, Limits.of(spec.options))
    assert calls == [True, False]
    assert res.status.value == "optimal" and res.x is not None


def test_a_nonlinear_plan_keeps_integer_inputs_integer():
    # The linearisation starts from the middle of each input's range; for an integer input that
    # middle (1.5 here) is no input of the system, and a plan made of it is no plan.
    spec = api.loads("""
system s
  state x in [-10, 10]
  input u in int [0, 3]
  next x = x + 0.1 * u * u
  init x = 0
end
horizon 3
formula exists a. G[0, 3] (a.x >= -1)
""")
    out = solve_plan(spec)
    assert out.truth is Truth.SAT and out.linearised
    u = out.judged.inputs
    assert np.array_equal(u, np.round(u)) and ((u >= 0) & (u <= 3)).all()


# ---------------------------------------------------------------------------- the seed's case studies

def _box(p, x0, x1, y0, y1):
    return (p[..., 0] >= x0) & (p[..., 0] <= x1) & (p[..., 1] >= y0) & (p[..., 1] <= y1)


A4 = (8, 10, 2.5, 4.5)
A5 = (8, 10, 0, 2)
DESTINATIONS = {"A3": (8, 10, 8, 10), "A4": A4, "A5": A5, "A6": (6, 7.5, 0, 2)}


def _pre_opacity_bites(out):
    """a enters A4, and whenever a will be in A4 four steps later, b is where a is and avoids A4 for four steps."""
    assert out.status == "plan" and not out.warnings, (out.message, out.warnings)
    a, b = out.traces[0][:, :2], out.traces[1][:, :2]
    assert _box(a, *A4).any(), "the plan never enters the secret region"
    premises = [t for t in range(38) if _box(a[t + 4], *A4)]
    assert premises  # the implication is not vacuous
    for t in premises:
        assert np.abs(a[t] - b[t]).max() <= 0.01 and not _box(b[t:t + 5], *A4).any()
    # b branches off: it avoids A4 while a goes in, and still ends in a destination.
    assert not _box(b[premises[0]:premises[-1] + 5], *A4).any()
    assert any(_box(b[40:42], *r).any() for r in (DESTINATIONS["A3"], A4, A5))


@pytest.mark.slow
def test_pre_opacity_that_must_visit_a4_plans_the_papers_picture():
    out = api.synth(api.load(ROOT / "specs/paper/pre_opacity_visit.hstl"))
    _pre_opacity_bites(out)
    # a is in A4 at the last two steps, so b avoids A4 to the end and ends in A5 (the paper's Figure 2).
    a, b = out.traces[0][:, :2], out.traces[1][:, :2]
    assert _box(a[40:42], *A4).all() and not _box(b, *A4).any() and _box(b[40:42], *A5).any()


@pytest.mark.slow
def test_literal_pre_opacity_with_a_non_vacuous_witness(solver):
    out = api.synth(api.load(ROOT / "specs/paper/pre_opacity.hstl"), non_vacuous=True, solver=solver)
    _pre_opacity_bites(out)
    assert "non-vacuous" in out.message
    # The premise fires at its last time, so b avoids A4 to the end and ends in A5: the paper's picture.
    a, b = out.traces[0][:, :2], out.traces[1][:, :2]
    assert _box(a[41], *A4) and not _box(b, *A4).any() and _box(b[40:42], *A5).any()


def test_a_non_vacuous_witness_falls_back_when_the_premise_cannot_fire_last():
    # The premise can hold at steps 1..3 but not at the guard's last step 4 (px >= 2 there), so the
    # engine's first try (premise at the last time) fails and the plan comes from the general one.
    spec = api.loads(system_of("specs/paper/pre_opacity.hstl") + (
        "horizon 5\nformula exists a. G[0, 4] ((a.px >= 1 & a.px <= 1.2) -> a.py >= 6) & F[4, 4] (a.px >= 2)\n"))
    out = api.synth(spec, non_vacuous=True)
    assert out.status == "plan" and "non-vacuous" in out.message, out.message
    px, py = out.traces[0][:, 0], out.traces[0][:, 1]
    fired = [t for t in range(5) if 1 <= px[t] <= 1.2]
    assert fired and max(fired) < 4 and all(py[t] >= 6 for t in fired) and px[4] >= 2


@pytest.mark.slow
def test_three_anonymity_keeps_three_destinations_plausible():
    out = api.synth(api.load(ROOT / "specs/paper/anonymity3.hstl"))
    assert out.status == "plan" and not out.warnings, (out.message, out.warnings)
    a, b, c = (x[:, :2] for x in out.traces)
    xa = lambda p: np.any([_box(p, *r) for r in DESTINATIONS.values()], axis=0)  # noqa: E731
    assert xa(a[40:42]).any()
    premises = [t for t in range(38) if xa(a[t + 4])]
    assert premises
    for t in premises:
        # Same place now, and three different destinations reached within four steps.
        assert np.abs(a[t] - b[t]).max() <= 0.01 and np.abs(b[t] - c[t]).max() <= 0.01
        reached = [{n for n, r in DESTINATIONS.items() if _box(p[t:t + 5], *r).any()} for p in (a, b, c)]
        assert any(len({r1, r2, r3}) == 3 for r1 in reached[0] for r2 in reached[1] for r3 in reached[2]), reached


def test_a_frozen_prefix_keeps_the_start_and_the_rest_is_planned():
    # The branch of a tied companion is planned with its shared prefix held: the first steps of
    # the start are kept exactly, and the plan still satisfies its formula.
    from hypercheck.solve import backends
    from hypercheck.solve.plan import Planner
    from hypercheck.solve.strategies.linearisation import nonlinear

    spec = api.loads(system_of("specs/paper/pre_opacity.hstl") + "horizon 12\nformula exists a. F[10, 12] (a.px >= 3)\n")
    start = np.tile([0.2, 0.1], (1, 12, 1))
    p = Problem(spec, spec.body, 1, (Instance((Decision(0),)),))
    out = nonlinear(Planner(p, Limits.of(spec.options), backends.get(), seeding=False, start=start, frozen=5), 20)
    assert out.truth is Truth.SAT and out.judged.satisfied
    assert np.array_equal(out.judged.inputs[0, :5], start[0, :5])
    assert not np.array_equal(out.judged.inputs[0, 5:], start[0, 5:])


def test_a_linearisation_that_cannot_reach_a_plan_stops_when_it_stalls():
    # The unicycle cannot get px to 6.2 in 12 steps (from 0.5 at heading pi/4, at most 0.5 per
    # step and a slow turn). The linearisation climbs to its best rollout (robustness about -0.15)
    # and then each MILP's own optimum lies within 1% of the way to a plan: it stops there instead of
    # spending the rest of its 20 iterations, and says why.
    from hypercheck.solve import backends
    from hypercheck.solve.plan import Planner
    from hypercheck.solve.strategies.linearisation import STALL_FRACTION, STALL_STEPS, nonlinear

    spec = api.loads(system_of("specs/paper/pre_opacity.hstl") + "horizon 12\nformula exists a. F[12, 12] (a.px >= 6.2)\n")
    p = Problem(spec, spec.body, 1, (Instance((Decision(0),)),))
    out = nonlinear(Planner(p, Limits.of(spec.options), backends.get(), seeding=False), 20)
    assert out.truth is Truth.UNKNOWN and "stalled at true robustness" in out.message
    assert STALL_STEPS <= len(out.solves) < 20
    # The last STALL_STEPS solves each had an optimum (objective = -margin) within the fraction of
    # the way from the robustness of the rollout they started from.
    cur, before = None, []
    for r in out.solves:
        before.append(cur)
        if r.accepted:
            cur = r.true_robustness
    for r, c in list(zip(out.solves, before))[-STALL_STEPS:]:
        assert c is not None and -r.value - c < STALL_FRACTION * (0 - c)
    # Nothing was lost: no plan exists, which synth proves on the sound relaxation.
    whole = api.synth(spec)
    assert whole.status.value == "infeasible" and whole.certainty.value == "proved"


def test_a_predicate_without_a_gradient_at_the_start_still_linearises():
    # synth docs/examples/predicates.hstl exited 2 with "a predicate is not finite at the
    # linearisation point": sqrt(px^2 + py^2) has no gradient at the start (0, 0), though its value
    # is finite there. The slope is now taken a hair away.
    from hypercheck.cli import main

    spec = api.loads("system plane\n  state px in [0, 10], py in [0, 10]\n  input vx in [-1, 1], vy in [-1, 1]\n"
                     "  next px = px + vx\n  next py = py + vy\n  init px = 0, py = 0\nend\nhorizon 3\n"
                     "formula exists a. F[1, 3] (sqrt(a.px ^ 2 + a.py ^ 2) >= 1.5)\n")
    out = api.synth(spec)
    assert out.status == "plan" and np.hypot(*out.traces[0][1:, :2].T).max() >= 1.5
    assert main(["synth", str(ROOT / "docs/examples/predicates.hstl"), "-q"]) in (0, 1, 3)


BOXED_UNICYCLE = """
system unicycle
  state px in [0, 3], py in [0, 3], th in [-pi, pi]
  input v in [0, 1], om in [-pi/8, pi/8]
  param dt = 0.5
  next px = px + dt * v * cos(th)
  next py = py + dt * v * sin(th)
  next th = th + dt * om
  init px = 0.5, py = 0.5, th = pi/4
  output pos = (px, py)
end
horizon 40
region G = box(pos: [2, 2.5] x [0.5, 1])
formula exists a. F[30, 40] (a.pos in G)
"""


def test_a_reference_that_leaves_the_state_bounds_is_replaced_by_one_inside_them():
    # Mid-range inputs drive the unicycle 10 units in 40 steps, out of its 3 x 3 box, and no step
    # within the first trust region gets back in: the first linearised MILP has no solution. A smaller
    # region cannot help (before the restart: unknown after 20 steps); constant inputs that keep the
    # box can, and give a plan, validated on the true dynamics.
    spec = api.loads(BOXED_UNICYCLE)
    out = api.synth(spec)
    assert out.status == "plan"
    assert "leaves the state bounds" in out.solves[0].note
    assert api.monitor(spec, out.traces).satisfied
    sim = api.simulate(spec, out.inputs)
    assert np.allclose(np.asarray(sim.traces.values), out.traces, atol=1e-9)


def test_the_leader_is_replanned_from_its_first_plan_then_from_constant_inputs_and_once_per_restriction(monkeypatch):
    # Leader first's restriction to the last premise time re-plans the leader to keep its premise
    # false at the other times: from its first plan (which does its task), and from constant inputs
    # only when that gives nothing; the symmetric and the plain attempt of one restriction share it.
    from hypercheck.solve import backends
    from hypercheck.solve import plan as P
    from hypercheck.solve.plan import instances_of
    from hypercheck.solve.restrict import guards, premise_times
    from hypercheck.solve.strategies import leader as F
    from hypercheck.solve.strategies import linearisation as L

    spec = api.load(ROOT / "specs/paper/anonymity3.hstl")
    spec = dataclasses.replace(spec, system=dataclasses.replace(spec.system, init=dataclasses.replace(
        spec.system.init, lo=REPLAN_START, hi=REPLAN_START)))
    n_dec, instances = instances_of(spec, None)
    planner = P.Planner(Problem(spec, spec.body, n_dec, instances), Limits.of(spec.options), backends.get("highs"))
    real_alone, real_nonlinear = L.plan_alone, L.nonlinear
    calls, first = [], {}

    def plan_alone(pl, position, gs, iterations, label, *, start=None, robust=False):
        if label in ("leader", "robust leader"):  # the leader's own plans: real, the second one more robust
            assert robust == (label == "robust leader")
            first["plan"] = first[label] = real_alone(pl, position, gs, iterations, label, robust=robust)
            calls.append((label, None))
            return first["plan"]
        calls.append((label, None if start is None else np.array_equal(start, first["plan"].inputs[0])))
        return None  # neither re-plan finds anything: the restriction is skipped

    def nonlinear(pl, iterations):  # the leader's first plan; then, for the attempts, nothing at once
        if "plan" not in first:
            return real_nonlinear(pl, iterations)
        return pl.answer(Truth.UNKNOWN, False, "stub: no plan")

    monkeypatch.setattr(L, "plan_alone", plan_alone)
    monkeypatch.setattr(L, "nonlinear", nonlinear)
    out = F.by_leader(planner, spec.options.lin_iterations)
    assert out is not None and out.truth is Truth.UNKNOWN
    (g,) = guards(spec.body, 0)
    assert len(premise_times(g, 0, first["leader"].states[0])) > 1  # so the last-step restriction re-plans
    # Once from the first plan, once from constant inputs, and not again for its plain attempt. Then,
    # nothing planned, the same again from a robust plan of the leader (re-plans, if its premise holds
    # at several steps, from that plan).
    assert calls[:4] == [("leader", None), ("leader 1", True), ("leader 1 again", None), ("robust leader", None)], calls
    assert all(label.startswith("robust leader, leader") and start in (True, None) for label, start in calls[4:])


# A start of 3-anonymity whose leader plan has its premise at several steps (seed 4278347895's start 2).
REPLAN_START = (0.6931, 6.4857, 0.7733)


@pytest.mark.parametrize("tied, robust_plans, want", [
    (True, True, ["leader", ("", "tied"), "robust leader", ("robust leader, ", "tied"), ("", "untied"),
                  ("robust leader, ", "untied")]),
    (False, True, ["leader", ("", "tied"), ("", "untied"), "robust leader", ("robust leader, ", "all")]),
    (True, False, ["leader", ("", "tied"), "robust leader", ("", "untied")]),
    (True, "same", ["leader", ("", "tied"), "robust leader", ("", "untied")]),
])
def test_leader_first_tries_the_tied_ways_from_both_leader_plans_before_the_other_ways(monkeypatch, tied,
                                                                                      robust_plans, want):
    # The order of by_leader alone, every way planning nothing: the leader's plan; its tied ways; the
    # robust plan of the leader, made once; its tied ways; the first plan's other ways; the robust
    # plan's other ways. Without tied ways from the first plan, the robust plan waits for all of its
    # ways; when the leader has no robust plan, or only the first plan again, the first plan's ways
    # still all run, and no way runs twice from one plan.
    from hypercheck.semantics.simulate import rollout
    from hypercheck.solve import backends
    from hypercheck.solve.plan import Planner, instances_of
    from hypercheck.solve.problem import Judged
    from hypercheck.solve.strategies import leader as F
    from hypercheck.solve.strategies import linearisation as L

    spec = api.load(ROOT / "specs/paper/pre_opacity.hstl")
    n_dec, instances = instances_of(spec, None)
    planner = Planner(Problem(spec, spec.body, n_dec, instances), Limits.of(spec.options), backends.get("highs"))
    def canned(v):
        u = np.full((1, spec.horizon, 2), v)
        return Judged(tuple(rollout(spec.system, np.array([spec.system.init.lo]), u)), 0.1, True)

    first, other = canned(0.3), canned(0.35)
    events = []

    def plan_alone(pl, position, gs, iterations, label, *, start=None, robust=False):
        events.append(label)
        if label == "leader" or robust_plans == "same":
            return first
        return other if robust_plans else None

    def from_leader(pl, first, gs, leader, iterations, label, phase="all"):
        events.append((label, phase))
        return None

    monkeypatch.setattr(L, "plan_alone", plan_alone)
    monkeypatch.setattr(F, "_from_leader", from_leader)
    monkeypatch.setattr(F, "_has_ties", lambda *args: tied)
    out = F.by_leader(planner, spec.options.lin_iterations)
    assert out is not None and out.truth is Truth.UNKNOWN
    assert events == want
