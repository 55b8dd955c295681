"""Core formula and system to a MILP, and a solution vector back to named traces.

The encoding follows Raman et al. (the seed paper's reference [raman2014model])
with the refinements that make it small:

* the formula is put in negation normal form once, so every subformula has
  one polarity and only the "indicator = 1 implies the subformula holds"
  direction is encoded;
* a subformula is requested at a set of (time, indicator) pairs; conjunctions
  and ``G`` pass their indicator on (no variable), disjunctions and ``F`` choose
  with binaries (n - 1 of them for n alternatives, the last indicator can stay
  continuous), and a (subformula, time) requested under several indicators is
  encoded once under a continuous indicator that dominates them all;
* an atom (a box, a polytope, an equality) is a conjunction of rows under one
  indicator: a box in a disjunction costs one indicator, not one per face;
* each row's big-M is its own: the margin's upper bound minus the row's lower
  bound over the variable bounds (state bounds intersected with intervals
  propagated through the dynamics); rows that always hold are dropped, rows
  that can never hold force their indicator to 0;
* rows over fixed traces only (counterexamples, given signals) are constants:
  they need no variables, only a bound on the margin where they must hold.

Robustness is a margin variable ``rho``: every atom row must be ``>= rho``
when its indicator is 1.  In ``shared`` mode one margin serves all rows, so
``max rho`` is exactly the best plan's robustness (for linear dynamics and
affine rows).  In ``split`` mode equality rows get their own margin with a
floor, because an equality's robustness is capped by the tolerance and would
otherwise cap the region margin too.

The stages run in this order, each adding to one model: :mod:`.dynamics`
(variables and dynamics rows), :mod:`.formula` (indicator logic down to atom
rows), :mod:`.margins` (margins and big-M rows), :mod:`.objective`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ... import core as C
from ...core.expr import linear_form
from ...core.walk import atoms
from ..milp import MILP
from ..problem import Problem
from .context import Context, Margins, NeedsLinearisation, Reference
from .dynamics import add_dynamics
from .formula import add_formula
from .margins import add_margins
from .objective import add_objective

__all__ = ["Encoding", "Margins", "NeedsLinearisation", "Reference", "encode", "formula_is_affine"]


@dataclass(frozen=True)
class Encoding:
    """The MILP and what is needed to read a solution back."""

    milp: MILP
    n_decision: int
    horizon: int
    system: C.System
    infeasible: str | None = None  # set when the bounds alone make the formula false
    linearised: bool = False

    def decode(self, sol: np.ndarray) -> dict:
        """Inputs (rounded to their domains), initial states and margins of a solution vector."""
        g = self.milp.groups
        us, x0s, xs = [], [], []
        for d in range(self.n_decision):
            u = sol[g[f"u{d}"]] if self.system.inputs else np.zeros((self.horizon, 0))
            u = np.array(u, dtype=float).reshape(self.horizon, len(self.system.inputs))
            for k, decl in enumerate(self.system.inputs):
                if decl.domain == "int":
                    u[:, k] = np.round(u[:, k])
                elif decl.domain == "set":
                    vals = np.array(decl.values)
                    u[:, k] = vals[np.argmin(np.abs(u[:, k][:, None] - vals[None, :]), axis=1)]
                else:
                    u[:, k] = np.clip(u[:, k], decl.lo, decl.hi)
            x = np.array(sol[g[f"x{d}"]], dtype=float)
            us.append(u)
            xs.append(x)
            # The solver's start can sit a feasibility tolerance outside the initial box.
            x0s.append(np.clip(x[0], self.system.init.lo, self.system.init.hi))
        out = {"u": np.array(us), "x0": np.array(x0s), "x_model": np.array(xs)}
        out["rho"] = float(sol[g["rho"]][0])
        out["rho_eq"] = float(sol[g["rho_eq"]][0]) if "rho_eq" in g else out["rho"]
        return out


def encode(problem: Problem, *, reference: Reference | None = None, margins: Margins = Margins(),
           phase_one: bool = True) -> Encoding:
    """The MILP asking the decision traces to satisfy every instance of the body.

    ``phase_one`` maximises the margin; otherwise the problem's objective is minimised
    (the margin held by ``margins``).  Raises :class:`NeedsLinearisation` when the
    dynamics or a predicate is nonlinear and no ``reference`` is given.
    """
    spec = problem.spec
    ctx = Context()
    states = add_dynamics(ctx, spec.system, spec.horizon, problem.n_decision, reference)
    blocks, rows_linearised = add_formula(ctx, problem.body, problem.instances, states, reference)
    add_margins(ctx, blocks, margins)
    add_objective(ctx, problem.objective, phase_one, problem.instances[0], states, spec.horizon)
    return Encoding(ctx.builder.build(), problem.n_decision, spec.horizon, spec.system, ctx.infeasible,
                    states.linearised or rows_linearised)


def formula_is_affine(f: C.Formula) -> bool:
    """True when every atom row of ``f`` is affine in the states."""
    return all(linear_form(r) is not None for a in atoms(f) for r in a.rows)
