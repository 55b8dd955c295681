"""--confirm: SCIP, an independent second solver, must agree before an infeasibility becomes a proof."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from systems import SYSTEMS, FormulaGen, all_traces

from hypercheck import api
from hypercheck.cli import main
from hypercheck.semantics.monitor import evaluate_trace_set
from hypercheck.solve import backends
from hypercheck.solve.backends import MILPResult, SolverBackend, SolveStatus
from hypercheck.solve.engine import model_check, synthesise
from hypercheck.solve.limits import Limits
import lanes

pytest.importorskip("pyscipopt")
ROOT = Path(__file__).resolve().parent.parent


class Liar(SolverBackend):
    """HiGHS, except that it answers 'infeasible' to every MILP (a fault injected into the primary solver)."""

    name = "liar"

    def solve(self, problem, limits, *, hint=None):
        return MILPResult(SolveStatus.INFEASIBLE, None, None, None, None, 0.0, "injected fault", None)

    def feasible_point(self, A, b, lo, hi):
        return backends.get("highs").feasible_point(A, b, lo, hi)


def test_a_lying_solver_is_caught_by_the_second_opinion():
    spec = api.load(ROOT / "specs/stlpy/reach_avoid.hstl")
    # Without a second solver the fault becomes a wrong proof: that is what --confirm is for.
    fooled = synthesise(spec, Limits.of(spec.options), Liar())
    assert fooled.status == "infeasible" and fooled.certainty == "proved"
    out = synthesise(spec, Limits.of(spec.options, confirm="scip"), Liar())
    assert out.status == "unknown" and "disagree" in out.message, out.message
    assert "liar says infeasible" in out.message and "scip says optimal" in out.message
    check = model_check(spec, Limits.of(spec.options, confirm="scip"), Liar())
    assert check.verdict == "unknown"


def _cases(n: int):
    import random

    rng = random.Random(77)
    out = []
    for i in range(n):
        name = rng.choice(["walk", "fenced", "jumpy"])
        text, states, dim = SYSTEMS[name]
        body = FormulaGen(rng, ["a", "b"], states, dim, 3).formula(3, rng.randint(1, 4))
        prefix = rng.choice(["exists a. forall b.", "forall a. exists b.", "forall a. forall b."])
        out.append(pytest.param(text + f"horizon 3\ntolerance 0.5\nformula {prefix} {body}\n", id=f"{i}-{name}"))
    return out


@pytest.mark.family
@pytest.mark.parametrize("text", lanes.family(_cases(30), "test_confirmed_verdicts_agree_with_brute_force"))
def test_confirmed_verdicts_agree_with_brute_force(text):
    spec = api.loads(text)
    truth = evaluate_trace_set(spec.prefix, spec.body, all_traces(spec))
    out = api.verify(spec, confirm=True)
    assert out.verdict == ("holds" if truth.satisfied else "violated"), out.message


def test_confirm_is_a_flag_and_an_option(tmp_path, capsys):
    spec = tmp_path / "s.hstl"
    text = SYSTEMS["walk"][0] + "horizon 3\nformula forall a. G[0, 3] (a.x <= 3.5)\n"
    spec.write_text(text, encoding="utf-8")
    assert main(["verify", str(spec), "--json", "--confirm"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["certainty"] == "proved" and "confirmed by scip" in doc["message"]
    spec.write_text(text + "option confirm = scip\n", encoding="utf-8")
    assert main(["verify", str(spec), "--json"]) == 0
    assert "confirmed by scip" in json.loads(capsys.readouterr().out)["message"]
    spec.write_text(text + "option confirm = gurobi\n", encoding="utf-8")
    assert main(["verify", str(spec)]) == 2
    assert "option confirm must be one of: off, scip" in capsys.readouterr().err


def test_an_exact_solve_with_a_start_is_still_confirmed():
    # A CEGIS re-solve passes a start alone: its 'infeasible' is a proof, so it needs the second
    # opinion like any other; only hints that may stop early (linearised steps) skip it.
    from hypercheck.solve.backends import Hint, Confirmed

    spec = api.load(ROOT / "specs/stlpy/reach_avoid.hstl")
    from hypercheck.solve.encode import encode
    from hypercheck.solve.plan import instances_of
    from hypercheck.solve.problem import Problem

    n, insts = instances_of(spec, None)
    milp = encode(Problem(spec, spec.body, n, insts)).milp
    both = Confirmed(Liar(), backends.get("highs"))
    start = Hint(start=np.full(milp.n_vars, np.nan))
    assert both.solve(milp, Limits.of(spec.options), hint=start).status is SolveStatus.DISAGREED
    linearised = Hint(start=None, target=0.0, abs_gap=1e-3)
    assert both.solve(milp, Limits.of(spec.options), hint=linearised).status is SolveStatus.INFEASIBLE


def test_confirm_says_which_infeasibilities_no_solver_saw():
    """Of the proofs checked under --confirm, many were the encoder's "infeasible by bounds", which SCIP never
    saw, while the docs said every infeasibility was solved again by SCIP. The message now says so."""
    walk = ("system walk\n  state x in [0, 10]\n  input u in [-1, 1]\n  next x = x + u\n  init x = 0\nend\n"
            "horizon 3\n")
    by_bounds = api.loads(walk + "formula exists a. G[0, 3] (a.x >= 5)\n")  # x >= 5 at t = 0: the bounds say no
    out = synthesise(by_bounds, Limits.of(by_bounds.options, confirm="scip"), backends.get("highs"))
    assert out.status == "infeasible" and out.solves[0].status.value == "infeasible by bounds"
    assert "found from the variables' bounds by the encoder, with no solver to confirm it" in out.message
    assert "confirmed by scip" not in out.message
    solved = api.loads(walk + "formula exists a. F[0, 3] (a.x >= 5)\n")  # a MILP decides it, and SCIP again
    out = synthesise(solved, Limits.of(solved.options, confirm="scip"), backends.get("highs"))
    assert out.status == "infeasible" and "each infeasibility confirmed by scip: 1 MILP" in out.message
    assert "no solver to confirm" not in out.message
