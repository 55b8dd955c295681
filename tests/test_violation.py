"""hypercheck.semantics.violation: the step a picture marks, against answers worked out by hand."""

from __future__ import annotations

import numpy as np

from hypercheck.core import Always, And, Atom, AtomKind, Binary, Const, Eventually, Or, Var
from hypercheck.semantics.violation import violation_time


def ge(c: float, trace: int = 0) -> Atom:
    """x >= c of the trace at prefix position ``trace``."""
    return Atom(AtomKind.COMPARE, (Binary("-", Var("x", 0, trace), Const(c)),))


def sig(*xs: float) -> np.ndarray:
    return np.array(xs, float)[:, None]


X = sig(0, -1, -2, -3, -2, -1)  # below -2.5 at step 3 only


def test_the_step_where_an_always_first_fails():
    assert violation_time(Always(0, 5, ge(-2.5)), [X]) == 3
    assert violation_time(Always(0, 5, ge(-1.5)), [X]) == 2  # first of steps 2, 3, 4
    assert violation_time(Always(4, 5, ge(-1.5)), [X]) == 4  # the window starts at 4


def test_a_formula_that_holds_has_no_violation():
    assert violation_time(Always(0, 5, ge(-3)), [X]) is None
    assert violation_time(Eventually(0, 5, ge(-2.5)), [X]) is None


def test_the_failure_is_followed_through_conjunctions_and_nested_always():
    # The first conjunct holds; the second fails at step 3.
    assert violation_time(And((Always(0, 5, ge(-3)), Always(0, 5, ge(-2.5)))), [X]) == 3
    # G[1, 2] G[0, 2] (x >= -2.5): the outer window's first failing step is 1 (its inner window
    # reaches step 3), and inside it, step 3.
    assert violation_time(Always(1, 2, Always(0, 2, ge(-2.5))), [X]) == 3
    # Over two traces, the one whose atom fails decides the step.
    Y = sig(0, 0, 0, 0, 0, -9)
    assert violation_time(And((Always(0, 5, ge(-2.5, 0)), Always(0, 5, ge(-2.5, 1)))), [sig(*[0] * 6), Y]) == 5


def test_an_operator_with_no_single_step_to_blame_is_blamed_where_it_is_evaluated():
    # G[0, 5] (x >= -2.5 | x >= 9): the Or fails at step 3 and no one step lies below it.
    assert violation_time(Always(0, 5, Or((ge(-2.5), ge(9)))), [X]) == 3
    # F[0, 5] (x >= 1) fails at step 0 as a whole.
    assert violation_time(Eventually(0, 5, ge(1)), [X]) == 0
    # A bare atom is evaluated at step 0.
    assert violation_time(ge(1), [X]) == 0
