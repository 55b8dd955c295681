"""The sound relaxation of nonlinear dynamics: every true value satisfies every row, and it never proves a falsehood.

Three independent checks:
* random expressions over random boxes (hypothesis): every point of the box, with
  its nodes' true values, satisfies every envelope row, with and without splits;
* random rollouts of every nonlinear shipped spec satisfy the relaxed dynamics rows;
* on small nonlinear systems, a property the relaxation proves is never violated by
  any of thousands of sampled and bang-bang input sequences (the monitor decides).
"""

from __future__ import annotations

import itertools
import random
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hypercheck import api
from hypercheck import core as C
from hypercheck.core.interval import interval
from hypercheck.semantics.monitor import satisfaction
from hypercheck.semantics.simulate import simulate
from hypercheck.solve.encode.context import Context
from hypercheck.solve.encode.relax import RelaxationError, _Lin, _Relaxer, add_relaxed_dynamics
import lanes

ROOT = Path(__file__).resolve().parent.parent
X = [C.Var("x", 0), C.Var("x", 1)]


def _exprs():
    leaf = st.one_of(st.sampled_from(X), st.floats(-3, 3, allow_nan=False).map(C.Const))

    def grow(inner):
        return st.one_of(
            st.tuples(st.sampled_from(["sin", "cos", "exp", "abs", "sqrt", "tan", "log"]), inner).map(
                lambda p: C.Unary(*p)),
            st.tuples(st.sampled_from(["+", "-", "*", "/"]), inner, inner).map(lambda p: C.Binary(*p)),
            st.tuples(inner, st.sampled_from([2.0, 3.0, 0.5, -1.0])).map(lambda p: C.Binary("^", p[0], C.Const(p[1]))),
        )

    return st.recursive(leaf, grow, max_leaves=6)


def _check_rows(milp, v: np.ndarray) -> None:
    ax = milp.A @ v
    scale = 1.0 + abs(milp.A) @ np.abs(v)
    assert (ax >= milp.row_lo - 1e-12 * scale).all() and (ax <= milp.row_hi + 1e-12 * scale).all(), (
        np.min(ax - milp.row_lo), np.min(milp.row_hi - ax))
    assert (v >= milp.lb - 1e-12 * (1 + abs(v))).all() and (v <= milp.ub + 1e-12 * (1 + abs(v))).all()


def _fill(rel: _Relaxer, n: int, point: np.ndarray) -> np.ndarray | None:
    """The full vector at ``point``: the nodes' true values, and each split node's piece binaries."""
    v = np.zeros(n)
    v[:len(point)] = point
    return _complete(rel.nodes, v)


def _complete(nodes, v: np.ndarray) -> np.ndarray | None:
    """``v`` with every node's auxiliary set to its true value and its piece's binary on (None: undefined)."""
    for node in nodes:
        val = node.true_value(v)
        if not np.isfinite(val):
            return None  # undefined at this point: no true trajectory goes through it
        v[node.w] = val
        if node.lams:
            arg = node.args[node.split]
            z = arg.value(v)
            bounds = (arg.lo,) + node.pieces + (arg.hi,)
            k = min(int(np.searchsorted(bounds, z, side="right")) - 1, len(node.lams) - 1)
            v[node.lams[max(k, 0)]] = 1.0
    return v


def _relax(e: C.Expr, lo, hi, splits=None):
    ctx = Context()
    cols = ctx.builder.add_vars(2, lo, hi)
    rel = _Relaxer(ctx, splits or {})

    def env(v):
        return _Lin(np.array([cols[v.index]]), np.array([1.0]), 0.0, float(lo[v.index]), float(hi[v.index]))

    rel.expr(e, env, (0, 0, 0), {})
    rel.rows.flush(ctx)
    return ctx, rel


@settings(max_examples=lanes.examples(300), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(e=_exprs(), lo=st.lists(st.floats(-3, 3), min_size=2, max_size=2),
       width=st.lists(st.floats(0, 4), min_size=2, max_size=2), seed=st.integers(0, 2 ** 16))
def test_every_point_of_the_box_satisfies_every_envelope_row(e, lo, width, seed):
    lo = np.array(lo)
    hi = lo + np.array(width)
    try:
        ctx, rel = _relax(e, lo, hi)
    except RelaxationError:
        return  # unbounded over the box: refused, which is sound
    rng = np.random.default_rng(seed)
    # Split a few nodes at random inside their intervals, and relax again.
    splits = {}
    for node in rel.nodes:
        arg = node.args[node.split]
        if arg.hi > arg.lo and rng.random() < 0.5:
            splits[node.key] = tuple(sorted(rng.uniform(arg.lo, arg.hi, size=int(rng.integers(1, 3)))))
    ctx2, rel2 = _relax(e, lo, hi, splits)
    for c, r in ((ctx, rel), (ctx2, rel2)):
        milp = c.builder.build()
        points = np.concatenate([rng.uniform(lo, hi, size=(20, 2)),
                                 np.array(list(itertools.product(*zip(lo, hi))))])
        for p in points:
            v = _fill(r, milp.n_vars, p)
            if v is not None:
                _check_rows(milp, v)


def test_an_enclosure_contains_the_true_values():
    rng = np.random.default_rng(3)
    e = C.Binary("*", C.Unary("sin", X[0]), C.Binary("^", C.Binary("-", X[1], C.Unary("cos", X[0])), C.Const(2.0)))
    for _ in range(200):
        lo = rng.uniform(-5, 5, 2)
        hi = lo + rng.uniform(0, 7, 2)
        elo, ehi = interval(e, lambda v: (lo[v.index], hi[v.index]))
        p = rng.uniform(lo, hi, size=(50, 2))
        val = np.sin(p[:, 0]) * (p[:, 1] - np.cos(p[:, 0])) ** 2
        assert (val >= elo).all() and (val <= ehi).all()


def _nonlinear_specs():
    out = []
    for path in sorted((ROOT / "specs").rglob("*.hstl")):
        spec = api.load(path)
        from hypercheck.semantics.simulate import discrete_affine_model
        if spec.system.is_black_box:  # no equations to relax (specs/examples/blackbox_car.hstl)
            continue
        if discrete_affine_model(spec.system) is None:
            out.append(pytest.param(path, id=str(path.relative_to(ROOT))))
    return out


@pytest.mark.parametrize("path", _nonlinear_specs())
def test_rollouts_of_every_nonlinear_spec_satisfy_the_relaxed_dynamics(path):
    spec = api.load(path)
    sysm = spec.system
    N = spec.horizon
    ctx = Context()
    states, nodes = add_relaxed_dynamics(ctx, sysm, N, 1, {})
    milp = ctx.builder.build()
    rng = np.random.default_rng(0)
    lo = np.array([u.lo for u in sysm.inputs])
    hi = np.array([u.hi for u in sysm.inputs])
    s_lo = np.array([s.lo for s in sysm.states])
    s_hi = np.array([s.hi for s in sysm.states])
    checked = 0
    for _ in range(300):
        u = rng.uniform(lo, hi, size=(N, len(lo)))
        if rng.random() < 0.5:
            u = np.where(rng.random(u.shape) < 0.5, lo, hi)  # bang-bang: the corners of the box
        # Shrunk towards the bottom of the box by a random factor, so that long traces stay in bounds.
        u = lo + rng.uniform(0, 1) ** 2 * (u - lo)
        x0 = rng.uniform(sysm.init.lo, sysm.init.hi)
        x = simulate(sysm, x0, u)
        if not ((x >= s_lo) & (x <= s_hi)).all():
            continue  # not a trace of the system
        v = np.zeros(milp.n_vars)
        v[states.x[0]] = x
        v[states.u[0]] = u
        v = _complete(nodes, v)
        assert v is not None
        _check_rows(milp, v)
        checked += 1
        if checked == 20:
            break
    assert checked >= 10


SMALL = {
    "unicycle": (ROOT / "specs/paper/pre_opacity.hstl", ["px", "py"], 3),
    "pendulum": (None, ["x", "y"], 4),
}
PENDULUM = """
system pend
  state x in [-3, 3], y in [-3, 3]
  input u in [-1, 1]
  next x = x + 0.3 * y
  next y = y - 0.3 * sin(x) + 0.3 * u * cos(x)
  init x in [0.1, 0.3], y = 0
end
"""


def _system_text(name: str) -> str:
    path, _, _ = SMALL[name]
    if path is None:
        return PENDULUM
    text = path.read_text(encoding="utf-8")
    return text[:text.index("\nend\n") + 5]


def _cases(n: int, seed: int):
    rng = random.Random(seed)
    out = []
    for i in range(n):
        name = rng.choice(list(SMALL))
        _, states, H = SMALL[name]
        s = rng.choice(states)
        c = round(rng.uniform(-1.5, 2.5) if name == "pendulum" else rng.uniform(0, 3), 2)
        op = rng.choice(["<=", ">="])
        temporal = rng.choice(["G", "F"])
        lo = rng.randint(0, H - 1)
        f = f"forall a. {temporal}[{lo}, {H}] (a.{s} {op} {c})"
        out.append(pytest.param(_system_text(name) + f"horizon {H}\nformula {f}\n", id=f"{i}-{name}"))
    return out


@pytest.mark.family
@pytest.mark.parametrize("text", lanes.family(_cases(40, 2026), "test_the_relaxation_never_proves_what_sampling_violates"))
def test_the_relaxation_never_proves_what_sampling_violates(text):
    spec = api.loads(text)
    out = api.verify(spec)
    sysm = spec.system
    N = spec.horizon
    lo = np.array([u.lo for u in sysm.inputs])
    hi = np.array([u.hi for u in sysm.inputs])
    rng = np.random.default_rng(1)
    corners = np.array(list(itertools.product(*([[0, 1]] * (N * len(lo))))), dtype=float).reshape(-1, N, len(lo))
    us = np.concatenate([lo + corners * (hi - lo), rng.uniform(lo, hi, size=(3000, N, len(lo)))])
    x0 = rng.uniform(sysm.init.lo, sysm.init.hi, size=(len(us), len(sysm.states)))
    x = simulate(sysm, x0, us)
    s_lo = np.array([s.lo for s in sysm.states])
    s_hi = np.array([s.hi for s in sysm.states])
    x = x[((x >= s_lo) & (x <= s_hi)).all(axis=(1, 2))]
    sampled_violation = not satisfaction(spec.body, [x])[:, 0].all()
    if out.verdict == "holds":
        assert not sampled_violation, f"proved ({out.message}) but a sampled trace violates it"
    if sampled_violation:
        assert out.verdict == "violated", out.message


def test_the_unicycle_properties_under_specs_are_decided_as_their_files_say(capsys):
    # True ones proved on the relaxation, false ones violated with a validated counterexample.
    from hypercheck.cli import main

    assert main(["test", str(ROOT / "specs/unicycle"), "-q"]) == 0, capsys.readouterr().out


def test_a_relaxed_boundary_case_is_not_decided_and_says_so():
    # py starts at 6.5 and may stay there (v = 0): 'py >= 6.5' holds only at margin 0.
    text = (ROOT / "specs/unicycle/never_descends_early.hstl").read_text(encoding="utf-8")
    out = api.verify(api.loads(text.replace("a.py >= 6.4", "a.py >= 6.5")))
    assert out.verdict == "unknown" and any("boundary case" in r for r in out.reasons), out.reasons


def test_a_far_piece_does_not_cut_off_the_near_ones():
    # ((x^3)^3)^2 on x in [1.5, 5.5], its outer square split far out (pieces up to ~4.6e6): the
    # lower bound of the last piece is ~3.8e12, and written as const - M (M ~ 3.8e12) the bound
    # with that piece off carried M's rounding (~2e-4), which cut off x = 1.5 (hypothesis found it).
    x = C.Var("x", 0)
    e = C.Binary("^", C.Binary("^", C.Binary("^", x, C.Const(3.0)), C.Const(3.0)), C.Const(2.0))
    lo, hi = np.array([1.5, 0.0]), np.array([5.5, 0.0])
    _, rel = _relax(e, lo, hi)
    outer = rel.nodes[-1]
    ctx, rel = _relax(e, lo, hi, {outer.key: (1436124.60443522, 1949595.6514836336)})
    milp = ctx.builder.build()
    for p in (1.5, 2.0, 3.7, 5.5):
        v = _fill(rel, milp.n_vars, np.array([p, 0.0]))
        _check_rows(milp, v)
