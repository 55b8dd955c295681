"""The sound-relaxation strategy: nonlinear dynamics over a linear relaxation that holds every true trajectory.

Its "infeasible" is a proof that no plan exists; a solution of it is only a candidate,
validated on the true dynamics like every plan; between the two, the relaxation is refined
(split at the nodes whose relaxation error is largest) up to :data:`RELAX_REFINEMENTS` times.
"""

from __future__ import annotations

from ... import tolerances
from ..answer import Answer, SolveRecord
from ..backends import SolveStatus
from ..encode import Margins, Relaxed, RelaxationError, formula_is_affine
from ..encode.relax import refine
from ..plan import Planner, number, no_solution_reason
from ..verdict import RecordStatus, Truth

RELAX_REFINEMENTS = 10  # splits of a relaxation before it gives up
RELAX_CAP = tolerances.ANY_SOLUTION_CAP  # a relaxation asks for any solution (feasibility), not the most robust one


# ------------------------------------------------------------ sound relaxation
def relaxed(pl: Planner) -> Answer | None:
    """Decide a nonlinear problem on a sound relaxation of its dynamics; None when that decides nothing.

    Infeasible there means that no plan exists (a proof, confirmed like any exact
    infeasibility). A relaxed solution whose inputs satisfy the body on the true dynamics
    is a plan. Otherwise the loosest node is split at the solution (:func:`relax.refine`)
    and the MILP solved again, up to ``RELAX_REFINEMENTS`` times.
    """
    problem = pl.problem
    if problem.pins or problem.shares:
        pl.relax_note = "the sound relaxation does not take a robust plan's scenarios or checks yet"
        return None
    if problem.ties or not formula_is_affine(problem.body):
        pl.relax_note = "the sound relaxation needs affine predicates"
        return None
    splits: dict = {}
    for r in range(RELAX_REFINEMENTS + 1):
        if r and pl.limits.stop_reason() is not None:
            pl.relax_note = pl.limits.stop_reason()
            return None
        try:
            step = pl.solve(f"relaxation {r}", mode=Relaxed(splits), cuts=True,
                            margins=Margins("shared", 0.0, cap=RELAX_CAP), phase_one=True)
        except RelaxationError as exc:
            pl.solves.append(SolveRecord(phase="relaxation", status=RecordStatus.NOT_BUILT, seconds=0.0,
                                         encode_seconds=0.0, size={}, note=str(exc)))
            pl.relax_note = str(exc)
            return None
        res = step.res
        if res.status is SolveStatus.INFEASIBLE:
            pl.record(step)
            why = "after 1 refinement" if r == 1 else f"after {r} refinements"
            return pl.answer(Truth.UNSAT, True,
                             f"infeasible: proved on a sound relaxation of the nonlinear dynamics ({why})",
                             refinements=r)
        if not res.has_solution:
            pl.record(step)
            pl.relax_note = no_solution_reason(res, "the sound relaxation's MILP stopped")
            return None
        cand, t_val = pl.evaluate(step)
        pl.record(step, cand, t_val)
        pl.relaxed_inputs = cand.inputs
        if pl.good(cand):
            return pl.answer(Truth.SAT, True, "plan found (the relaxation's solution, validated on the"
                                                     " true dynamics)", cand, refinements=r)
        assert res.x is not None  # has_solution, checked above
        nxt = refine(step.enc.nodes, res.x, splits)
        if nxt is None:
            # Every node is tight at the solution: it is a true trajectory up to the rows'
            # tolerance, which satisfies the body only at margin 0 (a boundary case).
            pl.relax_note = (f"the sound relaxation's solution is a true trajectory up to its tolerance, with"
                             f" robustness {number(cand.robustness)}: a boundary case, not decided")
            return None
        splits = nxt
    pl.relax_note = (f"the sound relaxation stayed feasible after {RELAX_REFINEMENTS} refinements, with no"
                     " true solution found")
    return None
