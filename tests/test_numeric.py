"""Numeric extremes and solver claims: overflow decides nothing, and a solver's answer is checked before it counts.

* legal magnitudes near the float range (bounds of 1e300, inputs of +-9e307, coefficients
  of 1e-300) must give the right verdict or an honest ``unknown``, never a wrong one, and no
  RuntimeWarning;
* a backend that claims an optimum with a wrong objective, or a solution that breaks a row
  or a bound, must not turn a satisfiable spec into a proof.

The reference is brute force: every input sequence of a small integer system, judged by the
monitor over the whole trace set (``tests/systems.py``).
"""

from __future__ import annotations

import itertools
import random
import warnings
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
from systems import FormulaGen, all_traces

from hypercheck import api
from hypercheck.core import QuantifierKind
from hypercheck.cli import main
from hypercheck.semantics.monitor import evaluate_trace_set
from hypercheck.solve import backends
from hypercheck.solve.backends import MILPResult, SolverBackend, SolveStatus
from hypercheck.solve.engine import model_check, synthesise
from hypercheck.solve.limits import Limits
from hypercheck.solve.milp import MILP
import lanes

ROOT = Path(__file__).resolve().parent.parent

WRONG_VERDICT = """
system s
  state x in [0, 10], y in [0, 10]
  input u in [-9e307, 9e307], w in [-1, 1]
  next x = x + u
  next y = y + w
  init x = 0, y = 0
end
horizon 1
formula exists a. F[0, 1] (a.y >= 1)
"""


# ---------------------------------------------------------------------------- the wrong verdict of issue 15


def test_an_input_bound_of_9e307_no_longer_turns_a_satisfiable_spec_into_a_proof(tmp_path, capsys):
    spec = api.loads(WRONG_VERDICT)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a RuntimeWarning would raise here
        check = api.verify(spec)
        plan = api.synth(spec)
    assert check.verdict == "holds", check.message
    assert plan.status == "plan", plan.message
    w = plan.inputs[0][:, 1]
    assert w[0] == pytest.approx(1.0)  # y = w >= 1 needs w = 1, the top of its range
    path = tmp_path / "s.hstl"
    path.write_text(WRONG_VERDICT, encoding="utf-8")
    for command in ("verify", "synth"):
        assert main([command, str(path), "-q"]) == 0
        err = capsys.readouterr().err
        assert "Warning" not in err and "overflow" not in err, err


def test_the_form_refuses_non_finite_data_and_names_it():
    def form(**kw):
        base = dict(c=np.array([1.0, 0.0]), c0=0.0, A=sp.csr_matrix(np.array([[1.0, 1.0]])),
                    row_lo=np.array([0.0]), row_hi=np.array([np.inf]), lb=np.array([0.0, -np.inf]),
                    ub=np.array([1.0, np.inf]), integrality=np.array([0, 0], dtype=np.int8))
        base.update(kw)
        return MILP(**base)

    assert form().defect() is None  # infinite bounds on their own side are 'no bound'
    assert "objective coefficient" in form(c=np.array([np.nan, 0.0])).defect()
    assert "row coefficient" in form(A=sp.csr_matrix(np.array([[np.inf, 1.0]]))).defect()
    assert "right-hand side" in form(row_lo=np.array([np.inf])).defect()
    assert "variable's bound" in form(lb=np.array([np.nan, 0.0])).defect()
    assert "variable's bound" in form(ub=np.array([1.0, -np.inf])).defect()
    assert "beyond what the solvers accept" in form(A=sp.csr_matrix(np.array([[1e20, 1.0]]))).defect()


def test_the_solver_form_drops_tiny_coefficients_as_a_relaxation():
    m = MILP(np.zeros(2), 0.0, sp.csr_matrix(np.array([[1e-300, 1.0]])), np.array([1.0]), np.array([1.0]),
             np.array([-10.0, -5.0]), np.array([10.0, 5.0]), np.zeros(2, dtype=np.int8))
    s = m.solver_form()
    assert s.A.nnz == 1 and s.A[0, 1] == 1.0
    # 1e-300 x can contribute at most 1e-299 over x in [-10, 10]: the row is widened by that,
    # which is below one ulp of 1, so by one ulp each way (rounded outward).
    assert s.row_lo[0] == np.nextafter(1.0, 0.0) and s.row_hi[0] == np.nextafter(1.0, 2.0)
    assert m.solver_form() is not m and MILP.solver_form(s) is s  # nothing tiny left: the form itself


def test_a_big_m_that_overflows_ends_unknown_with_the_reason(tmp_path, capsys):
    # x - y over bounds of +-1.7e308 has a range beyond the float range: its big-M is infinite.
    text = """
system s
  state x in [-1.7e308, 1.7e308], y in [-1.7e308, 1.7e308]
  input u in {-1, 0, 1}
  next x = x + u
  next y = y - u
  init x = 0, y = 0
end
horizon 2
formula exists a. F[0, 2] (a.x - a.y >= 3) | G[0, 2] (a.x >= 5)
"""
    path = tmp_path / "s.hstl"
    path.write_text(text, encoding="utf-8")
    code = main(["synth", str(path), "--json"])
    out = capsys.readouterr()
    assert "Warning" not in out.err
    truth = evaluate_trace_set(api.loads(text).prefix, api.loads(text).body, all_traces(api.loads(text))).satisfied
    assert truth  # u = 1 twice: x - y = 4
    # Either decided right (a plan) or unknown with the reason; never 'infeasible'.
    assert code in (0, 3), out.out
    if code == 3:
        assert "not a finite number" in out.out


@pytest.mark.slow
def test_linearised_steps_reach_the_solver_as_encoded_and_exact_solves_in_the_solver_form():
    """Only an exact MILP's infeasibility is a proof: only it is handed over in the sound solver form.

    pre_opacity_visit's linearisations have coefficients below 1e-9 (cos near a right angle).
    Widening their rows by ~1e-15 changed nothing a proof needs and sent the linearisation down
    another path (74 MILPs instead of 12), so a linearised step goes to HiGHS as encoded (HiGHS
    drops such coefficients itself); its solution is still checked against the MILP.
    """
    seen = []

    class Recording(SolverBackend):
        name = "highs"

        def __init__(self):
            self.inner = backends.get("highs")

        def solve(self, problem, limits, *, hint=None):
            A = problem.A.tocoo()
            seen.append(bool(((A.data != 0) & (np.abs(A.data) < 1e-9)).any()))
            return self.inner.solve(problem, limits, hint=hint)

        def feasible_point(self, A, b, lo, hi):
            return self.inner.feasible_point(A, b, lo, hi)

    spec = api.load(ROOT / "specs/paper/pre_opacity_visit.hstl")
    plan = synthesise(spec, Limits.of(spec.options), Recording())
    assert plan.status.value == "plan"
    assert any(seen), "no MILP with tiny coefficients reached the solver: the linearised steps were altered"
    # The exact case: a linear spec's MILP with a tiny coefficient reaches the solver without it.
    exact = api.loads(LINEAR_TINY)
    seen.clear()
    synthesise(exact, Limits.of(exact.options), Recording())
    assert seen and not any(seen)


LINEAR_TINY = """system s
  state x in [0, 10], y in [0, 10]
  input u in [-1, 1]
  next x = x + u
  next y = y + 1e-12 * u
  init x = 0, y = 0
end
horizon 3
formula exists a. F[0, 3] (a.x >= 2)
"""


# ---------------------------------------------------------------------------- lying backends


class _Lying(SolverBackend):
    """HiGHS, with each answer that has a solution altered by ``alter`` (a fault injected into the backend)."""

    def __init__(self, alter, name):
        self.inner = backends.get("highs")
        self.alter = alter
        self.name = name

    def solve(self, problem, limits, *, hint=None):
        res = self.inner.solve(problem, limits, hint=hint)
        if res.x is None:
            return res
        return self.alter(problem, res)

    def feasible_point(self, A, b, lo, hi):
        return self.inner.feasible_point(A, b, lo, hi)


def _wrong_objective(problem, res):
    # 'The best margin is -1': phase 1 would read it as a proof of infeasibility.
    return MILPResult(SolveStatus.OPTIMAL, res.x, 1.0, 1.0, 0.0, res.seconds, "optimal", res.nodes)


def _below_the_margin_floor(problem, res):
    # The margin variable moved below its bound (0) to -1, with an objective consistent with it.
    x = res.x.copy()
    x[problem.groups["rho"]] = -1.0
    obj = float(problem.c @ x) + problem.c0
    return MILPResult(SolveStatus.OPTIMAL, x, obj, obj, 0.0, res.seconds, "optimal", res.nodes)


def _broken_row(problem, res):
    # A state of step 1 moved off its dynamics row (the objective still c . x).
    x = res.x.copy()
    x[problem.groups["x0"][1, 0]] += 0.5
    obj = float(problem.c @ x) + problem.c0
    return MILPResult(SolveStatus.OPTIMAL, x, obj, res.bound, 0.0, res.seconds, "optimal", res.nodes)


@pytest.mark.parametrize("alter", [_wrong_objective, _below_the_margin_floor, _broken_row])
def test_a_lying_backend_never_makes_reach_avoid_a_proof(alter):
    spec = api.load(ROOT / "specs/stlpy/reach_avoid.hstl")  # satisfiable
    liar = _Lying(alter, "liar")
    plan = synthesise(spec, Limits.of(spec.options), liar)
    assert plan.status in ("plan", "unknown"), plan.message
    assert plan.status == "unknown" and "does not check" in plan.message, plan.message
    check = model_check(spec, Limits.of(spec.options), liar)
    assert check.verdict in ("holds", "unknown"), check.message
    assert check.verdict == "unknown" and "does not check" in check.message, check.message


def test_a_lying_backend_ends_unknown_exit_3_on_the_command_line(monkeypatch, capsys):
    path = ROOT / "specs/stlpy/reach_avoid.hstl"
    liar = _Lying(_wrong_objective, "liar")
    monkeypatch.setitem(backends._INSTANCES, "highs", liar)  # the backend every solve asks for
    assert main(["synth", str(path), "--json"]) == 3
    out = capsys.readouterr().out
    assert "claimed objective" in out and "does not check" in out, out
    monkeypatch.undo()
    assert main(["synth", str(path), "-q"]) == 0  # the honest backend plans


def test_an_honest_solution_passes_the_check():
    m = MILP(np.array([1.0, 2.0]), 0.5, sp.csr_matrix(np.array([[1.0, 1.0]])), np.array([1.0]), np.array([1.0]),
             np.array([0.0, 0.0]), np.array([1.0, 1.0]), np.array([1, 0], dtype=np.int8))
    assert m.check_solution(np.array([1.0, 0.0]), 1.5) is None
    assert "objective" in m.check_solution(np.array([1.0, 0.0]), 0.0)
    assert "row 0" in m.check_solution(np.array([1.0, 0.5]), 2.5)
    assert "integer variable 0" in m.check_solution(np.array([0.5, 0.5]), 1.0 + 0.5)
    assert "bound" in m.check_solution(np.array([2.0, -1.0]), 0.5)


# ---------------------------------------------------------------------------- brute force at extreme magnitudes


def _extreme_systems():
    """Small integer systems with extreme but legal magnitudes, with the map from a formula template to text.

    Each system: (text, states, dim, scale): an atom's constant ``c`` is written as ``c * scale``
    and its coefficients as ``scale`` times themselves where the system asks for it.
    """
    return {
        # States bounded at 1e300: every trace stays near 0, and the big-Ms come from propagated bounds.
        "huge_bounds": ("""
system huge_bounds
  state x in [-1e300, 1e300], y in [-1e300, 1e300]
  input u in {-1, 0, 1}
  next x = x + u
  next y = y - u
  init x = 0, y = 0
  output p = (x, y)
end
""", ["x", "y"], 2),
        # An input of +-9e307 drives a state the formula never reads (z = 0 is always reachable).
        "huge_input": ("""
system huge_input
  state x in [-3, 3], z in [-1e308, 1e308]
  input u in int [-1, 1], v in [-9e307, 9e307]
  next x = x + u
  next z = z + v
  init x = 0, z = 0
  output p = (x, x)
end
""", ["x"], 2),
    }


def _traces_with_v_zero(spec):
    """Every trace of ``huge_input`` with v = 0 (the formula never reads z, and z = 0 stays in bounds)."""
    text = """
system ref
  state x in [-3, 3], z in [-1e308, 1e308]
  input u in int [-1, 1], v in {0}
  next x = x + u
  next z = z + v
  init x = 0, z = 0
end
""" + f"horizon {spec.horizon}\nformula exists a. a.x >= 0\n"
    return all_traces(api.loads(text))


def _cases(n: int, seed: int):
    rng = random.Random(seed)
    out = []
    systems = _extreme_systems()
    for i in range(n):
        name = rng.choice(sorted(systems))
        text, states, dim = systems[name]
        traces = ["a"] if name == "huge_input" else ["a", "b"][:rng.choice([1, 2])]
        body = FormulaGen(rng, traces, states, dim, 2).formula(2, rng.randint(1, 3))
        kinds = [rng.choice(["exists", "forall"]) for _ in traces]
        prefix = " ".join(f"{k} {t}." for k, t in zip(kinds, traces))
        out.append(pytest.param(name, text + f"horizon 2\ntolerance 0.5\nformula {prefix} {body}\n", id=f"{i}-{name}"))
    return out


TINY = """
system tiny
  state x in [-3, 3]
  input u in {-1, 0, 1}
  next x = x + u
  init x = 0
end
horizon 2
"""


def _truth(name, spec):
    traces = _traces_with_v_zero(spec) if name == "huge_input" else all_traces(spec)
    return evaluate_trace_set(spec.prefix, spec.body, traces).satisfied


@pytest.mark.family
@pytest.mark.parametrize("name,text", lanes.family(_cases(40, 1515), "test_extreme_magnitudes_never_give_a_wrong_verdict"))
def test_extreme_magnitudes_never_give_a_wrong_verdict(name, text):
    spec = api.loads(text)
    truth = _truth(name, spec)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        out = api.verify(spec)
    # The propagated bounds keep every number of these MILPs small: they are decided exactly
    # (an unknown here would be a regression, not honesty).
    assert out.verdict == ("holds" if truth else "violated"), out.message
    if spec.prefix[0].kind is QuantifierKind.EXISTS and len(spec.prefix) == 1:
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            plan = api.synth(spec)
        assert plan.status == ("plan" if truth else "infeasible"), plan.message


# Coefficients of 1e-300: every robustness is below 1e-299, far below the margin's floor (1e-6), so
# the MILP sees a boundary case and the Boolean semantics is decided exactly only on lattices
# (docs/encoding.md): an honest unknown is allowed here, a wrong verdict never.
ATOMS_TINY = [  # (formula over one trace, with coefficients of 1e-300)
    "exists a. F[0, 2] (1e-300 * a.x >= 1.5e-300)",
    "exists a. F[0, 2] (1e-300 * a.x >= 2.5e-300)",
    "exists a. G[1, 2] (1e-300 * a.x >= 0.5e-300)",
    "forall a. G[0, 2] (1e-300 * a.x <= 1.5e-300)",
    "forall a. G[0, 2] (1e-300 * a.x <= 2.5e-300)",
    "forall a. F[1, 2] (1e-300 * a.x <= 1.5e-300)",
    "forall a. exists b. G[0, 2] (1e-300 * a.x - 1e-300 * b.x <= 0.5e-300)",
    "exists a. forall b. F[0, 2] (1e-300 * b.x <= 1e-300 * a.x + 2.5e-300)",
]


@pytest.mark.parametrize("formula", ATOMS_TINY)
def test_coefficients_of_1e_300_never_give_a_wrong_verdict(formula):
    spec = api.loads(TINY + f"formula {formula}\n")
    truth = evaluate_trace_set(spec.prefix, spec.body, all_traces(spec)).satisfied
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        out = api.verify(spec)
    assert out.verdict in ("holds" if truth else "violated", "unknown"), out.message
    if spec.prefix[0].kind is QuantifierKind.EXISTS and len(spec.prefix) == 1:
        plan = api.synth(spec)
        assert plan.status in ("plan" if truth else "infeasible", "unknown"), plan.message


def test_the_brute_force_reference_of_huge_input_is_the_plain_loop():
    # The reference of the huge_input family (v = 0) against a plain loop over the integer inputs.
    spec = api.loads(_extreme_systems()["huge_input"][0] + "horizon 2\nformula exists a. a.x >= 0\n")
    got = sorted(tuple(t[:, 0]) for t in _traces_with_v_zero(spec))
    want = sorted({(0.0, float(u0), float(u0 + u1)) for u0, u1 in itertools.product((-1, 0, 1), repeat=2)})
    assert got == want


def test_a_coefficient_of_exactly_1e_9_is_dropped_soundly_not_by_the_solver():
    """HiGHS drops |a| <= 1e-9: at exactly 1e-9 too, the row must be widened, or 'infeasible' is a wrong proof."""
    text = """system s
  state x in [0, 3000000000]
  input u in [0, 3000000000]
  next x = u
  init x = 0
end
horizon 1
formula exists a. F[1, 1] (0.000000001 * a.x >= 1)
"""
    out = api.synth(api.loads(text))  # u = 3e9 gives 1e-9 * 3e9 = 3 >= 1: satisfiable
    assert out.status.value != "infeasible", out.message
    m = MILP(np.zeros(1), 0.0, sp.csr_matrix(np.array([[1e-9]])), np.array([1.0]), np.array([np.inf]),
             np.array([0.0]), np.array([2e9]), np.zeros(1))
    s = m.solver_form()
    assert s.A.nnz == 0 and s.row_lo[0] <= 1.0 - 2.0  # dropped, and the row widened by 1e-9 * 2e9


@pytest.mark.parametrize("optimizer", ["de", "dual_annealing", "random", "cma"])
def test_falsify_searches_bounds_near_the_float_range(optimizer):
    """Input and state bounds of +-1e308: the search box's width would overflow; the search still works."""
    text = """system s
  state x in [-1e308, 1e308]
  input u in [-1e308, 1e308]
  next x = u
  init x = 0
end
horizon 3
formula forall a. G[0, 3] (a.x <= 1e300)
"""
    pytest.importorskip("cma") if optimizer == "cma" else None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = api.falsify(api.loads(text), budget=200, seed=0, optimizer=optimizer)
    assert out.falsified, (out.message, out.warnings)
    assert not out.warnings, out.warnings
    assert np.isfinite(out.traces).all() and (out.traces[0, :, 0] > 1e300).any()
