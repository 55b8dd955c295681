"""abs in a comparison is solved exactly (issue 34): 'abs(r.px - s.px) <= d' is two affine rows,
'abs(e) >= c' a disjunction, with the same robustness exactly; the spec is then an exact MILP,
its optimum proved, equal to the closed form and to the spec written without abs."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hypercheck import api
from hypercheck.core import Always, And, Atom, AtomKind, Eventually, Not, Or
from hypercheck.core.expr import Binary, Const, Unary, Var
from hypercheck.core.normal import split_abs
from hypercheck.semantics.monitor import robustness, satisfaction
import lanes

X0, X1 = Var("x", 0, 0), Var("x", 0, 1)


def _expr(draw, depth=0):
    leaf = st.one_of(st.just(X0), st.just(X1), st.floats(-3, 3).map(Const))
    e = draw(leaf)
    for _ in range(draw(st.integers(0, 2))):
        op = draw(st.sampled_from(["+", "-", "*"]))
        e = Binary(op, e, draw(leaf)) if op != "*" else Binary("*", Const(draw(st.floats(-2, 2))), e)
    if depth < 1 and draw(st.booleans()):
        e = Unary("abs", _expr(draw, depth + 1))  # abs inside abs
    return e


@st.composite
def _row(draw):
    e, x = _expr(draw), _expr(draw)
    a = Unary("abs", e)
    c = draw(st.sampled_from([2.0, 0.5, 0.0, -0.0, -1.5, -3.0]))
    scaled = draw(st.sampled_from([Binary("*", Const(c), a), Binary("*", a, Const(c))]))
    terms = [a, Unary("neg", a), scaled]
    term = draw(st.sampled_from(terms))
    shapes = [term, Binary("-", x, term), Binary("-", term, x), Binary("+", term, x), Binary("+", x, term),
              Binary("*", x, a), x]  # the last two stay as they are
    return draw(st.sampled_from(shapes))


@st.composite
def _formula(draw, depth=0):
    atom = Atom(AtomKind.COMPARE, tuple(draw(st.lists(_row(), min_size=1, max_size=3))), draw(st.booleans()))
    if depth >= 2 or draw(st.booleans()):
        return atom
    kind = draw(st.sampled_from(["not", "and", "or", "F", "G"]))
    a, b = draw(_formula(depth + 1)), draw(_formula(depth + 1))
    return {"not": Not(a), "and": And((a, b)), "or": Or((a, b)), "F": Eventually(0, 2, a), "G": Always(1, 2, a)}[kind]


@settings(max_examples=lanes.examples(300), deadline=None)
@given(_formula(), st.integers(0, 2**32 - 1))
def test_splitting_abs_keeps_robustness_and_truth_exactly(f, seed):
    """Equal as floating-point numbers (== ; a zero may come back as -0.0, which compares equal and
    has the same truth), nan where the original is nan."""
    rng = np.random.default_rng(seed)
    # Values with ties and zeros (abs's kink), and signs of every kind.
    sig = [rng.choice([-2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 3.0], size=(4, 6, 1)) for _ in range(2)]
    g = split_abs(f)
    assert np.array_equal(robustness(g, sig), robustness(f, sig), equal_nan=True)
    assert np.array_equal(satisfaction(g, sig), satisfaction(f, sig))


PAIR = """system pair
  state x in [0, 10], y in [0, 10]
  input u in [-1, 1], v in [-1, 1]
  next x = x + u
  next y = y + v
  init x = 0, y = {y0}
end
"""

SPEC = PAIR.format(y0=5) + """horizon 8
param d = 1
{defs}
formula exists a. F[2, 8] close(a) & G[0, 8] apart(a)
minimize effort(a)
"""
WITH_ABS = "define close(r) = abs(r.x - r.y) <= d\ndefine apart(r) = abs(r.x - 3) >= 1"
WITHOUT = "define close(r) = -d <= r.x - r.y & r.x - r.y <= d\ndefine apart(r) = r.x - 3 >= 1 | 3 - r.x >= 1"


def test_a_spec_with_abs_is_an_exact_milp_with_the_closed_form_optimum():
    """From x = 0, y = 5, closing the gap to 1 takes 4 units of movement, and x may stay <= 2 (out of
    (2, 4)): the least effort is 4. With abs the spec was linearised, 'not proved optimal'."""
    out = api.synth(api.loads(SPEC.format(defs=WITH_ABS), "abs.hstl"))
    assert str(out.status) == "plan" and not out.linearised
    assert out.optimal and abs(out.cost - 4.0) <= 1e-6 * 4
    plain = api.synth(api.loads(SPEC.format(defs=WITHOUT), "plain.hstl"))
    assert plain.optimal and abs(plain.cost - out.cost) <= 1e-9 * 4
    # The plan satisfies the formula as written, abs and all (the monitor of the original spec).
    check = api.monitor(api.loads(SPEC.format(defs=WITH_ABS), "abs.hstl"), out.traces[:1])
    assert check.satisfied


# ---------------------------------------------------------------- abs inside sums, nested
# A row that is affine plus constant multiples of abs of such (any depth) gets one column per abs
# (and a binary where the sign of its argument is free and a larger column would help): exact, so
# the MILP's best margin is the maximum of the expression. The references: a grid (a lower bound of
# the maximum) and the monitor at the MILP's own point (an upper bound of what it may claim).
BOX = """system s
  state x in [-2, 2], y in [-2, 2]
  input u in [-4, 4], v in [-4, 4]
  next x = x + u
  next y = y + v
  init x = 0, y = 0
end
horizon 1
formula exists a. G[1, 1] ({row})
"""


@st.composite
def _pw(draw, depth=0):
    """A piecewise-affine expression as (text, function of x and y)."""
    kx, ky, k0 = (draw(st.sampled_from([-1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0])) for _ in range(3))
    text, fns = [f"{k0}", f"{kx} * a.x", f"{ky} * a.y"], [lambda x, y, k0=k0, kx=kx, ky=ky: k0 + kx * x + ky * y]
    for _ in range(draw(st.integers(1 if depth == 0 else 0, 2))):
        c = draw(st.sampled_from([-2.0, -1.0, -0.5, 0.5, 1.0, 3.0]))
        inner_t, inner_f = draw(_pw(depth + 1)) if depth < 2 else ("a.x - a.y", lambda x, y: x - y)
        text.append(f"{c} * abs({inner_t})" if draw(st.booleans()) else f"abs({inner_t}) * {c}")
        fns.append(lambda x, y, c=c, g=inner_f: c * np.abs(g(x, y)))
    return " + ".join(f"({t})" for t in text), (lambda x, y: sum(f(x, y) for f in fns))


def _best_margin(row: str):
    from hypercheck.solve import backends
    from hypercheck.solve.encode import Margins, encode
    from hypercheck.solve.limits import Limits
    from hypercheck.solve.problem import Problem
    from hypercheck.solve.plan import instances_of

    spec = api.loads(BOX.format(row=row), "box.hstl")
    n, instances = instances_of(spec, {})
    enc = encode(Problem(spec, spec.body, n, tuple(instances), None), margins=Margins("shared"))
    res = backends.get("highs").solve(enc.milp, Limits.of(spec.options))
    rho = float(res.x[enc.milp.groups["rho"]].reshape(-1)[0])
    return enc, res, rho


@settings(max_examples=lanes.examples(40), deadline=None)
@given(_pw(), st.booleans())
def test_abs_in_sums_and_nested_is_encoded_exactly(pw, larger):
    text, f = pw
    row = f"{text} >= 0" if larger else f"{text} <= 0"
    sign = 1.0 if larger else -1.0
    enc, res, rho = _best_margin(row)
    assert enc.milp.size()["variables"] > 0
    xs = np.linspace(-2, 2, 81)
    X, Y = np.meshgrid(xs, xs)
    grid_best = float((sign * f(X, Y)).max())
    tol = 1e-6 * (1 + abs(grid_best))
    assert rho >= grid_best - tol  # no point of the box is lost
    x, y = (float(v) for v in res.x[enc.milp.groups["x0"]].reshape(2, 2)[1])  # the state at step 1
    assert sign * f(x, y) >= rho - 1e-5 * (1 + abs(rho))  # and no margin is claimed that the point lacks


L1 = PAIR.format(y0=0) + """horizon 10
formula exists a. F[0, 10] ({goal}) & G[0, 10] ({avoid})
minimize effort(a, 1)
"""


def test_an_l1_ball_goal_and_a_nested_abs_obstacle_are_exact_and_equal_their_expansion():
    """Reach the L1 ball |x - 6| + |y - 6| <= 1, staying out of the band 1 <= |x - 3| ... written with
    abs in sums and nested, then as the rows and disjunctions they mean: the same proved optimum."""
    with_abs = L1.format(goal="abs(a.x - 6) + abs(a.y - 6) <= 1", avoid="abs(abs(a.x - 3) - 1) >= 0.5 | a.y >= 2")
    expanded = L1.format(
        goal="a.x + a.y <= 13 & a.x - a.y <= 1 & a.y - a.x <= 1 & a.x + a.y >= 11",
        avoid="a.x <= 1.5 | (a.x >= 2.5 & a.x <= 3.5) | a.x >= 4.5 | a.y >= 2")
    out = api.synth(api.loads(with_abs, "abs.hstl"))
    ref = api.synth(api.loads(expanded, "rows.hstl"))
    assert str(out.status) == "plan" and not out.linearised and out.optimal and ref.optimal
    assert abs(out.cost - ref.cost) <= 1e-6 * (1 + ref.cost)
    assert api.monitor(api.loads(with_abs, "abs.hstl"), out.traces[:1]).satisfied


# ---------------------------------------------------------------- what forced a linearisation
def test_the_report_names_the_update_and_the_predicate_that_force_a_linearisation():
    """A product of states is truly nonlinear: the JSON names it with its line and column, and the
    report row shows path:line:col; the abs beside it does not force anything."""
    text = L1.format(goal="abs(a.x - 6) + abs(a.y - 6) <= 1", avoid="a.x * a.y <= 30")
    spec = api.loads(text, "mixed.hstl")
    out = api.synth(spec)
    line_no = next(k for k, line in enumerate(text.splitlines(), 1) if "a.x * a.y" in line)
    col = text.splitlines()[line_no - 1].index("a.x * a.y") + 1
    (part,) = out.linearised_by
    assert out.linearised and part.what == "predicate 'a.x * a.y <= 30'"
    assert (part.span.line, part.span.column) == (line_no, col)
    doc = api.to_dict(out)
    assert doc["linearised_by"] == [{"line": line_no, "column": col, "what": "predicate 'a.x * a.y <= 30'"}]
    assert f"mixed.hstl:{line_no}:{col} predicate 'a.x * a.y <= 30'" in " ".join(api.report(out).split())
    exact = api.synth(api.loads(L1.format(goal="abs(a.x - 6) + abs(a.y - 6) <= 1", avoid="a.y >= 0"), "ok.hstl"))
    assert not exact.linearised and exact.linearised_by == () and api.to_dict(exact)["linearised_by"] == []


def test_nonlinear_updates_are_named_where_they_are_written():
    import pathlib

    path = "specs/paper/pre_opacity.hstl"
    lines = pathlib.Path(path).read_text().splitlines()
    spec = api.load(path)
    from hypercheck.core.expr import linear_form
    from hypercheck.solve.plan import is_nonlinear, nonlinear_parts

    parts = nonlinear_parts(spec, spec.body, spec.objective)
    assert is_nonlinear(spec, spec.body, spec.objective) and parts
    for p in parts:
        word, state = p.what.split()
        assert word == "next" and lines[p.span.line - 1][p.span.column - 1:].startswith(f"next {state}")
    # The updates that are affine (the heading's) are not named.
    assert {p.what for p in parts} == {f"next {s.name}" for s, e in zip(spec.system.states, spec.system.update)
                                       if linear_form(e) is None}
