"""Disturbances (issue 35): robust synth and verify agree with enumeration over every disturbance sequence.

The reference here is written apart from the engine: on finite systems with finite
disturbance sets, a robust plan exists iff some control sequence of the plan's trace
keeps, for every disturbance sequence, the run within the state bounds and the rest of
the prefix true over every trace of the system (brute force over the other traces,
whose disturbances are inputs like any other: ``docs/language.md``).
"""

from __future__ import annotations

import itertools
import random

import numpy as np
import pytest

from hypercheck import api
from hypercheck.core import QuantifierKind
from hypercheck.errors import HypercheckError
from hypercheck.semantics.monitor import evaluate_trace_set, robustness, satisfaction
from hypercheck.semantics.simulate import simulate
from hypercheck.semantics.traces import outside_state_bounds

from systems import ROOT, FormulaGen, all_traces
import lanes

DISTURBED = {
    # The disturbance only pushes up: a plan near the top bound can be pushed out of it.
    "dwalk": ("""
system dwalk
  state x in [-3, 3]
  input u in {-1, 0, 1}
  disturbance w in {0, 1}
  next x = x + u + w
  init x = 0
  output p = x
end
""", ["x"], 1),
    # A symmetric disturbance on one axis of a plane, felt through the other state.
    "dplane": ("""
system dplane
  state x in [-4, 4], y in [-4, 4]
  input ux in {-1, 0, 1}
  disturbance wy in int [-1, 1]
  next x = x + ux
  next y = y + wy - ux
  init x = 0, y = 0
  output p = (x, y)
end
""", ["x", "y"], 2),
}


def _domain(u) -> list[float]:
    return list(u.values) if u.domain == "set" else [float(v) for v in range(int(u.lo), int(u.hi) + 1)]


def _runs(spec, controls: np.ndarray) -> np.ndarray:
    """The plan's runs ``(W, N+1, nx)`` under every disturbance sequence, for one control sequence ``(N, k)``."""
    sysm, N = spec.system, spec.horizon
    dist = sysm.disturbances
    per_step = list(itertools.product(*(_domain(sysm.inputs[k]) for k in dist)))
    seqs = np.array(list(itertools.product(per_step, repeat=N)), dtype=float)  # (W, N, nd)
    u = np.zeros((len(seqs), N, len(sysm.inputs)))
    u[:, :, list(sysm.controls)] = controls
    u[:, :, list(dist)] = seqs
    return simulate(sysm, np.array(sysm.init.lo), u)


def _rest_holds(spec, run: np.ndarray, traces: np.ndarray) -> bool:
    """The prefix after the plan, over every trace of the system, with the plan's position fixed to ``run``."""
    rest = spec.prefix[1:]
    n = len(traces)
    if len(rest) == 1:  # one more trace: every choice of it in one monitor call
        vals = satisfaction(spec.body, [np.repeat(run[None], n, axis=0), traces])[:, 0]
        return bool(vals.any() if rest[0].kind is QuantifierKind.EXISTS else vals.all())
    memo = {}

    def value(level: int, chosen: tuple) -> bool:
        if level == len(rest):
            if chosen not in memo:
                sig = [run[None]] + [traces[i][None] for i in chosen]
                memo[chosen] = bool(satisfaction(spec.body, sig)[0, 0])
            return memo[chosen]
        vals = (value(level + 1, chosen + (i,)) for i in range(n))
        return any(vals) if rest[level].kind is QuantifierKind.EXISTS else all(vals)

    return value(0, ())


def _robust(spec, controls: np.ndarray, traces: np.ndarray) -> bool:
    """Whether the control sequence is a robust plan: every run in bounds and the rest of the prefix true."""
    runs = _runs(spec, controls)
    if outside_state_bounds(spec.system, runs).any():
        return False
    return all(_rest_holds(spec, r, traces) for r in runs)


def _robust_plan_exists(spec) -> bool:
    sysm, N = spec.system, spec.horizon
    per_step = list(itertools.product(*(_domain(sysm.inputs[k]) for k in sysm.controls)))
    traces = all_traces(spec)
    return any(_robust(spec, np.array(c, dtype=float), traces) for c in itertools.product(per_step, repeat=N))


def _cases(n_cases: int, seed: int, first: str = "exists"):
    """Random specs over the disturbed systems, the prefix starting with ``first``."""
    rng = random.Random(seed)
    out = []
    for i in range(n_cases):
        name = rng.choice(sorted(DISTURBED))
        text, states, dim = DISTURBED[name]
        n = rng.choice([1, 1, 2]) if dim == 2 else rng.choice([1, 2, 2])
        horizon = 2 if dim == 2 else rng.choice([2, 3])
        traces = ["a", "b"][:n]
        body = FormulaGen(rng, traces, states, dim, horizon).formula(horizon, rng.randint(1, 5))
        prefix = f"{first} a." + "".join(f" {rng.choice(['exists', 'forall'])} {t}." for t in traces[1:])
        spec = text + f"horizon {horizon}\ntolerance 0.5\nformula {prefix} {body}\n"
        out.append(pytest.param(spec, id=f"{i}-{name}-{n}"))
    return out


@pytest.mark.family
@pytest.mark.parametrize("text", lanes.family(_cases(200, 20261225), "test_robust_synth_agrees_with_enumeration"))
def test_robust_synth_agrees_with_enumeration(text):
    spec = api.loads(text)
    exists = _robust_plan_exists(spec)
    out = api.synth(spec)
    assert out.status == ("plan" if exists else "infeasible"), (out.message, out.reasons)
    # Nature's choices are a universal block: a plan is proved (or on a boundary), as is infeasibility.
    assert out.how in ("proved", "boundary")
    if out.status == "plan":
        ctrl = out.inputs[0][:, list(spec.system.controls)]
        assert _robust(spec, ctrl, all_traces(spec))  # the plan itself holds under every disturbance
        assert out.disturbed is not None and out.disturbed.disturbances
        # The plan's trace is shown in its nominal run: every disturbance at 0 (allowed here).
        assert np.all(out.inputs[0][:, list(spec.system.disturbances)] == 0.0)


@pytest.mark.family
@pytest.mark.parametrize("text", lanes.family([c for c in _cases(200, 99) if "dwalk" in c.id],
                                              "test_robust_optimum_agrees_with_enumeration"))
def test_the_optimum_of_a_robust_plan_agrees_with_enumeration(text):
    # effort(a) = sum |u| over the plan's controls. An optimum is claimed among plans of robustness
    # at least the floor (1e-6) under every disturbance: the least cost over those, by enumeration.
    spec = api.loads(text + "minimize effort(a)\n")
    sysm, N = spec.system, spec.horizon
    traces = all_traces(spec)
    per_step = list(itertools.product(*(_domain(sysm.inputs[k]) for k in sysm.controls)))
    plans = [(float(np.abs(np.array(c)).sum()), _worst_margin(spec, np.array(c, dtype=float), traces))
             for c in itertools.product(per_step, repeat=N) if _robust(spec, np.array(c, dtype=float), traces)]
    out = api.synth(spec)
    if not plans:
        assert out.status == "infeasible", out.message
        return
    assert out.status == "plan", (out.message, out.reasons)
    assert out.objective >= min(c for c, _ in plans) - 1e-6
    robust = [c for c, m in plans if m >= 1e-6]
    if out.optimal:
        assert robust and out.objective == pytest.approx(min(robust), abs=1e-6)
    elif robust:
        assert out.how != "proved" or out.robustness == 0, out.reasons  # a proved robust plan claims its optimum


def _worst_margin(spec, controls: np.ndarray, traces: np.ndarray) -> float:
    """The least, over every disturbance sequence, of the robustness of the rest of the prefix (runs in bounds)."""
    rest = spec.prefix[1:]
    worst = np.inf
    for run in _runs(spec, controls):
        if len(rest) == 0:
            r = float(robustness(spec.body, [run[None]])[0, 0])
        else:  # one more trace (the cases have two at most): max or min over it
            vals = robustness(spec.body, [np.repeat(run[None], len(traces), axis=0), traces])[:, 0]
            r = float(vals.max() if rest[0].kind is QuantifierKind.EXISTS else vals.min())
        worst = min(worst, r)
    return worst


@pytest.mark.family
@pytest.mark.parametrize("text", lanes.family(_cases(200, 42), "test_robust_verify_agrees_with_enumeration"))
def test_robust_verify_agrees_with_enumeration(text):
    spec = api.loads(text)
    out = api.verify(spec)
    assert out.verdict == ("holds" if _robust_plan_exists(spec) else "violated"), (out.message, out.reasons)
    assert out.certainty == "proved"


@pytest.mark.family
@pytest.mark.parametrize("text", lanes.family(_cases(120, 7, "forall"), "test_forall_verify_ranges_over_disturbances"))
def test_forall_verify_ranges_over_disturbances_as_over_inputs(text):
    # A universal first trace is every behaviour of the system: its disturbances are inputs like any other.
    spec = api.loads(text)
    truth = evaluate_trace_set(spec.prefix, spec.body, all_traces(spec))
    out = api.verify(spec)
    assert out.verdict == ("holds" if truth.satisfied else "violated"), (out.message, out.reasons)


# ------------------------------------------------------------------ the double integrator of the issue

# The shipped spec of the target (without its expect clause).
DI = (ROOT / "specs/examples/robust_reach_avoid.hstl").read_text().replace("expect sat\n", "")


def _violations(spec, inputs: np.ndarray, W: np.ndarray) -> int:
    """Runs of the plan's controls under the disturbance sequences ``W`` that break the body or a state bound."""
    u = np.repeat(inputs[None], len(W), axis=0)
    u[:, :, list(spec.system.disturbances)] = W
    tr = simulate(spec.system, np.array(spec.system.init.lo), u)
    ok = satisfaction(spec.body, [tr])[:, 0] & ~outside_state_bounds(spec.system, tr).any(axis=(1, 2))
    return int((~ok).sum())


def test_a_robust_double_integrator_plan_is_proved_and_survives_sampled_and_corner_disturbances():
    spec = api.loads(DI, "di.hstl")
    out = api.synth(spec)
    assert out.status == "plan" and out.how == "proved", out.message
    assert "robust" in out.message
    rng = np.random.default_rng(lanes.seed())
    W = rng.uniform(-0.01, 0.01, size=(2000 if not lanes.full() else 10_000, 10, 2))
    assert _violations(spec, out.inputs[0], W) == 0
    # Corners: every disturbance at a bound, each step and axis (2^20 in the full lane, a sample otherwise).
    if lanes.full():
        corners = np.array(list(itertools.product([-0.01, 0.01], repeat=20))).reshape(-1, 10, 2)
    else:
        corners = rng.choice([-0.01, 0.01], size=(4096, 10, 2))
    assert _violations(spec, out.inputs[0], corners) == 0


def test_the_nominal_plan_of_the_same_spec_is_not_robust():
    # Without its disturbances the spec's plan is made for the nominal run only: drift breaks it.
    nominal = api.loads(DI.replace("  disturbance wx in [-0.01, 0.01], wy in [-0.01, 0.01]\n", "")
                        .replace(" + wx", "").replace(" + wy", ""), "nominal.hstl")
    out = api.synth(nominal)
    assert out.status == "plan"
    spec = api.loads(DI, "di.hstl")
    inputs = np.zeros((10, 4))
    inputs[:, :2] = out.inputs[0]
    W = np.random.default_rng(lanes.seed()).uniform(-0.01, 0.01, size=(2000, 10, 2))
    assert _violations(spec, inputs, W) > 0


# ------------------------------------------------------------------ the language


def test_a_disturbance_is_declared_like_an_input_and_printed_back():
    spec = api.loads(DI, "di.hstl")
    sysm = spec.system
    assert sysm.controls == (0, 1) and sysm.disturbances == (2, 3)
    assert [u.name for u in sysm.inputs if u.disturbance] == ["wx", "wy"]
    from hypercheck.lang.parse import parse
    from hypercheck.lang.printer import to_text

    text = to_text(parse(DI))
    assert "disturbance wx in [-0.01, 0.01], wy in [-0.01, 0.01]" in text
    assert api.loads(text, "again.hstl").system == sysm


@pytest.mark.parametrize("bad, message", [
    ("disturbance wx in int [0.2, 0.8], wy in [-0.01, 0.01]", "integer disturbance 'wx' has no integer value"),
    ("disturbance ax in [0, 1], wy in [-0.01, 0.01]", "'ax' is already defined"),
])
def test_bad_disturbance_declarations_are_refused_with_a_clear_message(bad, message):
    text = DI.replace("disturbance wx in [-0.01, 0.01], wy in [-0.01, 0.01]", bad)
    with pytest.raises(HypercheckError) as e:
        api.loads(text.replace(" + wx", "") if "ax in" in bad else text, "bad.hstl")
    assert message in str(e.value)


def test_effort_is_over_the_inputs_a_plan_chooses():
    spec = api.loads(DI + "minimize effort(a)\n", "di.hstl")
    assert spec.objective.terms[0].inputs == (0, 1)
    with pytest.raises(HypercheckError) as e:
        api.loads(DI + "minimize effort(a.wx)\n", "di.hstl")
    assert "'wx' is a disturbance" in str(e.value)
