"""What the encoding stages share: the MILP being built, the first reason it cannot hold, the options."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from ... import tolerances
from ..milp import Builder

ONE = -1  # the indicator of something that must hold
SLACK = tolerances.BOUND_SLACK  # relative widening of computed bounds (rounding), never a change of meaning
INF_BOUND = 1e9  # bounds beyond this are treated as absent when computing big-M


class NeedsLinearisation(Exception):
    """The dynamics or a row is nonlinear and no reference trajectory was given."""


@dataclass(frozen=True)
class Reference:
    """Reference rollouts of the decision traces (for linearisation) and the trust region on inputs."""

    x: np.ndarray  # (n_dec, N+1, nx)
    u: np.ndarray  # (n_dec, N, nu)
    radius: np.ndarray | None = None  # absolute trust-region half-width on inputs, (nu,) or (n_dec, N, nu); None: none
    state_radius: np.ndarray | None = None  # (N+1, nx) or (nx,): the same for states (inf: unlimited)


@dataclass(frozen=True)
class Margins:
    """How robustness margins are laid out: one shared by every row, or equalities on their own.

    ``boolean``: the Boolean semantics at the boundary: non-strict rows must be ``>= 0``
    (a margin fixed at 0) and the margin variable serves the strict rows only, so its
    maximum is positive exactly when some plan satisfies every predicate as written.
    """

    mode: Literal["shared", "split", "boolean"] = "shared"
    region_floor: float | None = None  # lower bound of the (shared or region) margin
    equal_floor: float | None = None  # split mode: lower bound of the equality margin
    cap: float | None = None  # upper bound of the margins: any plan with this margin will do


@dataclass(frozen=True)
class Formulation:
    """How disjunctions and ``F`` windows become rows (every choice is exact; they differ in strength).

    A disjunctive node that flattens to a disjunction of polytopes (conjunctions of affine
    rows, at one step or several) can take the convex-hull (disaggregated) form, whose LP
    relaxation is the convex hull of the union, instead of one big-M row per face:

    * ``unions``: a disjunction ``|`` of polytopes (``p in A | p in B``), ``"hull"`` or ``"bigm"``;
    * ``faces``: the same for a disjunction of single rows at one step (a negated box);
    * ``eventually``: ``F[a, b]`` as ``"hull"`` (when its body flattens: an atom, a union,
      ``G`` of a polytope), or by choice binaries: ``"free"`` (at least one chosen),
      ``"one"`` (exactly one), ``"chain"`` (exactly one, branched on the monotone "reached by
      step j" binaries whose differences are the choices).  A body that does not flatten
      is encoded by choice binaries under ``"hull"``, chosen as ``choices`` says;
    * ``choices``: how the alternatives of a disjunction ``|`` in big-M form, of ``U`` and of
      such an ``F`` are chosen: ``"one"`` (their indicators add up to the indicator of the
      whole: exactly one where it must hold, a set partition) or ``"any"`` (at least one).
      Both are exact: a plan in which several alternatives hold keeps one of them.

    The defaults are the ones the benchmarks chose (``docs/encoding.md``).
    """

    unions: Literal["hull", "bigm"] = "bigm"
    faces: Literal["hull", "bigm"] = "bigm"
    eventually: Literal["hull", "free", "one", "chain"] = "hull"
    choices: Literal["one", "any"] = "one"


class Context:
    """The model under construction and the first reason found that the body cannot hold."""

    def __init__(self, formulation: Formulation = Formulation()):
        self.builder = Builder()
        self.infeasible: str | None = None
        self.formulation = formulation
        self.convex: list = []  # the objective's convex terms (encode/convex.py), for outer approximation

    def infeasible_because(self, why: str) -> None:
        """Record ``why`` the formula cannot hold, unless an earlier stage already found a reason."""
        self.infeasible = self.infeasible or why

    def forbid(self, ind: np.ndarray, why: str) -> None:
        """The subformulas under indicators ``ind`` cannot hold: force them off (a must-hold one: infeasible)."""
        if (ind == ONE).any():
            self.infeasible_because(why)
        free = ind[ind != ONE]
        if len(free):
            self.builder.tighten_ub(free, 0.0)
