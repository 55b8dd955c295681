"""Exact decisions at the boundary: a best robustness of exactly 0 decided by the Boolean semantics.

The brute-force agreement tests (``test_plan``, ``test_cegis``) cover random formulas
on integer systems, where nothing may stay unknown any more; these are the cases the
issue names, the real-valued ones, and the lattice condition itself.
"""

from __future__ import annotations

import pytest

from hypercheck import api
from hypercheck.solve.plan import instances_of
from hypercheck.solve.problem import Problem
from hypercheck.solve.strategies.exact import on_lattice

WALKER = "system w\n  state x in [-5, 5]\n  input u in {-1, 0, 1}\n  next x = x + u\n  init x = 0\nend\nhorizon 6\n"
DRIFT = "system d\n  state x in [-5, 5]\n  input u in [-1, 1]\n  next x = x + u\n  init x in [-1, 0]\nend\nhorizon 4\n"


@pytest.mark.parametrize("formula, verdict", [
    # The always-up run is above every b, with equality for b = a: holds, proved.
    ("exists a. forall b. G[0, 6] (b.x <= a.x)", "holds"),
    # b = a makes a.x > b.x false at every step: violated, proved.
    ("exists a. forall b. F[1, 6] (a.x > b.x)", "violated"),
    ("exists a. a.x > 0 & a.x <= 0", "violated"),
    ("exists a. G[0, 6] (a.x >= 0) & F[1, 6] (a.x > 2)", "holds"),
])
def test_the_walker_boundary_cases_are_proved(formula, verdict, solver):
    out = api.verify(api.loads(WALKER + f"formula {formula}\n"), solver=solver)
    assert out.verdict == verdict and out.certainty in ("proved", "witness"), out.message
    assert "-0" not in out.message


def test_a_boundary_plan_on_the_walker_is_marked_not_robust():
    out = api.synth(api.loads(WALKER + "formula exists a. G[0, 6] (a.x >= 0) & F[1, 6] (a.x > 2)\n"))
    assert out.status == "plan" and out.how == "boundary" and out.robustness == 0


@pytest.mark.parametrize("formula, verdict", [
    # The relaxed candidate's best robustness is 0 (a.x >= 0 forces a to start at 0); the
    # universal trace then refutes it with robustness -4.5, and the loop goes on to a proof.
    ("exists a. forall b. a.x >= 0 & G[0, 4] (b.x <= a.x - 4.5)", "violated"),
    ("exists a. forall b. a.x >= 0 & G[0, 4] (b.x <= a.x + 9)", "holds"),
    ("exists a. forall b. a.x > -1 & F[0, 4] (b.x <= a.x + 1)", "holds"),
])
def test_cegis_goes_on_from_a_boundary_candidate_on_real_states(formula, verdict, solver):
    out = api.verify(api.loads(DRIFT + f"formula {formula}\n"), solver=solver)
    assert out.verdict == verdict and out.certainty == "proved", (out.message, out.reasons)


def test_a_strict_predicate_at_zero_on_real_states_is_unknown_and_says_boundary():
    out = api.synth(api.loads(DRIFT + "formula exists a. a.x > 0\n"))
    assert out.status == "unknown" and "boundary" in out.message


def test_a_boolean_plan_on_real_states_is_a_plan():
    # Robustness 0 at best (a starts at 0 at the highest), but the formula holds as written.
    out = api.synth(api.loads(DRIFT + "formula exists a. a.x >= 0 & F[1, 4] (a.x > 1)\n"))
    assert out.status == "plan" and out.how == "boundary"
    assert out.traces[0][0, 0] >= 0 and (out.traces[0][1:, 0] > 1).any()


def _problem(text: str) -> Problem:
    spec = api.loads(text)
    n, insts = instances_of(spec, None)
    return Problem(spec, spec.body, n, insts)


@pytest.mark.parametrize("change, lattice", [
    ((), True),
    (("init x = 0", "init x in [-1, 0]"), False),  # a continuous start
    (("{-1, 0, 1}", "[-1, 1]"), False),  # a real input
    (("{-1, 0, 1}", "{-1, 0.5}"), False),  # a set with a non-integer value
    (("next x = x + u", "next x = 0.5 * x + u"), False),  # non-integer dynamics
    (("F[1, 6] (a.x > 2)", "F[1, 6] (a.x > 0.1)"), False),  # 0.1 is not dyadic
    (("F[1, 6] (a.x > 2)", "F[1, 6] (a.x > 0.25)"), True),  # 1/4 is
])
def test_the_lattice_condition(change, lattice):
    text = WALKER + "formula exists a. F[1, 6] (a.x > 2)\n"
    if change:
        text = text.replace(*change)
    assert on_lattice(_problem(text)) is lattice
