"""Every numerical tolerance of hypercheck, what it is for, and the order they must keep.

One module, numpy-free, in the foundation: the rooms that use a tolerance import it from here
and name it as they always have (``plan.EPS``, ``traces.TOLERANCE``, ...).  From the smallest:

``SMALLEST_COEFFICIENT``  1e-9 absolute
    A MILP coefficient at or below this is dropped before a solver sees it, soundly (the row
    is widened by what it could contribute): HiGHS drops them silently (``small_matrix_value``).
``SOLVER_FEASIBILITY``  1e-9 absolute
    The primal and MIP feasibility tolerances HiGHS is handed: how far its solution may violate
    a row.  A plan is re-simulated and re-checked anyway; this bounds how far a solver's
    "margin m" may be from a true margin of m.
``BOUND_SLACK``  1e-9 relative
    The widening of computed variable bounds and big-M (rounding), never a change of meaning.
``RELAXATION_ROW_SLACK``  1e-9 relative
    The loosening of every row of the sound relaxation of nonlinear dynamics (rounding).
``TRACE``  1e-7 absolute
    How far a trajectory may leave a state bound (or an input its range) and still be a trace
    of the system: above the solver's feasibility tolerance, so that a solver's trajectory on
    a bound stays a trace.
``SOLUTION_ROWS``  1e-6 relative
    How far a solver's solution may violate a row of the model it was handed before it is
    refused (``MILP.check_solution``): above the feasibility tolerance the solver was given.
``INTEGRALITY``  1e-5 absolute
    How far an integer variable of a solution may be from an integer before it is refused
    (solvers' own integrality tolerances are 1e-6 to 1e-9).
``MARGIN``  1e-6 (relative above 1)
    A robustness closer to 0 than this is a boundary case, not a verdict; the margin floor
    every plan's rows are held to lifts ``min_robustness`` by it (``plan.margin_floor``), so a
    plan's true robustness is positive despite the solver's tolerances.  It must stay above
    ``TRACE`` and ``SOLVER_FEASIBILITY``.
``ANY_SOLUTION_CAP``  1e-3
    The margin cap of a search that needs any solution (a counterexample search, a candidate
    on a finite input space, a relaxation): well above ``MARGIN``, far below any data.

``tests/test_tolerances.py`` checks the order.
"""

from __future__ import annotations

SMALLEST_COEFFICIENT = 1e-9
SOLVER_FEASIBILITY = 1e-9
BOUND_SLACK = 1e-9
RELAXATION_ROW_SLACK = 1e-9
TRACE = 1e-7
SOLUTION_ROWS = 1e-6
INTEGRALITY = 1e-5
MARGIN = 1e-6
ANY_SOLUTION_CAP = 1e-3


def margin_floor(min_robustness: float) -> float:
    """The margin a plan's rows are held to: ``min_robustness``, lifted just above it.

    The lift (``MARGIN``, relative above 1) keeps the true robustness of the re-simulated plan at
    least ``min_robustness`` despite the solver's feasibility tolerance, and strictly positive
    with the default 0, where a strict predicate must hold. A plan reported optimal is optimal
    among the plans of at least this robustness.
    """
    return min_robustness + MARGIN * max(1.0, abs(min_robustness))
