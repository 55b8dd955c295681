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

from dataclasses import dataclass, field

import numpy as np

from ... import core as C
from ...core.expr import linear_form, piecewise_form
from ...core.walk import atoms
from ...semantics.traces import snap_inputs
from ..milp import MILP
from ..problem import Problem
from .context import Context, Formulation, Margins, NeedsLinearisation, Reference
from .dynamics import add_dynamics
from .formula import add_formula
from .margins import add_margins
from .objective import add_objective
from .relax import RelaxationError, add_relaxed_dynamics

__all__ = ["EXACT", "Encoding", "Exact", "Formulation", "Linearised", "Margins", "Mode", "NeedsLinearisation",
           "Reference", "Relaxed", "RelaxationError", "encode", "formula_is_affine"]


@dataclass(frozen=True)
class Exact:
    """The dynamics and predicates as they are (they must be linear and affine): the MILP is the problem."""

    proves = True  # its infeasibility proves that the problem has no plan


@dataclass(frozen=True)
class Linearised:
    """Nonlinear dynamics and predicates linearised around ``reference`` (one step of sequential linearisation)."""

    reference: Reference
    proves = False  # its infeasibility only says that no plan is near the reference


@dataclass(frozen=True)
class Relaxed:
    """Nonlinear dynamics by their sound relaxation (:mod:`.relax`) after the refinement's ``splits`` (none at
    first); the predicates must be affine. Every true trajectory is in it."""

    splits: dict = field(default_factory=dict)
    proves = True  # every true trajectory is a solution, so its infeasibility is a proof


Mode = Exact | Linearised | Relaxed
EXACT = Exact()


@dataclass(frozen=True)
class Encoding:
    """The MILP and what is needed to read a solution back."""

    milp: MILP
    n_decision: int
    horizon: int
    system: C.System
    infeasible: str | None = None  # set when the bounds alone make the formula false
    nodes: tuple = ()  # a relaxation's nonlinear nodes (``relax.Node``), for refinement
    # The variables of each part of the model that a related model may share: ("trace", d), a
    # decision trace's own dynamics variables; ("instance", i), the formula variables of instance i.
    layout: dict = field(default_factory=dict)
    # The objective's convex terms (``2`` and ``squared`` norms): their epigraph columns hold only
    # tangent cuts, and the planner's loop of re-solves adds more (:mod:`.convex`).
    convex: tuple = ()

    def start_from(self, previous: "Encoding", x: np.ndarray, keys) -> np.ndarray:
        """A partial start for this MILP: ``x`` (a solution of ``previous``) on the sections ``keys``, NaN elsewhere.

        A section is carried over only where both encodings have it with the same number of
        variables, the same integrality, and ``x`` within this MILP's bounds on it: the mark
        of the same part encoded twice. Anything else stays unknown; a start changes only
        where the solver looks, never what it answers.
        """
        out = np.full(self.milp.n_vars, np.nan)
        for key in keys:
            new, old = self.layout.get(key), previous.layout.get(key)
            if new is None or old is None or len(new) != len(old) or not len(new):
                continue
            if not np.array_equal(self.milp.integrality[new], previous.milp.integrality[old]):
                continue
            v = x[old]
            lb, ub = self.milp.lb[new], self.milp.ub[new]
            if np.all((v >= lb - 1e-9 * (1 + np.abs(lb))) & (v <= ub + 1e-9 * (1 + np.abs(ub)))):
                out[new] = np.clip(v, lb, ub)
        return out

    def decode(self, sol: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(inputs (n, N, nu), initial states (n, nx))`` of the decision traces in a solution vector.

        Inputs are moved into their domains (a solver's integer is an integer within a
        tolerance); the start is clipped to the initial box, which the solver's can leave by
        a feasibility tolerance.  The states are not read: they are re-simulated.
        """
        g = self.milp.groups
        nu = len(self.system.inputs)
        us, x0s = [], []
        for d in range(self.n_decision):
            u = sol[g[f"u{d}"]] if nu else np.zeros((self.horizon, 0))
            us.append(snap_inputs(self.system, np.reshape(u, (self.horizon, nu))))
            x0s.append(np.clip(sol[g[f"x{d}"]][0], self.system.init.lo, self.system.init.hi))
        return np.array(us), np.array(x0s)


def encode(problem: Problem, *, mode: Mode = EXACT, margins: Margins = Margins(), phase_one: bool = True,
           cuts: bool = False, formulation: Formulation = Formulation()) -> Encoding:
    """The MILP asking the decision traces to satisfy every instance of the body.

    ``phase_one`` maximises the margin; otherwise the problem's objective is minimised
    (the margin held by ``margins``).  ``mode`` says how the dynamics and predicates are
    encoded: :class:`Exact` (raises :class:`NeedsLinearisation` when one is nonlinear),
    :class:`Linearised` around a reference, or :class:`Relaxed` (the sound relaxation of
    nonlinear dynamics; the predicates must be affine).  ``cuts`` adds
    the contradiction cuts between an atom and its complement.  ``formulation`` picks the
    form of unions and ``F`` windows (all exact; the default is the one the benchmarks chose).
    """
    spec = problem.spec
    ctx = Context(formulation)
    nodes: tuple = ()
    reference = mode.reference if isinstance(mode, Linearised) else None
    if isinstance(mode, Relaxed):
        if problem.ties or problem.pins or problem.shares:
            raise ValueError("a relaxation has no ties, pins or shares")
        states, nodes = add_relaxed_dynamics(ctx, spec.system, spec.horizon, problem.n_decision, mode.splits)
    else:
        states = add_dynamics(ctx, spec.system, spec.horizon, problem.n_decision, reference, problem.ties,
                              problem.pins, problem.shares, problem.unbounded)
    blocks = add_formula(ctx, problem.body, problem.instances, states, reference, cuts=cuts)
    add_margins(ctx, blocks, margins)
    add_objective(ctx, problem.objective, phase_one, problem.instances[0], states, spec.horizon, reference)
    return Encoding(ctx.builder.build(), problem.n_decision, spec.horizon, spec.system, ctx.infeasible, nodes,
                    dict(ctx.builder.sections), tuple(ctx.convex))


def formula_is_affine(f: C.Formula) -> bool:
    """True when every atom row of ``f`` is encoded exactly: affine in the states, or affine with
    ``abs`` of affine terms (:func:`~hypercheck.core.expr.piecewise_form`: an auxiliary column per
    ``abs``, a binary where its sign matters), so no row of ``f`` needs a linearisation."""
    return all(piecewise_form(r) is not None for a in atoms(f) for r in a.rows)
