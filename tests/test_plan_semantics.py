"""What a plan is worth on true traces (semantics/plans.py), against hand-computed values on a walker."""

from __future__ import annotations

import numpy as np
import pytest

from hypercheck import api
from hypercheck.semantics.plans import judge
from hypercheck.semantics.traces import Trace
from systems import SYSTEMS

SPEC = api.loads(SYSTEMS["walk"][0] + "horizon 3\nformula exists a. exists b. F[0, 3] (a.x - b.x >= 1)\n"
                 "minimize effort(a)\n")


def _walk(inputs) -> Trace:
    u = np.array(inputs, dtype=float)[:, None]
    return Trace(u, np.zeros(1), np.concatenate([[0.0], np.cumsum(u[:, 0])])[:, None])


def test_the_least_copy_decides_and_every_copy_must_hold():
    a = _walk([1, 1, 1])  # x: 0 1 2 3
    b1, b2 = _walk([0, 0, 0]), _walk([1, 1, 1])  # a - b reaches 3 against b1, never 1 against b2
    j = judge(SPEC.system, SPEC.body, SPEC.objective, [a],
              [[a.states, b1.states], [a.states, b2.states]], {0: a}, {})
    # Robustness of F[0, 3] (a.x - b.x >= 1): the best step's a.x - b.x - 1: 2 against b1, -1 against b2.
    assert j.robustness == pytest.approx(-1.0) and not j.satisfied
    alone = judge(SPEC.system, SPEC.body, SPEC.objective, [a], [[a.states, b1.states]], {0: a}, {})
    assert alone.robustness == pytest.approx(2.0) and alone.satisfied
    assert alone.cost == pytest.approx(3.0)  # effort(a): the sum of |u| over the steps


def test_traces_the_system_cannot_make_never_satisfy():
    # The walker's inputs are -1, 0 or 1: a step of 2 is no trace of it, however robust the states.
    bad = _walk([1, 1, 2])
    b = _walk([0, 0, 0])
    j = judge(SPEC.system, SPEC.body, SPEC.objective, [bad], [[bad.states, b.states]], {0: bad}, {})
    assert j.robustness == pytest.approx(3.0) and not j.satisfied
