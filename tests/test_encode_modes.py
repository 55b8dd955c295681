"""The encoder's typed mode: exact, linearised around a reference, or the sound relaxation.

The mode decides what the MILP is and whether its infeasibility is a proof; the planner
hands a MILP whose infeasibility proves something to the solver in its sound solver form,
and a linearised step's as it is.
"""

from __future__ import annotations

import numpy as np
import pytest

from hypercheck import api
from hypercheck.semantics.simulate import rollout
from hypercheck.solve import backends
from hypercheck.solve.encode import EXACT, Linearised, Margins, NeedsLinearisation, Reference, Relaxed, encode
from hypercheck.solve.limits import Limits
from hypercheck.solve.plan import Planner
from hypercheck.solve.strategies.linearisation import nonlinear
from hypercheck.solve.strategies.relaxation import relaxed
from hypercheck.solve.problem import Decision, Instance, Problem, Tie
from systems import system_of

UNICYCLE = system_of("specs/paper/pre_opacity.hstl") + "horizon 6\nformula exists a. F[6, 6] (a.px >= 2)\n"


def _problem(ties=()) -> Problem:
    spec = api.loads(UNICYCLE)
    return Problem(spec, spec.body, 1, (Instance((Decision(0),)),), ties=ties)


def _reference(problem: Problem) -> Reference:
    spec = problem.spec
    u = np.full((1, spec.horizon, 2), 0.3)
    x0 = np.array([spec.system.init.lo])
    return Reference(np.stack([t.states for t in rollout(spec.system, x0, u)]), u)


def test_only_a_linearised_mode_proves_nothing():
    assert EXACT.proves and Relaxed().proves
    assert not Linearised(_reference(_problem())).proves


def test_nonlinear_dynamics_need_a_mode_that_handles_them():
    p = _problem()
    with pytest.raises(NeedsLinearisation):
        encode(p)  # exact, the default
    lin = encode(p, mode=Linearised(_reference(p)), margins=Margins("shared", 0.0))
    rel = encode(p, mode=Relaxed(), margins=Margins("shared", 0.0))
    assert lin.milp.size()["variables"] > 0 and rel.milp.size()["variables"] > 0
    assert rel.nodes and not lin.nodes  # the relaxation keeps its refinement nodes; a linearisation has none


def test_a_relaxation_refuses_ties():
    tied = Problem(_problem().spec, _problem().body, 2, (Instance((Decision(0),)),), ties=(Tie(1, 0, 2),))
    with pytest.raises(ValueError, match="no ties"):
        encode(tied, mode=Relaxed())


def test_the_planner_hands_over_a_proving_milp_in_its_solver_form_and_a_linearised_one_as_it_is(monkeypatch):
    p = _problem()
    planner = Planner(p, Limits.of(p.spec.options), backends.get(), seeding=False)
    seen = []
    real = Planner.backend_solve

    def spy(self, enc, hint, *, exact=True, limits=None):
        seen.append(exact)
        return real(self, enc, hint, exact=exact, limits=limits)

    monkeypatch.setattr(Planner, "backend_solve", spy)
    nonlinear(planner, 5)
    assert seen and not any(seen)  # every step of the linearisation: raw
    seen.clear()
    relaxed(planner)
    assert seen and all(seen)  # every relaxation solve: the sound solver form
