"""Convex cost terms (``2`` and ``squared`` norms) by outer approximation, against closed forms and scipy.

Every optimum here is computed independently: in closed form (a least-norm problem), as the
least over a disjunction's closed forms, or by scipy's SLSQP on the same convex QP written
out by hand. The outer approximation's bound must never exceed the true optimum.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import Bounds, LinearConstraint, minimize

from hypercheck import api
from hypercheck.errors import HypercheckError
from hypercheck.semantics.plans import objective_value
from hypercheck.semantics.traces import Trace
from hypercheck.solve import backends
from hypercheck.solve.backends import MILPResult, SolverBackend, SolveStatus
from hypercheck.solve.engine import synthesise
from hypercheck.solve.limits import Limits

import lanes
from test_portfolio import UNICYCLE

FLOOR = 1e-6  # a plan's least robustness (tolerances.margin_floor(0)): the optimum is over p >= c + FLOOR

DI = """
system di
  state p in [-100, 100], v in [-100, 100]
  input a in [-1, 1]
  next p = p + v
  next v = v + a
  init p = 0, v = 0
end
horizon {N}
formula exists x. {body}
minimize {cost}
"""

PLANE = """
system plane
  state px in [-50, 50], py in [-50, 50]
  input ux in [-1, 1], uy in [-1, 1]
  next px = px + ux
  next py = py + uy
  init px = 0, py = 0
  output pos = (px, py)
end
horizon {N}
formula exists x. F[{N}, {N}] (x.px >= {gx} & x.py >= {gy})
minimize {cost}
"""


def _synth(text: str, solver: str | None = None, **kw):
    spec = api.loads(text)
    return api.synth(spec, solver=solver, **kw)


def _least_norm(N: int, c: float) -> float:
    """min sum a_t^2 subject to sum_t (N-1-t) a_t = c (the double integrator's p_N from rest)."""
    b = np.arange(N - 1, -1, -1, dtype=float)
    return c * c / float(b @ b)


@pytest.mark.parametrize("solver", ["highs", "scipy"])
def test_the_double_integrator_reaches_the_known_optimum_on_both_backends(solver):
    out = _synth(DI.format(N=10, body="F[10, 10] (x.p >= 5)", cost="effort(x, squared)"), solver)
    assert out.status == "plan" and out.optimal is True
    assert out.objective == pytest.approx(25 / 285, rel=1e-4)
    assert out.relative_gap is not None and out.relative_gap <= 1e-4 / 2 and out.cuts > 0
    # The plan is the least-norm one: a_t proportional to b_t = 9 - t.
    b = np.arange(9, -1, -1, dtype=float)
    np.testing.assert_allclose(out.inputs[0, :, 0], 5 * b / (b @ b), atol=2e-3)


def _reach(N: int, share: float) -> float:
    """A target ``share`` of the way to where the least-norm inputs hit their bound 1 (so they stay inside)."""
    b = np.arange(N - 1, -1, -1, dtype=float)
    return round(share * float(b @ b) / (N - 1), 6)


# Each example is a MILP solved a few times over (the outer approximation's rounds, about 0.1 s):
# the default lane draws three, the full lane forty.
@settings(max_examples=40 if lanes.full() else 3, deadline=None)
@given(st.integers(3, 6), st.floats(0.1, 0.95), st.floats(0.1, 0.95))
def test_a_disjunction_costs_the_least_of_its_disjuncts_closed_forms(N, s1, s2):
    c1, c2 = _reach(N, s1), _reach(N, s2)
    body = f"F[{N}, {N}] (x.p >= {c1:.6f} | x.p <= -{c2:.6f})"
    out = _synth(DI.format(N=N, body=body, cost="effort(x, squared)"))
    want = min(_least_norm(N, c1 + FLOOR), _least_norm(N, c2 + FLOOR))
    assert out.status == "plan" and out.optimal
    assert out.objective == pytest.approx(want, rel=1e-4)
    # The bound the gap is measured from is below the true optimum.
    assert out.objective - out.gap <= want * (1 + 1e-9)


@settings(max_examples=lanes.examples(5), deadline=None)
@given(st.integers(3, 7), st.data(), st.floats(0.1, 0.4))
def test_a_convex_qp_against_scipy(N, data, weight):
    """p at a step k at least c, the final speed at most vmax, min effort squared + weight * pathlength^2.

    c and vmax are read off random inputs inside their bounds (with a margin of 0.05), so the
    problem is feasible.
    """
    k = data.draw(st.integers(2, N))
    a0 = np.array(data.draw(st.lists(st.floats(-0.9, 0.9), min_size=N, max_size=N)))
    p0, v0 = 0.0, 0.0
    for t in range(N):
        p0, v0 = p0 + v0, v0 + a0[t]
        if t + 1 == k:
            c = round(p0 - 0.05, 6)
    vmax = round(v0 + 0.05, 6)
    body = f"F[{k}, {k}] (x.p >= {c:.6f}) & F[{N}, {N}] (x.v <= {vmax:.6f})"
    cost = f"effort(x, squared) + {weight:.6f} * pathlength(x.p, squared)"
    out = _synth(DI.format(N=N, body=body, cost=cost))
    assert out.status == "plan" and out.optimal

    # The same QP written out: p_k = L_k . a, v_N = 1 . a, sum_t v_t^2 = a' V a (v_t = sum_{s<t} a_s).
    L = np.array([max(k - 1 - t, 0) for t in range(N)], dtype=float)
    S = np.tril(np.ones((N, N)), -1)  # v_t = sum_{s<t} a_s, t = 0..N-1 (p_{t+1} - p_t = v_t)
    H = 2 * (np.eye(N) + weight_r * S.T @ S) if (weight_r := round(weight, 6)) else 2 * np.eye(N)
    ref = minimize(lambda a: 0.5 * a @ H @ a, a0, jac=lambda a: H @ a, hess=lambda a: H, method="trust-constr",
                   bounds=Bounds(-np.ones(N), np.ones(N)),
                   constraints=[LinearConstraint(np.vstack([L, np.ones(N)]), [c + FLOOR, -np.inf],
                                                 [np.inf, vmax - FLOOR])],
                   options={"gtol": 1e-12, "xtol": 1e-14, "maxiter": 5000})
    assert ref.constr_violation < 1e-9
    # scipy's point is feasible: the outer approximation's bound lies below its cost, and the plan
    # costs no more than it (within the gap: half the MIP gap, or 1e-7 absolute near 0).
    # trust-constr stops short of the optimum by up to about 1e-6 on tiny optima, so the plan may
    # cost a little less.
    assert out.objective - out.gap <= ref.fun + 1e-9
    assert out.objective <= ref.fun * (1 + 1e-4) + 2e-7
    assert out.objective >= ref.fun * (1 - 2e-4) - 1e-6


@pytest.mark.parametrize("N", [5, 6, 8])
def test_a_straight_line_in_the_plane_in_both_norms(N):
    # Sum of ||u_t|| is at least ||sum u_t|| = ||(3, 4)|| = 5; the sum of squares at least 25 / N.
    for cost, want in [("effort(x, 2)", 5.0), ("effort(x, squared)", 25.0 / N),
                       ("pathlength(x.pos, 2)", 5.0), ("pathlength(x.pos, squared)", 25.0 / N)]:
        out = _synth(PLANE.format(N=N, gx=3, gy=4, cost=cost))
        assert out.status == "plan" and out.optimal, cost
        assert out.objective == pytest.approx(want, rel=1e-4, abs=1e-5), cost
        # The reported objective is the cost on the plan's own traces.
        u = out.inputs[0]
        per = np.einsum("tk,tk->t", u, u)
        assert out.objective == pytest.approx(float((per if "squared" in cost else np.sqrt(per)).sum()), rel=1e-9)


@settings(max_examples=lanes.examples(4), deadline=None)
@given(st.integers(3, 8), st.floats(0.1, 0.95))
def test_the_euclidean_norm_of_one_input_is_its_absolute_value(N, share):
    c = _reach(N, share)
    body = f"F[{N}, {N}] (x.p >= {c:.6f})"
    two = _synth(DI.format(N=N, body=body, cost="effort(x.a, 2)"))
    one = _synth(DI.format(N=N, body=body, cost="effort(x.a, 1)"))
    assert two.optimal and one.optimal
    assert two.objective == pytest.approx(one.objective, rel=1e-4, abs=1e-9)


def test_the_terms_on_true_traces():
    states = np.array([[0.0, 0.0], [1.0, 2.0], [1.0, 5.0]])
    inputs = np.array([[3.0, 4.0], [0.0, 1.0]])
    tr = Trace(inputs, states[0], states)
    spec = api.loads(PLANE.format(N=2, gx=0, gy=0, cost="effort(x, squared) + 2 * pathlength(x.pos, 2)"
                                  " + 3 * effort(x.uy, 2)"))
    # effort squared: 25 + 1; pathlength 2: sqrt(5) + 3; effort of uy alone: 4 + 1.
    assert objective_value(spec.objective, {0: tr}, 0.0) == pytest.approx(26 + 2 * (np.sqrt(5) + 3) + 3 * 5)


@pytest.mark.parametrize("norm, message", [("3", "the norm must be 1, 2, inf or squared"),
                                           ("square", "the norm must be 1, 2, inf or squared")])
def test_a_norm_that_is_not_one_of_the_four_is_refused(norm, message):
    with pytest.raises(HypercheckError, match=message):
        api.loads(DI.format(N=3, body="F[3, 3] (x.p >= 1)", cost=f"effort(x, {norm})"))


class CostLiar(SolverBackend):
    """HiGHS, except that a MILP with a cost is solved for a distorted cost and its solution called optimal."""

    name = "costliar"

    def solve(self, problem, limits, *, hint=None):
        highs = backends.get("highs")
        if not np.count_nonzero(problem.c) > 1:
            return highs.solve(problem, limits, hint=hint)
        from dataclasses import replace

        skew = replace(problem, c=problem.c + _skew(problem))
        res = highs.solve(skew, limits)
        if res.x is None:
            return res
        obj = float(problem.c @ res.x + problem.c0)
        return MILPResult(SolveStatus.OPTIMAL, res.x, obj, obj, 0.0, res.seconds, "injected fault", res.nodes)

    def feasible_point(self, A, b, lo, hi):
        return backends.get("highs").feasible_point(A, b, lo, hi)


def _skew(problem) -> np.ndarray:
    """A cost on the decision inputs that pulls the plan away from the optimum."""
    out = np.zeros(problem.n_vars)
    cols = problem.groups.get("u0")
    if cols is not None:
        out[np.asarray(cols).ravel()] = 0.5
    return out


def test_confirm_catches_a_lying_backends_optimum():
    pytest.importorskip("pyscipopt")
    spec = api.loads(DI.format(N=6, body="F[6, 6] (x.p >= 2)", cost="effort(x, squared)"))
    fooled = synthesise(spec, Limits.of(spec.options), CostLiar())
    assert fooled.status == "plan" and fooled.optimal
    assert fooled.cost > _least_norm(6, 2.0) * 1.01  # a wrong "optimal": the liar's cost is higher
    out = synthesise(spec, Limits.of(spec.options, confirm="scip"), CostLiar())
    assert out.status == "plan" and not out.optimal
    why = " ".join(out.reasons)
    assert "not proved optimal: the solvers disagree" in why and "scip found a solution of cost" in why, why
    assert out.gap is None  # the gap the liar "proved" is not reported
    assert "not proved optimal" in api.report(out, width=200) and "proved gap" not in api.report(out, width=200)


def test_an_alternating_plan_is_optimal_against_every_counterexample():
    """exists a. forall b: a must keep within 2 of the farthest b (b.x_t <= t), and reach 2 at step 4.

    Every b is at most t at step t, so a needs x_3 >= 1 and x_4 >= 2: the least sum of squares is
    four steps of 0.5, cost 1 (the floor of 1e-6 on the margins moves it by about 1e-6).
    """
    spec = api.loads("""
system walk
  state x in [-10, 10]
  input u in [-1, 1]
  next x = x + u
  init x = 0
end
horizon 4
formula exists a. forall b. F[4, 4] (a.x >= 2) & G[0, 4] (b.x <= a.x + 2)
minimize effort(a, squared)
""")
    out = api.synth(spec)
    assert out.status == "plan" and out.how == "proved" and out.optimal
    assert out.objective == pytest.approx(1.0, rel=1e-4)
    assert out.objective - out.gap <= 1.0 + 1e-5


def _objective_milp(text: str):
    from hypercheck.solve.encode import Margins, encode
    from hypercheck.solve.plan import instances_of
    from hypercheck.solve.problem import Problem

    spec = api.loads(text)
    n, insts = instances_of(spec, None)
    enc = encode(Problem(spec, spec.body, n, insts, spec.objective), margins=Margins("shared", FLOOR),
                 phase_one=False)
    return spec, enc.milp, enc.convex


@pytest.mark.parametrize("above, agrees", [(0.0, True), (3e-4, False), (1e-2, False)])
def test_confirm_sees_an_optimum_claimed_a_little_too_high(above, agrees):
    """A claimed optimum 3e-4 above the true one, with a bound the claimed gap below it, is refuted."""
    pytest.importorskip("pyscipopt")
    from hypercheck.solve.backends import Confirmed

    spec, milp, terms = _objective_milp(DI.format(N=6, body="F[6, 6] (x.p >= 2)", cost="effort(x, squared)"))
    opt = _least_norm(6, 2.0 + FLOOR)
    cost = opt * (1 + above)
    both = Confirmed(backends.get("highs"), backends.get("scip"))
    from hypercheck.solve.encode.convex import true_objective

    why = both.confirm_optimum(milp, terms, cost, cost * (1 - 5e-5), Limits.of(spec.options, confirm="scip"),
                               lambda x: true_objective(milp, terms, x))
    assert (why is None) is agrees, why


def test_a_linearised_plan_claims_no_gap():
    """The unicycle's steps are first-order models: their bounds prove nothing about the true dynamics."""
    spec = api.loads(UNICYCLE.replace("formula exists a. F[0, 6] (a.px >= 1)",
                                      "formula exists a. F[4, 6] (a.px >= 1.5)\nminimize effort(a, squared)"))
    out = api.synth(spec)
    assert out.status == "plan" and out.linearised and not out.optimal
    assert out.gap is None and out.relative_gap is None
    assert "proved gap" not in api.report(out, width=200)
