"""Optimal means optimal: real-valued systems (continuous starts and inputs) against a grid reference.

The integer systems of the brute-force tests cannot show a wrong optimum on an
equality (its robustness there is 0.5 or at most -0.5), nor a cost phase that
holds the margin higher than asked. Here the reference is a grid over the start
and the inputs, evaluated by the monitor: every grid plan is a real plan, so the
solver's optimum must be at least as good as the best of them.
"""

from __future__ import annotations

import itertools
import json
import random

import numpy as np
import pytest
from systems import ROOT, FormulaGen

from hypercheck import api
from hypercheck.cli import main
from hypercheck.semantics.monitor import robustness as monitor_robustness
from hypercheck.semantics.simulate import simulate
from hypercheck.solve.limits import Limits
from hypercheck.semantics.traces import Trace
from hypercheck.semantics.plans import objective_value
from hypercheck.tolerances import margin_floor
from hypercheck.solve.portfolio import solve_plan
from hypercheck.solve.verdict import Truth
import lanes

DRIFT = """
system drift
  state x in [-4, 4]
  input u in [-1, 1]
  next x = x + u
  init x in [-0.5, 0.5]
  output p = x
end
"""
X0 = np.linspace(-0.5, 0.5, 5)
U = np.linspace(-1, 1, 5)


def _grid(spec):
    """Every grid plan of one trace: (starts (n, 1), inputs (n, N, 1), states (n, N + 1, 1))."""
    N = spec.horizon
    combos = np.array(list(itertools.product(X0, *([U] * N))))
    x0, u = combos[:, :1], combos[:, 1:, None]
    return x0, u, simulate(spec.system, x0, u)


def _pairs(n_traces: int, n: int):
    """Index arrays picking every combination of ``n_traces`` grid plans."""
    idx = np.array(list(itertools.product(range(n), repeat=n_traces)))
    return [idx[:, k] for k in range(n_traces)]


def _cases(count: int, seed: int):
    rng = random.Random(seed)
    out = []
    for i in range(count):
        n_traces = rng.choice([1, 2])
        horizon = 3 if n_traces == 1 else 2
        traces = ["a", "b"][:n_traces]
        body = FormulaGen(rng, traces, ["x"], 1, horizon).formula(horizon, rng.randint(1, 5))
        prefix = " ".join(f"exists {t}." for t in traces)
        out.append(pytest.param(DRIFT + f"horizon {horizon}\ntolerance 0.5\nformula {prefix} {body}\n",
                                id=f"{i}-{n_traces}"))
    return out


@pytest.mark.family
@pytest.mark.parametrize("text", lanes.family(_cases(40, 20261215), "test_maximize_robustness_is_at_least_the_best_grid_plan"))
def test_maximize_robustness_is_at_least_the_best_grid_plan(text, solver):
    spec = api.loads(text + "maximize robustness\n")
    _, _, states = _grid(spec)
    picks = _pairs(len(spec.prefix), len(states))
    grid_best = float(monitor_robustness(spec.body, [states[p] for p in picks])[:, 0].max())
    out = solve_plan(spec, limits=Limits.of(spec.options, solver=solver))
    if grid_best > 1e-9:
        assert out.truth is Truth.SAT, (out.message, grid_best)
    if out.truth is Truth.SAT:
        c = out.judged
        # The claimed optimum is the plan's true robustness, and no grid plan beats it.
        assert c.satisfied and c.robustness >= grid_best - 1e-7, (c.robustness, grid_best)
        assert -out.solves[-1].value == pytest.approx(c.robustness, abs=1e-6)
        assert out.optimal
    elif out.truth is Truth.UNSAT:
        assert grid_best < 0


@pytest.mark.family
@pytest.mark.parametrize("text", lanes.family(_cases(30, 7), "test_a_cost_optimum_is_at_most_every_grid_plan_of_the_same_robustness"))
def test_a_cost_optimum_is_at_most_every_grid_plan_of_the_same_robustness(text, solver):
    spec = api.loads(text + "minimize effort(a) - 0.1 * robustness\n")
    x0, u, states = _grid(spec)
    picks = _pairs(len(spec.prefix), len(states))
    rob = monitor_robustness(spec.body, [states[p] for p in picks])[:, 0]
    a = picks[0]
    costs = np.array([objective_value(spec.objective, {0: Trace(u[i], x0[i], states[i])}, r) for i, r in zip(a, rob)])
    eligible = rob >= margin_floor(0.0)
    out = solve_plan(spec, limits=Limits.of(spec.options, solver=solver))
    if not eligible.any():
        return
    assert out.truth is Truth.SAT, out.message
    assert out.optimal and out.judged.satisfied and out.judged.robustness > 0
    assert out.judged.cost <= costs[eligible].min() + 1e-6, (out.judged.cost, costs[eligible].min())


@pytest.mark.parametrize("extra", ["maximize robustness", ""])
def test_an_equality_between_continuous_starts_reaches_the_tolerance(extra, solver):
    # The report: with the objective, the plan had robustness 0.25 although 0.5 (both
    # traces at the same point) is the optimum; without it, 0.5.
    text = DRIFT.replace("input u in [-1, 1]", "input u in [-0.1, 0.1]").replace("[-0.5, 0.5]", "[-0.2, 0.2]")
    spec = api.loads(text + f"horizon 1\ntolerance 0.5\nformula exists a. exists b. a.x == b.x\n{extra}\n")
    out = api.synth(spec, solver=solver)
    assert out.status == "plan"
    if extra:
        assert out.robustness == pytest.approx(0.5, abs=1e-9) and out.optimal
    else:
        assert out.robustness > 0 and out.optimal is None


def _reach_avoid(extra: str) -> api.C.Spec:
    text = (ROOT / "specs/stlpy/reach_avoid.hstl").read_text(encoding="utf-8")
    body = text[:text.index("\nformula")]
    return api.loads(body + "\nformula exists a. G[0, 10] (a.pos not in O) & F[0, 10] (a.pos in G)\n" + extra + "\n")


def test_min_robustness_is_a_floor_and_a_higher_floor_costs_more(solver):
    spec = _reach_avoid("minimize pathlength(a.pos)")
    lengths = []
    for floor in (0.0, 0.1, 0.3, 0.45):
        out = api.synth(spec, min_robustness=floor, solver=solver)
        assert out.status == "plan" and out.optimal, out.message
        assert out.robustness >= floor and out.min_robustness == floor
        lengths.append(out.objective)
    # Every plan of a higher floor is a plan of a lower one, so the optimum never decreases.
    assert all(x <= y + 1e-6 for x, y in zip(lengths, lengths[1:])), lengths
    # The optimum robustness of ReachAvoid is 0.5 (stlpy): a floor at it is no proof of anything
    # missing (the solver's optimum may come back a rounding below), one above it has no plan, proved.
    at = api.synth(spec, min_robustness=0.5, solver=solver)
    assert at.status != "infeasible" and (at.status != "plan" or at.robustness >= 0.5), at.message
    out = api.synth(spec, min_robustness=0.6, solver=solver)
    assert out.status == "infeasible" and "min_robustness" in out.message, out.message


def test_min_robustness_without_an_objective(solver):
    out = api.synth(_reach_avoid(""), min_robustness=0.4, solver=solver)
    assert out.status == "plan" and out.robustness >= 0.4 and out.optimal is None


def test_min_robustness_is_an_option_and_a_flag(tmp_path, capsys):
    spec = tmp_path / "ra.hstl"
    text = (ROOT / "specs/stlpy/reach_avoid.hstl").read_text(encoding="utf-8")
    spec.write_text(text + "\noption min_robustness = 0.3\n", encoding="utf-8")
    assert main(["synth", str(spec), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["min_robustness"] == 0.3 and doc["robustness"] >= 0.3
    assert main(["synth", str(spec), "--json", "--min-robustness", "0.45"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["min_robustness"] == 0.45 and doc["robustness"] >= 0.45
    with pytest.raises(SystemExit) as bad:
        main(["synth", str(spec), "--min-robustness", "-1"])
    assert bad.value.code == 2 and "at least 0" in capsys.readouterr().err
    spec.write_text(text + "\noption min_robustness = -0.1\n", encoding="utf-8")
    assert main(["synth", str(spec)]) == 2
    assert "option min_robustness must be non-negative" in capsys.readouterr().err


def test_an_alternating_plan_labels_its_robustness(capsys, tmp_path):
    # exists a. forall b: the figure is against the universal traces shown, and 0 is proved over all.
    walker = ("system w\n  state x in [-5, 5]\n  input u in {-1, 0, 1}\n  next x = x + u\n  init x = 0\nend\n"
              "horizon 3\nformula exists a. forall b. G[0, 3] (b.x <= a.x + 3)\n")
    out = api.synth(api.loads(walker))
    assert out.status == "plan" and out.robustness_of == "samples" and out.robustness_floor == 0.0
    one = api.synth(api.loads(walker.replace("forall b. G[0, 3] (b.x <= a.x + 3)", "F[0, 3] (a.x >= 2)")))
    assert one.robustness_of == "plan" and one.robustness_floor is None


def test_an_alternating_plan_is_optimal_for_a_cost_and_not_for_robustness():
    walker = ("system w\n  state x in [-5, 5]\n  input u in {-1, 0, 1}\n  next x = x + u\n  init x = 0\nend\n"
              "horizon 3\nformula exists a. forall b. G[0, 3] (b.x <= a.x + 3)\n")
    cost = api.synth(api.loads(walker + "minimize effort(a)\n"))
    # Every plan works here (b gains at most 3 on a), so the cheapest stands still: effort 0.
    assert cost.status == "plan" and cost.optimal and cost.objective == pytest.approx(0.0)
    rob = api.synth(api.loads(walker + "maximize robustness\n"))
    assert rob.status == "plan" and rob.optimal is False
