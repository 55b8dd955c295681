"""The tolerances keep the order hypercheck/tolerances.py states, and every room uses the one value."""

from __future__ import annotations

from hypercheck import tolerances as T
from hypercheck.semantics import traces
from hypercheck.solve import cegis, milp, plan
from hypercheck.solve.strategies import relaxation as relaxation_strategy
from hypercheck.solve.encode import context, relax


def test_the_tolerances_keep_their_order():
    # What the solver may get wrong is below what makes a trajectory a trace, which is below a
    # boundary case of robustness, which is below a search's 'any solution' cap.
    assert T.SMALLEST_COEFFICIENT <= T.SOLVER_FEASIBILITY < T.TRACE < T.MARGIN < T.ANY_SOLUTION_CAP
    # A solution is refused only for more than the solver was allowed.
    assert T.SOLVER_FEASIBILITY < T.SOLUTION_ROWS and T.SOLVER_FEASIBILITY < T.INTEGRALITY
    # Rounding widenings stay at the solver's own scale: they never change what a row means.
    assert max(T.BOUND_SLACK, T.RELAXATION_ROW_SLACK) <= T.SOLVER_FEASIBILITY


def test_the_margin_floor_lifts_a_plan_above_the_solvers_tolerance():
    for want in (0.0, 0.5, -2.0, 1e3):
        lift = T.margin_floor(want) - want
        assert lift >= T.MARGIN * max(1.0, abs(want)) * (1 - 1e-6)  # up to the subtraction's rounding
        assert lift > T.SOLVER_FEASIBILITY * max(1.0, abs(want))


def test_every_room_names_the_one_value():
    assert traces.TOLERANCE == T.TRACE
    assert plan.EPS == T.MARGIN and relaxation_strategy.RELAX_CAP == T.ANY_SOLUTION_CAP
    assert cegis.MARGIN_CAP == T.ANY_SOLUTION_CAP
    assert milp.SMALLEST_COEFFICIENT == T.SMALLEST_COEFFICIENT
    assert context.SLACK == T.BOUND_SLACK and relax.ROW_SLACK == T.RELAXATION_ROW_SLACK
