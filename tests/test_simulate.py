"""Tests for hypercheck.semantics.simulate against independent references (plain loops, scipy, closed forms)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from hypercheck.core import Binary, Const, InitSet, InputDecl, StateDecl, System, Unary, Var
from hypercheck.semantics.simulate import (
    DynamicsError,
    affine_model,
    check_inputs,
    discrete_affine_model,
    is_linear,
    simulate,
    state_bound_violations,
    step,
)
import lanes

# ---------------------------------------------------------------------------
# Building systems by hand


def X(i):
    return Var("x", i)


def U(i):
    return Var("u", i)


def C(v):
    return Const(float(v))


def add(*es):
    out = es[0]
    for e in es[1:]:
        out = Binary("+", out, e)
    return out


def mul(*es):
    out = es[0]
    for e in es[1:]:
        out = Binary("*", out, e)
    return out


INF = math.inf


def make_system(update, states, inputs, *, time="discrete", step=None, method=None, name="sys"):
    states = tuple(s if isinstance(s, StateDecl) else StateDecl(s, -INF, INF) for s in states)
    inputs = tuple(u if isinstance(u, InputDecl) else InputDecl(u, -INF, INF) for u in inputs)
    n = len(states)
    return System(
        name=name,
        states=states,
        inputs=inputs,
        update=tuple(update),
        init=InitSet((0.0,) * n, (0.0,) * n),
        time=time,
        step=step,
        method=method,
    )


DT = 0.1


def unicycle(dt=DT):
    """The seed paper's unicycle: px' = px + dt v cos th, py' = py + dt v sin th, th' = th + dt om."""
    return make_system(
        [
            add(X(0), mul(C(dt), U(0), Unary("cos", X(2)))),
            add(X(1), mul(C(dt), U(0), Unary("sin", X(2)))),
            add(X(2), mul(C(dt), U(1))),
        ],
        [StateDecl("px", -10, 10), StateDecl("py", -10, 10), StateDecl("th", -4, 4)],
        [InputDecl("v", 0, 1), InputDecl("om", -1, 1)],
        name="unicycle",
    )


def unicycle_loop(x0, us, dt=DT):
    px, py, th = map(float, x0)
    out = [(px, py, th)]
    for v, om in us:
        px, py, th = px + dt * v * math.cos(th), py + dt * v * math.sin(th), th + dt * om
        out.append((px, py, th))
    return np.array(out)


def double_integrator(**kw):
    """p' = v, v' = u (continuous)."""
    return make_system(
        [X(1), U(0)],
        [StateDecl("p", -5, 5), StateDecl("v", -2, 2)],
        [InputDecl("a", -1, 1)],
        time="continuous",
        **kw,
    )


def int_system():
    """x' = x + u over the integers."""
    return make_system(
        [add(X(0), U(0))], [StateDecl("x", -3, 3)], [InputDecl("u", -1, 1, "int")], name="int"
    )


def pendulum(method, h):
    """th' = w, w' = -sin(th) - 0.1 w + u (continuous, nonlinear)."""
    return make_system(
        [X(1), add(Unary("neg", Unary("sin", X(0))), mul(C(-0.1), X(1)), U(0))],
        ["th", "w"],
        ["u"],
        time="continuous",
        step=h,
        method=method,
    )


def pendulum_f(x, u):
    return np.array([x[1], -math.sin(x[0]) - 0.1 * x[1] + u[0]])


# A stable affine continuous system with a constant offset and two inputs.
A_STABLE = np.array([[-1.0, 2.0], [-2.0, -1.0]])
B_STABLE = np.array([[1.0, 0.0], [0.5, -1.0]])
C_STABLE = np.array([0.3, -0.2])


def affine_expr(row, brow, c):
    terms = [mul(C(a), X(j)) for j, a in enumerate(row) if a != 0]
    terms += [mul(U(j), C(b)) for j, b in enumerate(brow) if b != 0]
    terms.append(C(c))
    return add(*terms)


def affine_system(A, B, c, **kw):
    A, B, c = np.atleast_2d(A), np.asarray(B).reshape(len(A), -1), np.asarray(c)
    return make_system(
        [affine_expr(A[i], B[i], c[i]) for i in range(len(A))],
        [f"x{i}" for i in range(len(A))],
        [f"u{j}" for j in range(B.shape[1])],
        **kw,
    )


def stable(method="zoh", h=0.2):
    return affine_system(A_STABLE, B_STABLE, C_STABLE, time="continuous", step=h, method=method)


def ivp_reference(f, x0, us, h, *, method="DOP853"):
    """Exact-ish sampled trajectory with u held over each period, one solve_ivp per period."""
    xs = [np.asarray(x0, dtype=float)]
    for u in us:
        sol = solve_ivp(lambda t, x: f(x, u), (0.0, h), xs[-1], method=method, rtol=1e-10, atol=1e-12)
        assert sol.success
        xs.append(sol.y[:, -1])
    return np.array(xs)


rng = np.random.default_rng(1234)


# ---------------------------------------------------------------------------
# Discrete time


def test_unicycle_matches_python_loop_batched():
    sys = unicycle()
    batch, n = 7, 15
    x0 = rng.uniform(-1, 1, (batch, 3))
    us = np.stack([rng.uniform(0, 1, (batch, n)), rng.uniform(-1, 1, (batch, n))], axis=-1)
    traces = simulate(sys, x0, us)
    assert traces.shape == (batch, n + 1, 3)
    for b in range(batch):
        np.testing.assert_allclose(traces[b], unicycle_loop(x0[b], us[b]), rtol=0, atol=1e-12)


def test_unicycle_step_matches_one_iteration():
    sys = unicycle()
    x = rng.uniform(-1, 1, (4, 5, 3))
    u = rng.uniform(-1, 1, (4, 5, 2))
    nxt = step(sys, x, u)
    assert nxt.shape == (4, 5, 3)
    for i in range(4):
        for j in range(5):
            np.testing.assert_allclose(nxt[i, j], unicycle_loop(x[i, j], [u[i, j]])[1], atol=1e-12)


def test_int_system_counts_exactly():
    sys = int_system()
    us = np.array([[1], [1], [-1], [0], [1]], dtype=float)
    traces = simulate(sys, [0.0], us)
    assert traces.shape == (6, 1)
    assert traces[:, 0].tolist() == [0, 1, 2, 1, 1, 2]


def test_discrete_affine_model_is_the_system_itself():
    A = np.array([[0.9, 0.1], [0.0, 0.8]])
    sys = affine_system(A, [[0.0], [1.0]], [0.5, 0.0])
    Ad, Bd, cd = discrete_affine_model(sys)
    np.testing.assert_array_equal(Ad, A)
    np.testing.assert_array_equal(Bd, [[0.0], [1.0]])
    np.testing.assert_array_equal(cd, [0.5, 0.0])


# ---------------------------------------------------------------------------
# Shapes and broadcasting


def test_shapes():
    sys = unicycle()
    n = 4
    us1 = rng.uniform(0, 1, (n, 2))
    usb = rng.uniform(0, 1, (3, n, 2))
    x0 = np.array([0.1, 0.2, 0.3])
    x0b = rng.uniform(-1, 1, (3, 3))

    one = simulate(sys, x0, us1)
    assert one.shape == (n + 1, 3)
    np.testing.assert_array_equal(one[0], x0)

    # x0 (nx,) broadcasts against a batch of input sequences.
    b = simulate(sys, x0, usb)
    assert b.shape == (3, n + 1, 3)
    for k in range(3):
        np.testing.assert_allclose(b[k], simulate(sys, x0, usb[k]), atol=1e-15)

    # A batch of initial states shares one input sequence.
    b2 = simulate(sys, x0b, us1)
    assert b2.shape == (3, n + 1, 3)
    for k in range(3):
        np.testing.assert_allclose(b2[k], simulate(sys, x0b[k], us1), atol=1e-15)

    both = simulate(sys, x0b, usb)
    assert both.shape == (3, n + 1, 3)

    # Zero steps: just the initial state.
    z = simulate(sys, x0b, np.zeros((3, 0, 2)))
    assert z.shape == (3, 1, 3)
    np.testing.assert_array_equal(z[:, 0], x0b)

    # Lists are accepted; the result is float64.
    assert simulate(int_system(), [0], [[1], [1]]).dtype == np.float64


def test_step_broadcasts_and_returns_fresh_array():
    sys = unicycle()
    x = np.array([0.0, 0.0, 0.0])
    u = rng.uniform(0, 1, (5, 2))
    out = step(sys, x, u)
    assert out.shape == (5, 3)
    # An update that is a bare constant must still fill the whole batch.
    const = make_system([C(2.0), X(0)], ["a", "b"], [])
    out = step(const, np.zeros((4, 2)), np.zeros((0,)))
    np.testing.assert_array_equal(out, [[2.0, 0.0]] * 4)


def test_system_without_inputs():
    sys = make_system([mul(C(0.5), X(0))], ["x"], [])
    tr = simulate(sys, [8.0], np.zeros((3, 0)))
    np.testing.assert_array_equal(tr[:, 0], [8, 4, 2, 1])
    zoh = make_system([mul(C(-1.0), X(0))], ["x"], [], time="continuous", step=0.5, method="zoh")
    tr = simulate(zoh, [1.0], np.zeros((2, 0)))
    np.testing.assert_allclose(tr[:, 0], np.exp(-0.5 * np.arange(3)), rtol=1e-13)


def test_shape_errors():
    sys = unicycle()
    with pytest.raises(DynamicsError):
        simulate(sys, np.zeros(2), np.zeros((3, 2)))  # wrong nx
    with pytest.raises(DynamicsError):
        simulate(sys, np.zeros(3), np.zeros((3, 3)))  # wrong nu
    with pytest.raises(DynamicsError):
        simulate(sys, np.zeros(3), np.zeros(2))  # inputs lack a time axis
    with pytest.raises(DynamicsError):
        simulate(sys, np.zeros((2, 3)), np.zeros((3, 4, 2)))  # batch 2 vs 3
    with pytest.raises(DynamicsError):
        step(sys, np.zeros((2, 3)), np.zeros((3, 2)))
    assert issubclass(DynamicsError, ValueError)


def test_malformed_dynamics_raise():
    with pytest.raises(DynamicsError):
        simulate(make_system([X(0)], ["a", "b"], []), np.zeros(2), np.zeros((1, 0)))
    with pytest.raises(DynamicsError):
        simulate(make_system([X(3)], ["a"], []), np.zeros(1), np.zeros((1, 0)))
    with pytest.raises(DynamicsError):
        simulate(make_system([Var("x", 0, trace=0)], ["a"], []), np.zeros(1), np.zeros((1, 0)))
    for bad in (dict(step=None, method="rk4"), dict(step=0.1, method=None), dict(step=-1.0, method="euler")):
        with pytest.raises(DynamicsError):
            simulate(double_integrator(**bad), np.zeros(2), np.zeros((1, 1)))


# ---------------------------------------------------------------------------
# Continuous time


def hand_euler(f, x0, us, h):
    xs = [np.asarray(x0, float)]
    for u in us:
        xs.append(xs[-1] + h * f(xs[-1], u))
    return np.array(xs)


def hand_rk4(f, x0, us, h):
    xs = [np.asarray(x0, float)]
    for u in us:
        x = xs[-1]
        k1 = f(x, u)
        k2 = f(x + h / 2 * k1, u)
        k3 = f(x + h / 2 * k2, u)
        k4 = f(x + h * k3, u)
        xs.append(x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
    return np.array(xs)


@pytest.mark.parametrize("method,ref", [("euler", hand_euler), ("rk4", hand_rk4)])
def test_euler_rk4_match_hand_stepping(method, ref):
    h, n, batch = 0.15, 12, 4
    sys = pendulum(method, h)
    x0 = rng.uniform(-2, 2, (batch, 2))
    us = rng.uniform(-1, 1, (batch, n, 1))
    traces = simulate(sys, x0, us)
    for b in range(batch):
        np.testing.assert_allclose(traces[b], ref(pendulum_f, x0[b], us[b], h), rtol=1e-12, atol=1e-12)


def test_rk4_against_solve_ivp_and_order_of_accuracy():
    T = 2.0
    x0 = np.array([1.0, -0.5])
    errors = {}
    for method in ("rk4", "euler"):
        for h in (0.2, 0.1):
            n = round(T / h)
            us = np.full((n, 1), 0.3)  # constant input, so both step sizes integrate the same ODE
            got = simulate(pendulum(method, h), x0, us)
            want = ivp_reference(pendulum_f, x0, us, h)
            errors[method, h] = np.abs(got[-1] - want[-1]).max()
    assert errors["rk4", 0.2] < 1e-4
    assert errors["rk4", 0.1] < 1e-5
    # Global error ~ h^4 for RK4 (ratio ~16 when h halves) and ~ h for Euler (~2).
    assert 10 < errors["rk4", 0.2] / errors["rk4", 0.1] < 24
    assert 1.5 < errors["euler", 0.2] / errors["euler", 0.1] < 2.6


def test_rk4_with_varying_input_matches_solve_ivp():
    h, n = 0.05, 20
    x0 = np.array([0.3, 0.0])
    us = rng.uniform(-1, 1, (n, 1))
    got = simulate(pendulum("rk4", h), x0, us)
    want = ivp_reference(pendulum_f, x0, us, h)
    np.testing.assert_allclose(got, want, atol=1e-6)


def test_zoh_double_integrator_is_exact():
    h = 0.3
    sys = double_integrator(step=h, method="zoh")
    x0 = rng.uniform(-1, 1, (5, 2))
    us = rng.uniform(-1, 1, (5, 8, 1))
    traces = simulate(sys, x0, us)
    for b in range(5):
        p, v = x0[b]
        want = [(p, v)]
        for (a,) in us[b]:
            p, v = p + h * v + h * h / 2 * a, v + h * a
            want.append((p, v))
        np.testing.assert_allclose(traces[b], want, rtol=1e-12, atol=1e-12)
    Ad, Bd, cd = discrete_affine_model(sys)
    np.testing.assert_allclose(Ad, [[1, h], [0, 1]], atol=1e-14)
    np.testing.assert_allclose(Bd, [[h * h / 2], [h]], atol=1e-14)
    np.testing.assert_allclose(cd, [0, 0], atol=1e-14)


def test_zoh_stable_system_against_solve_ivp():
    h, n = 0.2, 10
    sys = stable("zoh", h)
    x0 = np.array([1.0, -1.0])
    us = rng.uniform(-1, 1, (n, 2))
    got = simulate(sys, x0, us)
    want = ivp_reference(lambda x, u: A_STABLE @ x + B_STABLE @ u + C_STABLE, x0, us, h)
    np.testing.assert_allclose(got, want, atol=1e-9)
    # The step function agrees with the rolled-out trajectory.
    np.testing.assert_allclose(step(sys, got[:-1], us), got[1:], atol=1e-13)


def test_zoh_requires_affine_dynamics():
    sys = pendulum("zoh", 0.1)
    assert affine_model(sys) is None and not is_linear(sys)
    with pytest.raises(DynamicsError, match="affine"):
        simulate(sys, np.zeros(2), np.zeros((3, 1)))
    with pytest.raises(DynamicsError):
        step(sys, np.zeros(2), np.zeros(1))
    with pytest.raises(DynamicsError):
        discrete_affine_model(sys)


# ---------------------------------------------------------------------------
# Affine models


def test_affine_model_and_is_linear():
    sys = stable("rk4")
    A, B, c = affine_model(sys)
    np.testing.assert_array_equal(A, A_STABLE)
    np.testing.assert_array_equal(B, B_STABLE)
    np.testing.assert_array_equal(c, C_STABLE)
    assert is_linear(sys)
    # Returned arrays are the caller's to modify.
    A[:] = 99
    np.testing.assert_array_equal(affine_model(sys)[0], A_STABLE)

    # Affine after folding: 2*(x - 3)/4 + sin(0) * u, and -(u).
    folded = make_system(
        [
            add(Binary("/", mul(C(2), Binary("-", X(0), C(3))), C(4)), mul(Unary("sin", C(0)), U(0))),
            Unary("neg", U(0)),
        ],
        ["a", "b"],
        ["u"],
    )
    A, B, c = affine_model(folded)
    np.testing.assert_allclose(A, [[0.5, 0], [0, 0]])
    np.testing.assert_allclose(B, [[0], [-1]])
    np.testing.assert_allclose(c, [-1.5, 0])
    assert affine_model(unicycle()) is None and not is_linear(unicycle())


@pytest.mark.parametrize("method", ["euler", "rk4", "zoh"])
def test_discrete_affine_model_matches_step(method):
    h = 0.25
    sys = stable(method, h)
    Ad, Bd, cd = discrete_affine_model(sys)
    x = rng.uniform(-3, 3, (50, 2))
    u = rng.uniform(-3, 3, (50, 2))
    np.testing.assert_allclose(x @ Ad.T + u @ Bd.T + cd, step(sys, x, u), rtol=1e-12, atol=1e-12)
    # Independent closed forms of each method's map on z = (x, u, 1).
    M = np.zeros((5, 5))
    M[:2, :2], M[:2, 2:4], M[:2, 4] = A_STABLE, B_STABLE, C_STABLE
    hM = h * M
    if method == "euler":
        P = np.eye(5) + hM
    elif method == "rk4":
        P = sum(np.linalg.matrix_power(hM, k) / math.factorial(k) for k in range(5))
    else:
        P = expm(hM)
    np.testing.assert_allclose(Ad, P[:2, :2], atol=1e-13)
    np.testing.assert_allclose(Bd, P[:2, 2:4], atol=1e-13)
    np.testing.assert_allclose(cd, P[:2, 4], atol=1e-13)


def test_discrete_affine_model_none_for_nonlinear():
    assert discrete_affine_model(unicycle()) is None
    assert discrete_affine_model(pendulum("rk4", 0.1)) is None
    assert discrete_affine_model(pendulum("euler", 0.1)) is None


def test_cache_is_keyed_by_value():
    # Equal systems built separately share results; a different step does not.
    a, b = stable("zoh", 0.1), stable("zoh", 0.1)
    assert a is not b
    np.testing.assert_array_equal(discrete_affine_model(a)[0], discrete_affine_model(b)[0])
    c = stable("zoh", 0.2)
    assert not np.allclose(discrete_affine_model(a)[0], discrete_affine_model(c)[0])
    np.testing.assert_allclose(discrete_affine_model(c)[0], expm(0.2 * A_STABLE), atol=1e-13)


# ---------------------------------------------------------------------------
# Non-finite results


def test_overflow_gives_nonfinite_without_warnings():
    sys = make_system([mul(X(0), X(0))], [StateDecl("x", -100, 100)], [])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tr = simulate(sys, [[10.0], [0.5]], np.zeros((12, 0)))
        assert np.isinf(tr[0, -1, 0])
        assert np.isfinite(tr[1]).all()
        # inf - inf -> nan, also silently.
        nan_sys = make_system([Binary("-", mul(X(0), X(0)), mul(X(0), X(0)))], ["x"], [])
        assert np.isnan(step(nan_sys, [1e200], np.zeros(0))[0])
        msgs = state_bound_violations(sys, tr, limit=20)
    # Trace 0 leaves [-100, 100] at t=2 and overflows to inf at t=9; inf is reported too.
    assert len(msgs) == 11 and all(m.startswith("trace 0") for m in msgs)
    assert sum("not finite" in m for m in msgs) == 4


# ---------------------------------------------------------------------------
# Input and state checks


def test_check_inputs_real():
    sys = unicycle()  # v in [0, 1], om in [-1, 1]
    ok = np.stack([rng.uniform(0, 1, (2, 5)), rng.uniform(-1, 1, (2, 5))], axis=-1)
    assert check_inputs(sys, ok) == []
    assert check_inputs(sys, ok[0]) == []
    edge = ok.copy()
    edge[0, 0, 0] = 1.0 + 1e-12  # within atol
    assert check_inputs(sys, edge) == []
    bad = ok.copy()
    bad[1, 3, 0] = 1.5
    bad[0, 2, 1] = np.nan
    msgs = check_inputs(sys, bad)
    assert len(msgs) == 2
    (out,) = [m for m in msgs if "outside" in m]
    assert "'v'" in out and "1.5" in out and "trace 1" in out and "t=3" in out
    (nf,) = [m for m in msgs if "finite" in m]
    assert "'om'" in nf and "trace 0" in nf and "t=2" in nf
    assert check_inputs(sys, np.array([[0.5, np.inf]]))  # unbatched, inf
    with pytest.raises(DynamicsError):
        check_inputs(sys, np.zeros((3, 3)))


def test_check_inputs_int():
    sys = int_system()  # u in {-1, 0, 1}
    assert check_inputs(sys, [[1], [0], [-1], [1 + 1e-12]]) == []
    msgs = check_inputs(sys, [[1], [0.5], [2], [-1]])
    assert len(msgs) == 2
    assert any("not integer" in m and "0.5" in m and "t=1" in m for m in msgs)
    assert any("outside" in m and "t=2" in m for m in msgs)


def test_check_inputs_set():
    sys = make_system(
        [add(X(0), U(0))], ["x"], [InputDecl("u", -0.5, 2.0, "set", (-0.5, 0.25, 2.0))]
    )
    good = np.array([[[-0.5], [0.25]], [[2.0], [0.25]]])
    assert check_inputs(sys, good) == []
    msgs = check_inputs(sys, [[[0.0], [0.25], [3.0]]])
    assert len(msgs) == 2
    assert any("not in" in m and "t=0" in m for m in msgs)
    assert any("outside" in m and "t=2" in m for m in msgs)


@settings(max_examples=lanes.examples(30), deadline=None)
@given(st.lists(st.integers(-3, 3), min_size=1, max_size=8))
def test_check_inputs_int_property(values):
    sys = int_system()
    msgs = check_inputs(sys, np.array(values, dtype=float)[:, None])
    assert (msgs == []) == all(-1 <= v <= 1 for v in values)


def test_state_bound_violations():
    sys = unicycle()  # px, py in [-10, 10], th in [-4, 4]
    tr = np.zeros((3, 6, 3))
    assert state_bound_violations(sys, tr) == []
    tr[2, 4, 2] = 5.0
    tr[0, 1, 0] = -11.0
    msgs = state_bound_violations(sys, tr)
    assert len(msgs) == 2
    assert "trace 0" in msgs[0] and "t=1" in msgs[0] and "'px'" in msgs[0] and "-11" in msgs[0]
    assert "trace 2" in msgs[1] and "t=4" in msgs[1] and "'th'" in msgs[1] and "5" in msgs[1]
    # Unbatched traces, and only the first few reported.
    one = np.full((30, 3), 20.0)
    msgs = state_bound_violations(sys, one, limit=5)
    assert len(msgs) == 6 and "more" in msgs[-1] and "85" in msgs[-1]
    assert msgs[0].startswith("t=0")
    # Within atol is fine.
    tr = np.zeros((2, 3))
    tr[1, 2] = 4.0 + 1e-12
    assert state_bound_violations(sys, tr) == []


# ---------------------------------------------------------------------------
# Property: affine discrete systems unroll to the closed form


coef = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)


@st.composite
def affine_case(draw):
    nx = draw(st.integers(1, 3))
    nu = draw(st.integers(0, 2))
    n = draw(st.integers(0, 6))
    batch = draw(st.integers(1, 3))

    def mat(r, c, lo=-1.0, hi=1.0):
        # Some exact zeros, so that terms drop out of the expressions.
        elt = st.one_of(st.just(0.0), st.floats(lo, hi, allow_nan=False))
        return np.array(draw(st.lists(st.lists(elt, min_size=c, max_size=c), min_size=r, max_size=r)), dtype=float).reshape(r, c)

    A, B, c = mat(nx, nx), mat(nx, nu, -2, 2), mat(nx, 1, -2, 2)[:, 0]
    x0 = mat(batch, nx, -5, 5)
    us = mat(batch * n, nu, -3, 3).reshape(batch, n, nu)
    return A, B, c, x0, us


@settings(max_examples=lanes.examples(60), deadline=None)
@given(affine_case())
def test_affine_discrete_matches_closed_form(case):
    A, B, c, x0, us = case
    sys = affine_system(A, B, c)
    n = us.shape[1]
    got = simulate(sys, x0, us)
    want = np.empty_like(got)
    for b in range(len(x0)):
        for t in range(n + 1):
            x = np.linalg.matrix_power(A, t) @ x0[b]
            for k in range(t):
                x = x + np.linalg.matrix_power(A, t - 1 - k) @ (B @ us[b, k] + c)
            want[b, t] = x
    scale = 1.0 + np.abs(want).max()
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10 * scale)
    # The model read back from the expressions is the one we wrote.
    Ad, Bd, cd = discrete_affine_model(sys)
    np.testing.assert_allclose(Ad, A, atol=1e-15)
    np.testing.assert_allclose(Bd, B, atol=1e-15)
    np.testing.assert_allclose(cd, c, atol=1e-15)


def test_the_api_simulates_numpy_arrays_as_monitor_takes_them():
    # api.simulate(spec, array) crashed with "'numpy.ndarray' object has no attribute 'values'".
    from pathlib import Path

    from hypercheck import api
    from hypercheck.errors import InputDataError

    spec = api.load(Path(__file__).resolve().parent.parent / "specs/examples/grid_walker.hstl")
    N, nu = spec.horizon, len(spec.system.inputs)
    out = api.simulate(spec, np.ones((2, N, nu)))
    assert out.traces.values.shape == (2, N + 1, 1) and out.traces.ids == ("0", "1")
    assert np.array_equal(out.traces.values[0, :, 0], np.arange(N + 1))  # x0 = 0, one step up each time
    one = api.simulate(spec, np.ones((N, nu)), x0=np.array(spec.system.init.lo))
    assert np.array_equal(one.traces.values, out.traces.values[:1])
    with pytest.raises(InputDataError, match=r"shape \(traces, 6, 1\)"):
        api.simulate(spec, np.ones(3))
    with pytest.raises(InputDataError, match="outside the system's initial set"):
        api.simulate(spec, np.ones((N, nu)), x0=np.array([3.0]))


def test_x0_rows_are_matched_to_the_input_sequences_by_label(tmp_path):
    # docs/language.md said "by position"; the code matches by label, which the doc now says.
    from hypercheck import api
    from hypercheck.traceio import read_signals

    spec = api.loads("system w\n  state x in [-5, 5]\n  input u in [-1, 1]\n  next x = x + u\n"
                     "  init x in [0, 2]\nend\nhorizon 2\nformula forall a. a.x >= 0\n")
    (tmp_path / "u.csv").write_text("trace,t,u\n" + "".join(f"{k},{t},0\n" for k in ("p", "q") for t in range(2)))
    (tmp_path / "x0.csv").write_text("trace,t,x\nq,0,2\np,0,1\n")  # the other order
    u = read_signals(tmp_path / "u.csv", ("u",), "inputs")
    out = api.simulate(spec, u, read_signals(tmp_path / "x0.csv", ("x",), "traces"))
    assert out.traces.ids == ("p", "q") and out.traces.values[:, 0, 0].tolist() == [1.0, 2.0]
    (tmp_path / "x0.csv").write_text("trace,t,x\nq,0,2\nr,0,1\n")
    with pytest.raises(Exception, match="no row for trace"):
        api.simulate(spec, u, read_signals(tmp_path / "x0.csv", ("x",), "traces"))


def test_an_npz_x0_file_gives_the_first_state_of_its_traces(tmp_path, capsys):
    # The .npz that `simulate -o` writes (traces and inputs) used to be read for its 'inputs'
    # array when given as --x0, which has the wrong columns.
    from hypercheck.cli import main

    spec = tmp_path / "w.hstl"
    spec.write_text("system w\n  state x in [-5, 5]\n  input u in [-1, 1]\n  next x = x + u\n"
                    "  init x in [0, 2]\nend\nhorizon 2\nformula forall a. a.x >= 0\n")
    np.savez(tmp_path / "x0.npz", traces=np.array([[[1.5], [9.0]], [[0.5], [9.0]]]), ids=np.array(["p", "q"]),
             inputs=np.zeros((2, 1, 1)) + 7.0)
    (tmp_path / "u.csv").write_text("trace,t,u\n" + "".join(f"{k},{t},1\n" for k in ("q", "p") for t in range(2)))
    assert main(["simulate", str(spec), "--inputs", str(tmp_path / "u.csv"), "--x0", str(tmp_path / "x0.npz"),
                 "-o", str(tmp_path / "out.csv"), "-q"]) == 0
    rows = [r.split(",") for r in (tmp_path / "out.csv").read_text().splitlines()[1:]]
    starts = {r[0]: float(r[2]) for r in rows if r[1] == "0"}
    assert starts == {"p": 1.5, "q": 0.5}


# ---------------------------------------------------------------------------
# The bound scan's fast path (two reductions) against a plain loop over every entry


def bound_violations_loop(sys: System, traces: np.ndarray, limit: int = 10, labels=None, tol: float = 1e-7):
    """The messages state_bound_violations gives, entry by entry in trace, time, state order."""
    found = []
    for b in range(traces.shape[0]):
        for t in range(traces.shape[1]):
            for k, decl in enumerate(sys.states):
                v = float(traces[b, t, k])
                if not math.isfinite(v):
                    found.append((b, t, k, v, "not finite"))
                elif v < decl.lo - tol or v > decl.hi + tol:
                    found.append((b, t, k, v, f"outside [{decl.lo:.6g}, {decl.hi:.6g}]"))
    who = (lambda b: labels[b]) if labels is not None else (lambda b: b)
    out = [f"trace {who(b)}, t={t}: state {sys.states[k].name!r} = {v:.6g} {why}" for b, t, k, v, why in found[:limit]]
    if len(found) > limit:
        out.append(f"... and {len(found) - limit} more state bound violation(s)")
    return out


def _bounded_system(bounds):
    return make_system([X(k) for k in range(len(bounds))], [StateDecl(f"s{k}", lo, hi) for k, (lo, hi) in
                                                            enumerate(bounds)], [InputDecl("u", -1, 1)])


# Values on and just beyond the bounds (within and outside the tolerance), inf and nan.
_EDGE = [-2.0, -2.0 - 5e-8, -2.0 - 2e-7, 3.0, 3.0 + 5e-8, 3.0 + 2e-7, 0.0, np.inf, -np.inf, np.nan, 1e308]


@settings(max_examples=lanes.examples(200), deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.0, 0.2), st.booleans())
def test_state_bound_violations_match_a_plain_loop(seed, p_edge, infinite_bounds):
    rng = np.random.default_rng(seed)
    bounds = [(-2.0, 3.0), (-np.inf, 3.0) if infinite_bounds else (-2.0, 3.0), (-2.0, np.inf)]
    sys = _bounded_system(bounds)
    n, T = rng.integers(1, 4), rng.integers(1, 30)
    tr = rng.uniform(-1.9, 2.9, (n, T, 3))
    edge = rng.random(tr.shape) < p_edge
    tr[edge] = rng.choice(_EDGE, size=int(edge.sum()))
    labels = tuple(f"f{i}" for i in range(n))
    limit = int(rng.integers(1, 12))
    assert state_bound_violations(sys, tr, limit=limit, labels=labels) == bound_violations_loop(sys, tr, limit,
                                                                                                 labels)
    assert state_bound_violations(sys, tr, limit=limit) == bound_violations_loop(sys, tr, limit)


def test_value_range_decides_the_bounds_as_the_mask_does():
    from hypercheck.semantics.traces import outside_state_bounds, range_within_state_bounds, value_range

    sys = _bounded_system([(-2.0, 3.0), (-np.inf, np.inf)])
    rng = np.random.default_rng(7)
    for _ in range(500):
        tr = rng.uniform(-2.5, 3.5, (2, 5, 2)) if rng.random() < 0.5 else rng.uniform(-1, 1, (2, 5, 2))
        if rng.random() < 0.2:
            tr[tuple(rng.integers(0, s) for s in tr.shape)] = rng.choice([np.nan, np.inf, -np.inf, 3.0 + 1e-7])
        assert range_within_state_bounds(sys, *value_range(tr)) == (not outside_state_bounds(sys, tr).any())
