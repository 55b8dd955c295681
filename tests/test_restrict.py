"""Premise-time fixing, non-vacuous strengthening and ties: each is a restriction of the body.

The restriction of ``G[lo, hi](P -> Q)`` at premise times ``S`` must imply the
guard for every ``S`` (soundness), and be equivalent to it when ``S`` is read
off the leader's own trace.  Checked on random formulas of that shape over
every pair of traces of small integer systems (brute force), with the monitor.
"""

from __future__ import annotations

import random

import numpy as np
import pytest

from hypercheck import api
from hypercheck import core as C
from hypercheck.semantics.monitor import satisfaction
from hypercheck.solve.restrict import conjuncts, equal_to, guards, nonvacuous, premise_times, restrict, restricted
from systems import SYSTEMS, FormulaGen, all_traces


def _guard_specs(n: int, seed: int):
    rng = random.Random(seed)
    out = []
    for i in range(n):
        name = rng.choice(["walk", "fenced", "jumpy"])
        text, states, dim = SYSTEMS[name]
        horizon = rng.choice([3, 4])
        lo = rng.randint(0, 1)
        hi = rng.randint(lo, 2)
        budget = horizon - hi
        premise = FormulaGen(rng, ["a"], states, dim, budget).formula(budget, rng.randint(1, 3))
        consequent = FormulaGen(rng, ["a", "b"], states, dim, budget).formula(budget, rng.randint(1, 4))
        task = FormulaGen(rng, ["a"], states, dim, horizon).formula(horizon, 2)
        # (F[0, 0] keeps the task from being a top-level implication itself.)
        formula = f"F[0, 0] ({task}) & G[{lo}, {hi}] (({premise}) -> ({consequent}))"
        out.append(pytest.param(text + f"horizon {horizon}\ntolerance 0.5\nformula exists a. exists b. {formula}\n",
                                id=f"{i}-{name}"))
    return out


def _pairs(spec):
    traces = all_traces(spec)
    n = len(traces)
    ia, ib = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    return traces, traces[ia.ravel()], traces[ib.ravel()]


@pytest.mark.parametrize("text", _guard_specs(60, 20261215))
def test_the_restriction_implies_the_guard_and_equals_it_at_the_leaders_own_premise_times(text):
    spec = api.loads(text)
    gs = guards(spec.body, 0)
    assert len(gs) == 1, "the generated body has one guard on a"
    g = gs[0]
    original = conjuncts(spec.body)[g.conjunct]
    traces, A, B = _pairs(spec)
    truth = satisfaction(original, [A, B])[:, 0]
    rng = np.random.default_rng(0)
    window = list(range(g.lo, g.hi + 1))
    # Any premise times: the restriction implies the guard on every pair of traces.
    for _ in range(6):
        S = tuple(t for t in window if rng.random() < 0.5)
        holds = satisfaction(restricted(g, S), [A, B])[:, 0]
        assert not (holds & ~truth).any(), f"restriction at {S} holds where the guard does not"
    # The premise times of the leader's own trace: the restriction is the guard, for that leader.
    for k, xa in enumerate(traces):
        S = premise_times(g, 0, xa)
        assert S is not None
        sig = [np.broadcast_to(xa, traces.shape), traces]
        assert np.array_equal(satisfaction(restricted(g, S), sig)[:, 0], satisfaction(original, sig)[:, 0])
    # restrict() replaces that conjunct only, so the whole body is restricted the same way.
    S = premise_times(g, 0, traces[0])
    body = restrict(spec.body, {g.conjunct: S})
    assert not (satisfaction(body, [A, B])[:, 0] & ~satisfaction(spec.body, [A, B])[:, 0]).any()


@pytest.mark.parametrize("text", _guard_specs(30, 7))
def test_the_non_vacuous_body_implies_the_body_and_fires_every_premise(text):
    spec = api.loads(text)
    body, added = nonvacuous(spec.body, frozenset({0, 1}))
    assert added == 1
    g = guards(spec.body)[0]
    _, A, B = _pairs(spec)
    strong = satisfaction(body, [A, B])[:, 0]
    assert not (strong & ~satisfaction(spec.body, [A, B])[:, 0]).any()
    fired = satisfaction(C.Eventually(g.lo, g.hi, g.premise), [A, B])[:, 0]
    assert np.array_equal(strong, satisfaction(spec.body, [A, B])[:, 0] & fired)


@pytest.mark.parametrize("text", _guard_specs(30, 11))
def test_the_latest_premise_body_restricts_the_non_vacuous_one(text):
    # The engine's first try for a linearised solve: the premise at the guard's last time.
    spec = api.loads(text)
    body, _ = nonvacuous(spec.body, frozenset({0, 1}))
    latest, added = nonvacuous(spec.body, frozenset({0, 1}), latest=True)
    assert added == 1
    g = guards(spec.body)[0]
    _, A, B = _pairs(spec)
    strong = satisfaction(latest, [A, B])[:, 0]
    assert not (strong & ~satisfaction(body, [A, B])[:, 0]).any()
    at_hi = satisfaction(C.Eventually(g.hi, g.hi, g.premise), [A, B])[:, 0]
    assert np.array_equal(strong, satisfaction(spec.body, [A, B])[:, 0] & at_hi)


def test_non_vacuous_leaves_premises_over_later_traces_alone():
    text = SYSTEMS["walk"][0] + ("horizon 3\nformula exists a. forall b. (b.x >= 1 -> a.x >= 1) &"
                                 " G[0, 1] (a.x >= 1 -> F[0, 1] (a.x <= 0))\n")
    spec = api.loads(text)
    body, added = nonvacuous(spec.body, frozenset({0}))
    assert added == 1  # the second implication's premise is over a; the first one's is over b
    assert isinstance(body, C.And) and body.args[-1] == C.Eventually(0, 1, guards(spec.body)[1].premise)


def test_equalities_in_the_consequent_relate_traces_transitively():
    text = SYSTEMS["plane"][0] + ("horizon 2\ntolerance 0.1\nformula exists a. exists b. exists c. exists d."
                                  " G[0, 1] (a.x >= 1 -> (a.p == b.p == c.p & d.x <= 0))\n")
    g = guards(api.loads(text).body, 0)[0]
    assert equal_to(g.consequent, 0) == {1, 2}
