"""The planning portfolio: each strategy accepts what it should, and the portfolio keeps its order and fallbacks.

The strategies' own decisions are tested where they are exercised end to end (test_plan,
test_relax, test_cegis, test_ties); here each Planner method is replaced by a recorder with a
canned answer, so what is tested is only which runs, in what order, and what is returned.
"""

from __future__ import annotations

import numpy as np
import pytest

from hypercheck import api
from hypercheck.solve import backends, portfolio
from hypercheck.solve.limits import Limits
from hypercheck.solve.answer import Answer
from hypercheck.solve.plan import Planner, instances_of
from hypercheck.solve.portfolio import EXACT, LEADER, LINEARISATION, RELAXATION, decide, order
from hypercheck.solve.problem import Problem
from hypercheck.solve.strategies import exact, leader, linearisation, relaxation

from systems import SYSTEMS, all_traces
from hypercheck.solve.verdict import Truth as S

UNICYCLE = """
system unicycle
  state px in [0, 10], py in [0, 10], th in [-pi, pi]
  input v in [0, 1], om in [-pi/15, pi/15]
  next px = px + 0.5 * v * cos(th)
  next py = py + 0.5 * v * sin(th)
  next th = th + 0.5 * om
  init px = 0.5, py = 6.5, th = pi/4
end
horizon 6
formula exists a. F[0, 6] (a.px >= 1)
"""
WALK = SYSTEMS["walk"][0] + "horizon 3\nformula exists a. F[0, 3] (a.x >= 1.5)\n"


def _planner(text: str, *, prove_first: bool = False, seeding: bool = True, restriction: bool = False) -> Planner:
    spec = api.loads(text)
    n, insts = instances_of(spec, None)
    problem = Problem(spec, spec.body, n, insts, prove_first=prove_first, restriction=restriction)
    return Planner(problem, Limits.of(spec.options), backends.get(), seeding=seeding)


def _outcome(truth: S) -> Answer:
    return Answer(truth=truth, exact=truth is not S.UNKNOWN, reasons=(f"canned {truth.value}",))


_STRATEGY_FUNCTIONS = {"linear": (exact, "linear"), "relaxed": (relaxation, "relaxed"),
                       "by_leader": (leader, "by_leader"), "nonlinear": (linearisation, "nonlinear")}


@pytest.fixture
def script(monkeypatch):
    """Replace the strategies' functions by recorders returning ``answers[name]``; the calls, in order."""
    def install(planner: Planner, answers: dict[str, object]) -> list[str]:
        calls: list[str] = []

        def recorder(name):
            def run(pl, *_args, **_kw):
                assert pl is planner  # every strategy decides the planner's own problem
                calls.append(name)
                if name == "relaxed" and answers.get("relaxed") is None:
                    planner.relaxed_inputs = np.zeros((1, 6, 2))
                    planner.relax_note = "canned: the relaxation decided nothing"
                return answers.get(name)
            return run

        for name, (module, attr) in _STRATEGY_FUNCTIONS.items():
            monkeypatch.setattr(module, attr, recorder(name))
        return calls
    return install


def test_each_strategy_accepts_only_its_dynamics():
    linear, nonlinear = _planner(WALK), _planner(UNICYCLE)
    assert EXACT.accepts(linear) and not EXACT.accepts(nonlinear)
    for strategy in (RELAXATION, LEADER, LINEARISATION):
        assert strategy.accepts(nonlinear) and not strategy.accepts(linear)
    assert not LEADER.accepts(_planner(UNICYCLE, seeding=False))  # a sub-planner is never seeded


def test_the_order_is_exact_or_search_then_proof_or_proof_first():
    assert order(_planner(WALK)) == ((EXACT,), ())
    assert order(_planner(UNICYCLE)) == ((LEADER, LINEARISATION), (RELAXATION,))
    assert order(_planner(UNICYCLE, prove_first=True)) == ((RELAXATION, LEADER, LINEARISATION), ())
    assert order(_planner(UNICYCLE, restriction=True)) == ((LEADER, LINEARISATION), ())


def test_a_restriction_without_a_plan_seeks_no_proof(script):
    # Its caller falls back to the whole body: a proof that the restriction has no plan is thrown away.
    p = _planner(UNICYCLE, restriction=True)
    calls = script(p, {"by_leader": None, "nonlinear": _outcome(S.UNKNOWN), "relaxed": _outcome(S.UNSAT)})
    assert decide(p).truth is S.UNKNOWN and calls == ["by_leader", "nonlinear"]


def test_linear_dynamics_take_the_exact_milp_alone(script):
    p = _planner(WALK)
    calls = script(p, {"linear": _outcome(S.UNSAT)})
    assert decide(p).truth is S.UNSAT and calls == ["linear"]


def test_a_plan_from_the_search_ends_it_without_the_relaxation(script):
    p = _planner(UNICYCLE)
    calls = script(p, {"by_leader": None, "nonlinear": _outcome(S.SAT)})
    assert decide(p).truth is S.SAT and calls == ["by_leader", "nonlinear"]
    p = _planner(UNICYCLE)
    calls = script(p, {"by_leader": _outcome(S.SAT)})
    assert decide(p).truth is S.SAT and calls == ["by_leader"]


def test_a_search_without_a_plan_falls_back_to_the_relaxations_proof(script):
    p = _planner(UNICYCLE)
    calls = script(p, {"by_leader": None, "nonlinear": _outcome(S.UNKNOWN), "relaxed": _outcome(S.UNSAT)})
    assert decide(p).truth is S.UNSAT and calls == ["by_leader", "nonlinear", "relaxed"]


def test_when_nothing_proves_the_search_answers_and_says_why_the_relaxation_did_not(script):
    p = _planner(UNICYCLE)
    calls = script(p, {"by_leader": _outcome(S.UNKNOWN), "relaxed": None})
    out = decide(p)
    assert calls == ["by_leader", "relaxed"]  # leader first answered: no joint linearisation after it
    assert out.truth is S.UNKNOWN and out.relaxation == "canned: the relaxation decided nothing"


def test_a_counterexample_search_tries_the_proof_first_and_starts_from_its_inputs(script):
    p = _planner(UNICYCLE, prove_first=True)
    calls = script(p, {"relaxed": _outcome(S.UNSAT)})
    assert decide(p).truth is S.UNSAT and calls == ["relaxed"]
    p = _planner(UNICYCLE, prove_first=True)
    calls = script(p, {"relaxed": None, "by_leader": None, "nonlinear": _outcome(S.UNKNOWN)})
    out = decide(p)
    assert calls == ["relaxed", "by_leader", "nonlinear"]  # no second relaxation after the search
    assert p.start is not None and p.start.shape == (1, 6, 2)  # the relaxation's inputs
    assert out.relaxation == "canned: the relaxation decided nothing"


def test_an_unseeded_planner_skips_leader_first(script):
    p = _planner(UNICYCLE, seeding=False)
    calls = script(p, {"nonlinear": _outcome(S.SAT), "by_leader": _outcome(S.UNSAT)})
    assert decide(p).truth is S.SAT and calls == ["nonlinear"]


@pytest.mark.parametrize("text, truth", [(WALK, S.SAT), (UNICYCLE, S.SAT),
                                         (WALK.replace(">= 1.5", ">= 3.5"), S.UNSAT)])
def test_the_portfolio_decides_real_problems(text, truth):
    spec = api.loads(text)
    out = portfolio.solve_plan(spec)
    assert out.truth is truth
    if truth is S.SAT:
        assert out.judged.satisfied  # re-simulated and re-checked by the monitor


# Two unicycles with a guard on the first (leader first accepts it): whenever a is right of 1, b is too
# (within the next two steps), and both must end right of 1.2. Leader first plans a alone, then b.
GUARDED = UNICYCLE.replace("formula exists a. F[0, 6] (a.px >= 1)",
                           "formula exists a. exists b. G[0, 4] ((a.px >= 1) -> F[0, 2] (b.px >= 1))"
                           " & F[0, 6] (a.px >= 1.2) & F[0, 6] (b.px >= 1.2)")


def _independently_satisfied(spec, out) -> bool:
    """The plan's inputs rolled out again and judged by the monitor, apart from the planner's own judgement."""
    sim = api.simulate(spec, out.judged.inputs)
    return api.monitor(spec, np.asarray(sim.traces.values)).satisfied


@pytest.mark.parametrize("strategy, text", [(EXACT, WALK), (RELAXATION, UNICYCLE), (LINEARISATION, UNICYCLE),
                                            (LEADER, GUARDED)])
def test_each_strategy_alone_plans_a_problem_it_accepts(strategy, text):
    p = _planner(text)
    assert strategy.accepts(p)
    out = strategy.run(p)
    assert out is not None and out.truth is S.SAT and out.exact and out.judged.satisfied, out
    assert _independently_satisfied(p.problem.spec, out)


def test_the_exact_milp_alone_proves_what_brute_force_confirms():
    text = WALK.replace(">= 1.5", ">= 3.5")  # three steps of at most 1 from 0: never 3.5
    p = _planner(text)
    out = EXACT.run(p)
    assert out.truth is S.UNSAT and out.exact
    assert (all_traces(p.problem.spec)[:, :, 0] < 3.5).all()
