"""The polish on the true dynamics (solve/strategies/polish.py), alone and as the linearisation's last step.

Its lower bound is checked against the monitor on formulas and traces it has not seen
(hypothesis); its plans are rolled out again and judged by the monitor apart from the planner.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hypercheck import api
from hypercheck.core import depth
from hypercheck.core.expr import evaluate
from hypercheck.core.normal import nnf
from hypercheck.semantics.monitor import robustness
from hypercheck.solve import backends
from hypercheck.solve.limits import Limits
from hypercheck.solve.plan import Planner, evaluate_plan, instances_of
from hypercheck.solve.problem import Problem, Tie
from hypercheck.solve.strategies import linearisation, polish

import lanes
from systems import SYSTEMS
from test_monitor import formulas, trace_arrays
from test_portfolio import UNICYCLE

# A unicycle standing still, heading along the line py = 0.5, that must end above it: at
# speed 0 no input moves py to first order (turning does nothing standing still, moving
# goes along the line), so the linearisation's model is flat there.
SADDLE = UNICYCLE.replace("init px = 0.5, py = 6.5, th = pi/4", "init px = 0.5, py = 0.5, th = 0").replace(
    "horizon 6\nformula exists a. F[0, 6] (a.px >= 1)\n", "horizon 3\n")
ABOVE = SADDLE + "formula exists a. F[3, 3] (a.py >= 0.51)\n"
APART = SADDLE + "formula exists a. exists b. F[3, 3] (a.py >= 0.51) & F[3, 3] (b.py <= 0.49)\n"


def _planner(text: str, **kw) -> Planner:
    spec = api.loads(text)
    n, insts = instances_of(spec, None)
    return Planner(Problem(spec, spec.body, n, insts, ties=kw.pop("ties", ())), Limits.of(spec.options),
                   backends.get(), **kw)


def _standing_still(pl: Planner):
    n = pl.problem.n_decision
    return evaluate_plan(pl.problem, np.zeros((n, 3, 2)), np.tile([0.5, 0.5, 0.0], (n, 1)))


def _independently_satisfied(spec, inputs) -> bool:
    sim = api.simulate(spec, inputs)
    return api.monitor(spec, np.asarray(sim.traces.values)).satisfied


@settings(max_examples=lanes.examples(150), deadline=None)
@given(st.integers(1, 2).flatmap(lambda k: st.tuples(st.just(k), formulas(k))), st.data())
def test_the_critical_rows_give_the_robustness_here_and_a_lower_bound_elsewhere(kf, data):
    k, f = kf
    T = depth(f) + 1 + data.draw(st.integers(0, 2))
    here, there = (data.draw(trace_arrays(k, T)) for _ in range(2))
    g = nnf(f)
    value, leaves = polish.critical(g, list(here), T)
    rho = float(robustness(f, [s[None] for s in here])[0, 0])
    np.testing.assert_allclose(value, rho, rtol=0, atol=1e-9)
    if not np.isfinite(value):
        return
    # The least of the same rows on other traces is at most the robustness there.
    rows = [float(evaluate(r, lambda v, t=t: there[v.trace][t, v.index])) for r, t in leaves]
    assert min(rows, default=np.inf) <= float(robustness(f, [s[None] for s in there])[0, 0]) + 1e-9
    assert min(rows, default=np.inf) == np.inf or min(
        float(evaluate(r, lambda v, t=t: here[v.trace][t, v.index])) for r, t in leaves) == pytest.approx(value)


def test_the_polish_leaves_the_saddle_where_the_linearisation_is_flat():
    pl = _planner(ABOVE)
    cand = _standing_still(pl)
    assert cand.robustness == pytest.approx(-0.01)
    got = polish.polish(pl, cand)
    assert got is not None
    plan, iterations = got
    assert pl.good(plan) and iterations > 0
    assert _independently_satisfied(pl.problem.spec, plan.inputs)
    # Each round moves every input at most BOX of its range.
    assert np.all(np.abs(plan.inputs - cand.inputs) <= polish.ROUNDS * polish.BOX * np.array([1.0, 2 * np.pi / 15]) + 1e-12)


@pytest.mark.parametrize("tied", [True, False])
def test_the_polish_keeps_ties(tied):
    # a must rise and b fall: untied, the polish turns them apart from the first step on (the
    # check that the tie is what holds them together); tied for one step, their first inputs agree.
    ties = (Tie(trace=1, leader=0, until=1),) if tied else ()
    pl = _planner(APART, ties=ties)
    cand = evaluate_plan(pl.problem, np.tile([[0.2, 0.0]], (2, 3, 1)), np.tile([0.5, 0.5, 0.0], (2, 1)))
    got = polish.polish(pl, cand)
    assert got is not None and pl.good(got[0])
    u = got[0].inputs
    assert np.array_equal(u[1, 0], u[0, 0]) is tied
    assert _independently_satisfied(pl.problem.spec, u)


def test_the_polish_keeps_frozen_steps():
    pl = _planner(APART, frozen=1)
    cand = evaluate_plan(pl.problem, np.tile([[0.2, 0.0]], (2, 3, 1)), np.tile([0.5, 0.5, 0.0], (2, 1)))
    got = polish.polish(pl, cand)
    assert got is not None and pl.good(got[0])
    np.testing.assert_array_equal(got[0].inputs[:, 0], cand.inputs[:, 0])
    assert not np.array_equal(got[0].inputs[:, 1:], cand.inputs[:, 1:])
    assert _independently_satisfied(pl.problem.spec, got[0].inputs)


def test_the_polish_refuses_integer_inputs():
    walk = SYSTEMS["walk"][0] + "horizon 3\nformula exists a. F[0, 3] (a.x >= 1.5)\n"
    pl = _planner(walk)
    assert not polish.accepts(pl)
    assert polish.polish(pl, evaluate_plan(pl.problem, np.zeros((1, 3, 1)), np.zeros((1, 1)))) is None


def test_the_linearisation_ends_with_the_polish_only_without_a_plan(monkeypatch):
    calls = []
    real = polish.polish

    def spy(pl, cand):
        calls.append(cand.robustness)
        return real(pl, cand)

    monkeypatch.setattr(polish, "polish", spy)
    # No linearisation step (0 iterations) from standing still: the polish plans it.
    pl = _planner(ABOVE, start=np.zeros((1, 3, 2)), seeding=False)
    out = linearisation.nonlinear(pl, 0)
    assert out.judged is not None and out.judged.satisfied and "polished on the true dynamics" in out.message
    assert _independently_satisfied(pl.problem.spec, out.judged.inputs)
    assert calls == [pytest.approx(-0.01)]
    # A linearisation that plans does not polish.
    calls.clear()
    out = linearisation.nonlinear(_planner(ABOVE, seeding=False), 20)
    assert out.judged.satisfied and calls == []
    # Turned off, the linearisation says what it reached and nothing of a polish.
    monkeypatch.setattr(linearisation, "POLISH", False)
    out = linearisation.nonlinear(_planner(ABOVE, start=np.zeros((1, 3, 2)), seeding=False), 0)
    assert out.judged is not None and not out.judged.satisfied and "polish" not in out.message
