"""The MILP backends: explicit status maps, a second opinion before 'infeasible', hints that never fake optimality."""

from __future__ import annotations

import highspy
import numpy as np
import pytest

from hypercheck import api
from hypercheck.solve import backends
from hypercheck.solve.backends import Hint, SolveStatus
from hypercheck.solve.backends.highs import Highs, _status_map
from hypercheck.solve.encode import Linearised, Margins, encode
from hypercheck.errors import SolverError
from hypercheck.solve.limits import Limits
from hypercheck.solve.plan import instances_of
from hypercheck.solve.verdict import RecordStatus
from hypercheck.solve.problem import Problem
from systems import ROOT, double_integrator


def _reach_avoid(T: int = 10):
    spec = api.loads(double_integrator() + f"horizon {T}\nregion G = box(pos: [7, 8] x [8, 9])\n"
                     "region O = box(pos: [3, 5] x [4, 6])\n"
                     f"formula exists a. G[0, {T}] (a.pos not in O) & F[0, {T}] (a.pos in G)\nmaximize robustness\n")
    n, inst = instances_of(spec, {})
    return spec, encode(Problem(spec, spec.body, n, inst), margins=Margins("shared")).milp


def test_every_highs_model_status_is_mapped_or_refused():
    table = _status_map()
    for name in dir(highspy.HighsModelStatus):
        if not name.startswith("k"):
            continue
        status = getattr(highspy.HighsModelStatus, name)
        if status in table:
            continue
        # What is left is no answer at all: the backend must refuse it, not guess.
        assert name in ("kNotset", "kLoadError", "kModelError", "kModelEmpty", "kUnknown"), name
    assert table[highspy.HighsModelStatus.kTimeLimit] is SolveStatus.TIME_LIMIT
    assert table[highspy.HighsModelStatus.kUnboundedOrInfeasible] is not SolveStatus.INFEASIBLE
    assert table[highspy.HighsModelStatus.kObjectiveTarget] is SolveStatus.TARGET


def test_every_solve_status_has_its_record_status_with_the_same_text():
    # A solve record shows the solver's status as it is (reports and JSON); the two extra records say no solver ran.
    for s in SolveStatus:
        assert RecordStatus.of(s).value == s.value
    extra = {r.value for r in RecordStatus} - {s.value for s in SolveStatus}
    assert extra == {"infeasible by bounds", "not built"}


def test_both_backends_give_the_same_optimum(solver):
    spec, milp = _reach_avoid()
    res = backends.get(solver).solve(milp, Limits.of(spec.options))
    assert res.status is SolveStatus.OPTIMAL
    assert res.objective == pytest.approx(-0.5, abs=1e-6)  # stlpy's ReachAvoid optimum
    assert res.bound == pytest.approx(res.objective, abs=1e-3)


def test_a_target_stops_early_and_is_not_called_optimal():
    spec, milp = _reach_avoid(20)
    res = Highs().solve(milp, Limits.of(spec.options), hint=Hint(target=-0.01))
    # Stopped at the target (the optimum is -0.5): reported as TARGET, with a solution at least that good.
    assert res.status is SolveStatus.TARGET
    assert res.x is not None and res.objective <= -0.01 + 1e-9


def test_a_light_step_drops_presolve_and_restarts_only_when_it_may_stop_early(monkeypatch):
    spec, milp = _reach_avoid()
    seen = []
    model = Highs._model

    def spy(self, *args):
        seen.append(dict(args[-1]))
        return model(self, *args)

    monkeypatch.setattr(Highs, "_model", spy)
    light = Highs().solve(milp, Limits.of(spec.options), hint=Hint(abs_gap=1e-9, light=True))
    assert seen[-1].get("presolve") == "off" and seen[-1].get("mip_allow_restart") is False
    # Its answer is still a checked optimum of the same MILP (HiGHS accepted the options).
    assert light.status is SolveStatus.OPTIMAL and light.objective == pytest.approx(-0.5, abs=1e-6)
    # A hint that only starts the search keeps the solve exact: light is ignored there.
    Highs().solve(milp, Limits.of(spec.options), hint=Hint(light=True))
    assert "presolve" not in seen[-1] and "mip_allow_restart" not in seen[-1]


def test_a_start_from_a_previous_solution_is_used_and_checked():
    spec, milp = _reach_avoid()
    b = Highs()
    first = b.solve(milp, Limits.of(spec.options))
    again = b.solve(milp, Limits.of(spec.options), hint=Hint(start=first.x))
    assert again.status is SolveStatus.OPTIMAL and again.objective == pytest.approx(first.objective, abs=1e-7)
    # A start of the wrong length is ignored, not misread.
    third = b.solve(milp, Limits.of(spec.options), hint=Hint(start=np.zeros(3)))
    assert third.status is SolveStatus.OPTIMAL and third.objective == pytest.approx(first.objective, abs=1e-7)


def test_highs_infeasible_needs_a_second_opinion(monkeypatch):
    # A first 'infeasible' (with presolve) that the presolve-off solve contradicts is not reported.
    spec, milp = _reach_avoid()
    b = Highs()
    real = b._status
    calls = []

    def flaky(h):
        calls.append(h.getOptions().presolve)
        return SolveStatus.INFEASIBLE if len(calls) == 1 else real(h)

    monkeypatch.setattr(b, "_status", flaky)
    res = b.solve(milp, Limits.of(spec.options))
    assert len(calls) == 2 and calls[1] == "off"
    assert res.status is SolveStatus.OPTIMAL and res.x is not None


def test_a_time_limit_is_never_infeasibility():
    # The 3-anonymity MILP of the paper (before its premises are fixed) does not solve in 0.05 s.
    spec = api.load("specs/paper/anonymity3.hstl")
    from hypercheck.solve.encode import Reference
    from hypercheck.semantics.simulate import rollout

    n, inst = instances_of(spec, {})
    u = np.full((n, spec.horizon, 2), 0.5)
    x0 = np.tile(np.array(spec.system.init.lo), (n, 1))
    traces = rollout(spec.system, x0, u)
    ref = Reference(np.stack([t.states for t in traces]), u)
    milp = encode(Problem(spec, spec.body, n, inst), mode=Linearised(ref), margins=Margins("shared")).milp
    res = Highs().solve(milp, Limits.of(spec.options, time_limit=0.05))
    assert res.status is SolveStatus.TIME_LIMIT


def test_highs_works_after_another_highs_in_the_process_started_its_threads():
    # HiGHS keeps one thread scheduler per process; a user's own highspy code (or a library)
    # that starts it with 2 threads made every later 'threads = 1' model fail with no status.
    other = highspy.Highs()
    other.setOptionValue("output_flag", False)
    other.setOptionValue("threads", 2)
    other.addVar(0.0, 1.0)
    other.run()
    out = api.synth(api.load(ROOT / "specs/stlpy/reach_avoid.hstl"), solver="highs")
    assert out.status == "plan" and out.robustness == pytest.approx(0.5, abs=1e-6)


class _Failing(backends.SolverBackend):
    """A backend whose solver raises what a broken install or a bad model makes it raise."""

    name = "failing"

    def __init__(self, exc: Exception):
        self.exc = exc

    def solve(self, problem, limits, *, hint=None):
        raise self.exc

    def feasible_point(self, A, b, lo, hi):
        return backends.get("highs").feasible_point(A, b, lo, hi)


@pytest.mark.parametrize("exc", [ValueError("bounds must be finite"), RuntimeError("solver crashed"),
                                 SolverError("unexpected solver status 7")])
def test_a_failing_solver_leaves_the_api_as_one_solver_error(exc):
    from hypercheck.solve import engine

    spec = api.load("specs/stlpy/reach_avoid.hstl")
    for run in (engine.synthesise, engine.model_check):
        with pytest.raises(SolverError) as info:
            run(spec, Limits.of(spec.options), _Failing(exc))
        assert str(exc) in info.value.message


def test_a_failing_solver_ends_the_command_unknown_with_the_cause(monkeypatch, capsys):
    import json

    from hypercheck.cli import main

    def broken(self, problem, limits, *, hint=None):
        raise ValueError("invalid option value")

    monkeypatch.setattr(Highs, "solve", broken)
    assert main(["verify", "specs/stlpy/reach_avoid.hstl", "--json"]) == 3
    out, err = capsys.readouterr()
    assert "unknown: the highs solver failed: ValueError: invalid option value" in err
    doc = json.loads(out)
    assert doc["exit_code"] == 3 and doc["errors"][0]["kind"] == "solver"


def test_a_partial_start_hands_highs_only_its_known_integers(monkeypatch):
    # NaN marks what a start does not know (a CEGIS re-solve knows the earlier instances only):
    # HiGHS gets the known integer entries as an index subset, and the optimum does not move.
    spec, milp = _reach_avoid()
    first = Highs().solve(milp, Limits.of(spec.options))
    calls = []

    class Spy(highspy.Highs):
        def setSolution(self, *args):
            calls.append(args)
            return super().setSolution(*args)

    monkeypatch.setattr(highspy, "Highs", Spy)
    ints = np.flatnonzero(milp.integrality)
    start = np.full(milp.n_vars, np.nan)
    start[ints[: len(ints) // 2]] = first.x[ints[: len(ints) // 2]]
    start[np.flatnonzero(milp.integrality == 0)[:5]] = 0.0  # known continuous values: not handed over
    res = Highs().solve(milp, Limits.of(spec.options), hint=Hint(start=start))
    assert res.status is SolveStatus.OPTIMAL and res.objective == pytest.approx(first.objective, abs=1e-7)
    (n, idx, vals), = calls
    assert n == len(ints) // 2 and list(idx) == list(ints[: len(ints) // 2])
    assert np.array_equal(vals, np.round(first.x[idx]))
    # A partial start that contradicts the optimum (every known binary flipped) changes nothing either.
    start[ints[: len(ints) // 2]] = 1 - np.round(first.x[ints[: len(ints) // 2]])
    again = Highs().solve(milp, Limits.of(spec.options), hint=Hint(start=start))
    assert again.status is SolveStatus.OPTIMAL and again.objective == pytest.approx(first.objective, abs=1e-7)


def test_an_optimum_reached_only_on_the_scaled_model_is_not_taken(monkeypatch):
    """scipy's HiGHS, once the model failed with and without presolve, is asked the model with its rows
    scaled; that path once called a plan of effort 8 optimal where one of effort 4 exists
    (tests/test_cegis.py, OPTIMUM_CASES). Its solution stays; its claim and bound go."""
    import scipy.sparse as sp

    from hypercheck import core as C
    from hypercheck.solve.backends import scipy_highs as mod
    from hypercheck.solve.limits import Limits
    from hypercheck.solve.milp import MILP

    # min x + y over integers, x + y >= 1.5, 0 <= x, y <= 3: optimum 2.
    problem = MILP(c=np.array([1.0, 1.0]), c0=0.0, A=sp.csr_matrix([[1.0, 1.0]]), row_lo=np.array([1.5]),
                   row_hi=np.array([np.inf]), lb=np.zeros(2), ub=np.full(2, 3.0), integrality=np.ones(2, dtype=int))
    b, limits = mod.ScipyHighs(), Limits.of(C.Options())
    plain = b.solve(problem, limits)
    assert plain.status is SolveStatus.OPTIMAL and plain.objective == pytest.approx(2.0)
    real, calls = mod.optimize.milp, []

    def failing(fails):
        def milp(*args, **kw):
            calls.append(1)
            res = real(*args, **kw)
            if len(calls) <= fails:  # HiGHS's "Solve error" (scipy's status 4)
                res.status, res.x, res.fun = 4, None, None
            return res
        return milp

    monkeypatch.setattr(mod.optimize, "milp", failing(1))  # presolve off, unscaled, solves: taken
    res = b.solve(problem, limits)
    assert res.status is SolveStatus.OPTIMAL and res.bound == pytest.approx(2.0)
    calls.clear()
    monkeypatch.setattr(mod.optimize, "milp", failing(2))  # only the scaled model solves: not taken
    res = b.solve(problem, limits)
    assert res.status is SolveStatus.FEASIBLE and res.has_solution
    assert res.objective == pytest.approx(2.0) and res.bound is None and res.gap is None
    assert "optimality not taken" in res.message


@pytest.mark.parametrize("first,second,settle,answer", [
    ("infeasible", "infeasible", False, ("first", "infeasible")),  # both agree: a proof
    ("infeasible", "optimal", False, ("second", "optimal")),  # contradicted: the solution found is used
    ("infeasible", "time limit", False, ("second", "time limit")),  # not confirmed: never a proof
    ("numerical trouble", "infeasible", True, ("second", "infeasible")),  # settled by the second solve
    ("numerical trouble", "infeasible", False, ("first", "numerical trouble")),  # the plain backend retries numerics itself
    ("optimal", None, True, ("first", "optimal")),  # nothing to confirm: no second solve
])
def test_infeasible_stands_only_when_a_solve_without_presolve_says_it_too(first, second, settle, answer):
    from hypercheck.solve.backends.base import infeasible_twice

    calls = []

    def again():
        calls.append(1)
        return "second", SolveStatus(second)

    got = infeasible_twice(("first", SolveStatus(first)), again, settle_numerical=settle)
    assert (got[0], got[1].value) == answer
    assert len(calls) == (0 if second is None or (first == "numerical trouble" and not settle) else 1)
