"""Shared drift (solve/tube.py): robust plans with companions over nonlinear dynamics, against enumeration.

A plan reported ``proved`` by shared drift must hold under every disturbance sequence of the
plan, with some companion for each (the companions need not be the ones the proof used). The
family checks that claim by enumerating every disturbance sequence and every trace of the
system on a finite nonlinear system; the drift model is checked against the system's own
simulation.
"""

from __future__ import annotations

import random

import numpy as np
import pytest

from hypercheck import api, core as C
from hypercheck.core.expr import evaluate
from hypercheck.solve.tube import drift_of, tighten
from hypercheck.semantics.simulate import simulate

from systems import FormulaGen, all_traces
from test_disturbance import _robust
import lanes

# x drifts; the sign s does not, and multiplies the input: nonlinear dynamics (linearised), with a
# deviation affine in the disturbance.
TURN = """
system turn
  state x in [-4, 4], s in [-1, 1]
  input u in {-1, 0, 1}, v in {0, 1}
  disturbance w in int [-1, 1]
  next x = x + u * s + w
  next s = s * (1 - 2 * v)
  init x = 0, s = 1
  output p = x
end
"""


def _cases(n_cases: int, seed: int):
    rng = random.Random(seed)
    out = []
    for i in range(n_cases):
        horizon = rng.choice([2, 3])
        body = FormulaGen(rng, ["a", "b"], ["x", "s"], 1, horizon).formula(horizon, rng.randint(2, 5))
        spec = TURN + f"horizon {horizon}\ntolerance 0.5\nformula exists a. exists b. {body}\n"
        out.append(pytest.param(spec, id=f"{i}"))
    return out


@pytest.mark.family
@pytest.mark.parametrize("text", lanes.family(_cases(150, 20261225), "test_a_shared_drift_proof_holds_by_enumeration"))
def test_a_shared_drift_proof_holds_by_enumeration(text):
    spec = api.loads(text)
    out = api.synth(spec)
    if out.status != "plan" or out.how != "proved":
        return  # shared drift is a restriction: no claim to check
    ctrl = out.inputs[0][:, list(spec.system.controls)]
    assert _robust(spec, ctrl, all_traces(spec)), out.message


def test_shared_drift_proves_a_plan_whose_companion_must_follow_the_drift():
    # b must be where a is at step 2 (a's drift moves a by up to 2) and differ from it in s:
    # only a companion that takes a's drift can.
    spec = api.loads(TURN + "horizon 2\ntolerance 0.5\nformula exists a. exists b."
                            " F[2, 2] (a.p == b.p & a.s >= 0.5 & b.s <= -0.5) & G[0, 2] (a.x <= 3.5)\n")
    out = api.synth(spec)
    assert out.status == "plan" and out.how == "proved", out.message
    assert out.disturbed is not None and out.disturbed.shared and out.disturbed.scenarios == 0
    assert _robust(spec, out.inputs[0][:, list(spec.system.controls)], all_traces(spec))


def test_the_drift_model_is_the_deviation_the_simulation_shows():
    spec = api.loads(TURN + "horizon 3\nformula exists a. a.x >= 0\n")
    sysm = spec.system
    drift = drift_of(sysm, sysm.disturbances, np.zeros(1), 3)
    assert drift is not None
    rng = np.random.default_rng(lanes.seed())
    u = rng.choice([-1.0, 0.0, 1.0], size=(50, 3, 3))
    u[:, :, 1] = rng.choice([0.0, 1.0], size=(50, 3))
    calm = u.copy()
    calm[:, :, 2] = 0.0
    dev = simulate(sysm, np.array([0.0, 1.0]), u) - simulate(sysm, np.array([0.0, 1.0]), calm)
    # dev_t = sum_(j < t) A^(t-1-j) E w_j, here A = 1 on x and E = 1: the running sum of w on x.
    assert np.allclose(dev[:, 1:, 0], np.cumsum(u[:, :, 2], axis=1))
    assert np.allclose(dev[:, :, 1], 0.0)
    assert np.allclose(drift.reach[:, :, 0], [[1.0, 0.0]] * 3)


@pytest.mark.parametrize("update", ["x + u * s + w * s", "x * x / 4 + w", "x + sin(w)"])
def test_no_drift_model_where_the_deviation_is_not_affine(update):
    spec = api.loads(TURN.replace("x + u * s + w", update) + "horizon 2\nformula exists a. a.x >= 0\n")
    assert drift_of(spec.system, spec.system.disturbances, np.zeros(1), 2) is None


def test_a_row_between_two_traces_drifting_alike_does_not_move_and_others_move_by_the_step_read():
    spec = api.loads(TURN + "horizon 3\ntolerance 0.5\nformula exists a. exists b."
                            " G[0, 3] (a.x - b.x <= 1) & F[1, 1] (a.x >= 1) & !(F[2, 2] (b.x >= 2))\n")
    sysm = spec.system
    drift = drift_of(sysm, sysm.disturbances, np.zeros(1), 3)
    assert drift is not None
    tight = tighten(spec.body, drift, frozenset({0, 1}), 2)

    def at_zero(f):  # the first row of the first atom under f, at every state 0
        while not isinstance(f, C.Atom):
            f = f.args[0] if isinstance(f, (C.And, C.Or)) else f.arg
        return evaluate(f.rows[0], lambda v: 0.0)

    diff, reach, avoid = tight.args
    # G[0, 3] written out step by step (F[0, 0], ..., F[3, 3]); 1 - (a.x - b.x): the same drift on
    # both, no move at any step.
    assert isinstance(diff, C.And) and [g.lo for g in diff.args] == [0, 1, 2, 3]
    # (only a reserve of 1e-9 from step 1 on, for the two runs' own rounding)
    assert all(at_zero(g) == pytest.approx(1.0, abs=2e-9) for g in diff.args)
    assert at_zero(reach) == pytest.approx(-1.0 - 1.0, abs=1e-8)  # a.x - 1 read at step 1: one step of drift
    assert at_zero(avoid) == pytest.approx(-2.0 + 2.0, abs=1e-8)  # b.x - 2 under a negation, read at step 2: raised by 2


@pytest.mark.slow
@pytest.mark.parametrize("b", [0.03, 0.04])
def test_the_double_integrator_at_wider_bounds_is_proved_step_by_step_and_survives_sampling(b):
    # One margin for every step ruled these bounds out (a start near a bound, or a loop ending on a
    # boundary); the step-by-step margins of shared drift prove them.
    from test_disturbance import DI, _violations

    spec = api.loads(DI.replace("[-0.01, 0.01]", f"[-{b}, {b}]"), "di.hstl")
    out = api.synth(spec)
    assert out.status == "plan" and out.how == "proved" and out.disturbed.shared, out.message
    rng = np.random.default_rng(lanes.seed())
    W = np.concatenate([rng.uniform(-b, b, size=(5000, 10, 2)), rng.choice([-b, b], size=(5000, 10, 2))])
    assert _violations(spec, out.inputs[0], W) == 0
