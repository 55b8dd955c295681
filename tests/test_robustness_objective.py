"""``robustness(phi)`` in the objective: synth's optimum against brute force over every plan.

On small integer systems every input sequence is enumerated; the cost of each plan is computed
here, independently of the planner (numpy path lengths and efforts, the monitor's robustness of
``phi`` at time 0), and synth's optimum must equal the least cost over the plans it may choose
(the body holds with robustness at least ``margin_floor(0)``, phase 2's floor).
"""

from __future__ import annotations

import json
import random

import numpy as np
import pytest
from systems import ROOT, SYSTEMS, FormulaGen, all_traces

from hypercheck import api
from hypercheck.cli import main
from hypercheck.errors import HypercheckError
from hypercheck.semantics.monitor import robustness as monitor_robustness
from hypercheck.semantics.monitor import satisfaction as monitor_satisfaction
from hypercheck.tolerances import margin_floor
import lanes

SHAPES = ("&", "|", "F", "G", "U")


def _subformula(gen: FormulaGen, rng: random.Random, shape: str, horizon: int) -> str:
    """A random formula whose top operator is ``shape``, of depth at most ``horizon``."""
    if shape in ("&", "|"):
        return f"({gen.formula(horizon, 2)}) {shape} ({gen.formula(horizon, 2)})"
    lo = rng.randint(0, horizon - 1)
    hi = rng.randint(lo, horizon)
    rest = horizon - hi
    if shape == "U":
        return f"({gen.formula(rest, 2)}) U[{lo}, {hi}] ({gen.formula(rest, 2)})"
    return f"{shape}[{lo}, {hi}] ({gen.formula(rest, 2)})"


def _cases(count: int, seed: int):
    rng = random.Random(seed)
    out = []
    for i in range(count):
        shape = SHAPES[i % len(SHAPES)]
        name = rng.choice(["walk", "fenced", "jumpy", "plane"])
        text, states, dim = SYSTEMS[name]
        n_traces = 1 if name == "plane" else 2
        horizon = 3
        traces = ["a", "b"][:n_traces]
        gen = FormulaGen(rng, traces, states, dim, horizon)
        body = gen.formula(horizon, rng.randint(1, 3))
        sub = _subformula(gen, rng, shape, horizon)
        prefix = " ".join(f"exists {t}." for t in traces)
        cost = "0.3 * pathlength(a.p)" + (" + 0.1 * effort(b)" if n_traces == 2 else "")
        spec = (text + f"horizon {horizon}\ntolerance 0.5\nformula {prefix} {body}\n"
                f"minimize {cost} - 0.5 * robustness({sub})\n")
        out.append(pytest.param(spec, id=f"{i}-{name}-{shape}"))
    return out


def _brute_force(spec, text: str):
    """(costs, eligible, sub) over every combination of traces: ``eligible`` plans are the ones synth may pick."""
    states = all_traces(spec)
    n = len(spec.prefix)
    idx = np.array(np.meshgrid(*[np.arange(len(states))] * n, indexing="ij")).reshape(n, -1)
    sigs = [states[i] for i in idx]
    rob = monitor_robustness(spec.body, sigs)[:, 0]
    sat = monitor_satisfaction(spec.body, sigs)[:, 0]
    sub_term = next(t for t in spec.objective.terms if t.formula is not None)
    rho_sub = monitor_robustness(sub_term.formula, sigs)[:, 0]
    # The test's own cost: 0.3 * sum |dp| of a, 0.1 * sum |u| of b (inputs are the steps here).
    cost = 0.3 * np.abs(np.diff(sigs[0], axis=1)).sum(axis=(1, 2)) - 0.5 * rho_sub
    if n == 2:
        cost = cost + 0.1 * np.abs(np.diff(sigs[1], axis=1)).sum(axis=(1, 2))
    return cost, sat & (rob >= margin_floor(0.0)), sub_term.formula, rho_sub


def _own_cost(spec, traces: np.ndarray, sub) -> float:
    sigs = [traces[q][None] for q in range(len(spec.prefix))]
    cost = 0.3 * np.abs(np.diff(traces[0], axis=0)).sum() - 0.5 * float(monitor_robustness(sub, sigs)[0, 0])
    if len(spec.prefix) == 2:
        cost += 0.1 * np.abs(np.diff(traces[1], axis=0)).sum()
    return cost


@pytest.mark.family
@pytest.mark.parametrize("text", lanes.family(_cases(40, 20260413), "test_the_optimum_with_a_subformula_robustness_is_the_brute_force_minimum"))
def test_the_optimum_with_a_subformula_robustness_is_the_brute_force_minimum(text, solver):
    spec = api.loads(text)
    costs, eligible, sub, _ = _brute_force(spec, text)
    out = api.synth(spec, solver=solver, mip_gap=0.0)
    if not eligible.any():
        assert out.status != "plan" or not out.robust, out.message
        return
    assert out.status == "plan" and out.optimal, out.message
    own = _own_cost(spec, out.traces, sub)
    # The reported cost is the monitor's robustness of the subformula on the re-simulated plan...
    assert out.cost == pytest.approx(own, abs=1e-9)
    # ... and no plan of the brute force is cheaper, nor is the plan cheaper than the best one.
    assert own == pytest.approx(costs[eligible].min(), abs=1e-6), (own, costs[eligible].min())


def test_the_cases_cover_every_shape_and_most_have_plans():
    # The brute-force test above is only as good as its cases: each shape occurs, and most
    # cases have a plan to compare (an infeasible body compares nothing).
    # In several, the robustness term changes which plans are optimal: the cheapest plans by
    # path length alone are not all optimal once the term counts.
    cases = _cases(40, 20260413)
    with_plans = {s: 0 for s in SHAPES}
    matters = 0
    for p in cases:
        spec = api.loads(p.values[0])
        costs, eligible, _, rho_sub = _brute_force(spec, p.values[0])
        if eligible.any():
            with_plans[p.id.rsplit("-", 1)[1]] += 1
            rest = costs + 0.5 * rho_sub
            by_length = eligible & np.isclose(rest, rest[eligible].min())
            matters += not np.isclose(costs[by_length], costs[eligible].min()).all()
    assert all(v >= 2 for v in with_plans.values()), with_plans
    assert matters >= 5, matters


WALK = SYSTEMS["walk"][0] + "horizon 4\nformula exists a. F[0, 4] (a.x >= 1.5)\n"


def test_a_larger_robustness_weight_moves_the_plan_where_the_subformula_is_robust():
    # Without the term the cheapest plan stops at x = 2; the subformula's robustness,
    # max(x[3], x[4]) - 3.5, pays 1 per unit of x for 0.1 of path length.
    cheap = api.synth(api.loads(WALK + "minimize 0.1 * pathlength(a.p)\n"), mip_gap=0.0)
    far = api.synth(api.loads(WALK + "minimize 0.1 * pathlength(a.p) - 1 * robustness(F[3, 4] (a.x >= 3.5))\n"),
                    mip_gap=0.0)
    assert cheap.status == far.status == "plan" and cheap.optimal and far.optimal
    assert cheap.traces[0][:, 0].max() == 2
    # Robustness of F[3,4] (x >= 3.5) is max(x3, x4) - 3.5: reaching 4 at step 4 gives 0.5,
    # for 0.4 of path length: cost 0.4 - 0.5.
    assert far.traces[0][-1, 0] == 4 and far.cost == pytest.approx(-0.1)


@pytest.mark.parametrize("objective, message", [
    ("minimize robustness(F[0, 4] (a.x >= 1))", "can only be maximised"),
    ("maximize -robustness(F[0, 4] (a.x >= 1))", "can only be maximised"),
])
def test_minimising_a_subformula_robustness_is_refused_with_a_position(objective, message):
    with pytest.raises(HypercheckError) as exc:
        api.loads(WALK + objective + "\n")
    assert message in exc.value.message and exc.value.span is not None


def test_a_subformula_over_a_universal_trace_is_refused():
    text = SYSTEMS["walk"][0] + ("horizon 3\nformula exists a. forall b. G[0, 3] (b.x <= a.x + 3)\n"
                                 "minimize -robustness(G[0, 3] (b.x <= a.x + 3))\n")
    with pytest.raises(HypercheckError) as exc:
        api.loads(text)
    assert "universal" in exc.value.message and exc.value.span is not None


def test_a_maximised_subformula_robustness_is_accepted():
    spec = api.loads(WALK + "maximize robustness(F[0, 4] (a.x >= 1)) - 0.1 * pathlength(a.p)\n")
    out = api.synth(spec, mip_gap=0.0)
    # x reaches 4 at best: robustness 3, for path length 4.
    assert out.status == "plan" and out.optimal and out.objective == pytest.approx(3 - 0.4)


def test_the_objective_example_synthesises(capsys):
    assert main(["synth", str(ROOT / "docs/examples/objective.hstl"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["verdict"] == "plan"


def test_a_nonlinear_subformula_is_linearised_and_its_reported_cost_is_the_monitors():
    spec = api.loads(WALK + "minimize 0.1 * pathlength(a.p) - robustness(F[3, 4] (a.x * a.x >= 12.25))\n")
    out = api.synth(spec)
    assert out.status == "plan" and out.linearised and not out.optimal
    x = out.traces[0][:, 0]
    assert out.cost == pytest.approx(0.1 * np.abs(np.diff(x)).sum() - (max(x[3] ** 2, x[4] ** 2) - 12.25))
