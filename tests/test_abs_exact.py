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


SPEC = """system pair
  state x in [0, 10], y in [0, 10]
  input u in [-1, 1], v in [-1, 1]
  next x = x + u
  next y = y + v
  init x = 0, y = 5
end
horizon 8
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
