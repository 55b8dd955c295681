"""The planning portfolio: which strategy decides a SolvePlan problem, in what order, with what fallback.

Each strategy is a unit with one contract: ``accepts(planner)`` says whether it applies to
the planner's problem, and ``run(planner)`` gives an :class:`~.answer.Answer`, or None when it
decided nothing (the next strategy is tried).  They share one :class:`Planner`: its budget,
backend, solve records and the notes one strategy leaves for another (the sound
relaxation's last inputs, which the linearisation may start from; why it proved nothing).

The order, in full:

* linear dynamics and affine predicates: the **exact MILP** (two phases), which always decides;
* nonlinear, a counterexample search (``prove_first``: after falsification found none, "no
  solution" is the likely answer): the **sound relaxation** first (its "infeasible" is a
  proof), then **leader first** where the body has a guard on a leader, else the **sequential
  linearisation**;
* nonlinear otherwise: **leader first**, else the **linearisation**; and when neither found a
  plan, the **sound relaxation**, which may still prove that none exists (not for a
  ``restriction`` of the question, whose caller throws such a proof away).

A search that finds no plan is the answer unless a proof comes after it; its outcome then
carries why the relaxation proved nothing.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

import numpy as np

from . import backends
from .backends import SolverBackend
from .limits import Limits
from .answer import Answer
from .verdict import Truth
from .plan import Carry, Planner, instances_of, is_nonlinear
from .problem import Problem
from .strategies import exact, leader, linearisation, relaxation
from .. import core as C


def _nonlinear(planner: Planner) -> bool:
    p = planner.problem
    return is_nonlinear(p.spec, p.body, p.objective)


class Strategy(Protocol):
    """One way of deciding a SolvePlan problem."""

    name: str

    def accepts(self, planner: Planner) -> bool:
        """Whether this strategy applies to the planner's problem."""

    def run(self, planner: Planner) -> Answer | None:
        """Its decision, or None when it decided nothing."""


class ExactMILP:
    """Linear dynamics and affine predicates: the exact two-phase MILP and the boundary rules (:mod:`.strategies.exact`)."""

    name = "exact MILP"

    def accepts(self, planner: Planner) -> bool:
        return not _nonlinear(planner)

    def run(self, planner: Planner) -> Answer:
        return exact.linear(planner)


class SoundRelaxation:
    """Nonlinear dynamics over a sound relaxation (:mod:`.strategies.relaxation`): a proof, a validated plan, or nothing."""

    name = "sound relaxation"

    def accepts(self, planner: Planner) -> bool:
        # It notes why itself when the body does not suit it (ties, non-affine predicates).
        return _nonlinear(planner)

    def run(self, planner: Planner) -> Answer | None:
        out = relaxation.relaxed(planner)
        if out is None and planner.start is None and planner.relaxed_inputs is not None:
            # The relaxation's last solution is close to the true dynamics where its nodes are
            # tight: a better first reference for a search after it than constant inputs.
            planner.start = planner.relaxed_inputs
        return out


class LeaderFirst:
    """Several decision traces with a guard on the first: the leader alone, then the others (:mod:`.strategies.leader`)."""

    name = "leader first"

    def accepts(self, planner: Planner) -> bool:
        return _nonlinear(planner) and planner.seeding

    def run(self, planner: Planner) -> Answer | None:
        return leader.by_leader(planner, planner.limits.lin_iterations)


class Linearisation:
    """Sequential linearisation with a trust region (:mod:`.strategies.linearisation`): finds plans, proves nothing."""

    name = "sequential linearisation"

    def accepts(self, planner: Planner) -> bool:
        return _nonlinear(planner)

    def run(self, planner: Planner) -> Answer:
        return linearisation.nonlinear(planner, planner.limits.lin_iterations)


EXACT, RELAXATION, LEADER, LINEARISATION = ExactMILP(), SoundRelaxation(), LeaderFirst(), Linearisation()


def order(planner: Planner) -> tuple[tuple[Strategy, ...], tuple[Strategy, ...]]:
    """``(searches, proofs after them)``: the searches run until one decides; the proofs only if none planned.

    A counterexample search puts the relaxation's proof first (it is the likely answer), as a
    search of its own that may also give a plan.
    """
    if not _nonlinear(planner):
        return (EXACT,), ()
    if planner.problem.prove_first:
        return (RELAXATION, LEADER, LINEARISATION), ()
    if planner.problem.restriction:  # only its plans count: a proof of no plan would be thrown away
        return (LEADER, LINEARISATION), ()
    return (LEADER, LINEARISATION), (RELAXATION,)


def decide(planner: Planner) -> Answer:
    """The portfolio: the planner's problem decided by the strategies of :func:`order`, with their fallbacks.

    The first search that decides something gives the answer; if that is no plan, the proofs
    after the searches may still prove that none exists.
    """
    searches, proofs = order(planner)
    out = next((got for s in searches if s.accepts(planner) and (got := s.run(planner)) is not None), None)
    if out is None:  # the linearisation always answers, and the exact MILP too: a bug if reached
        raise AssertionError("no planning strategy accepted the problem")
    if out.truth is Truth.SAT:
        return out
    for strategy in proofs:
        if strategy.accepts(planner) and (proof := strategy.run(planner)) is not None:
            return proof
    if planner.relax_note:
        out = dataclasses.replace(out, relaxation=planner.relax_note, solves=tuple(planner.solves))
    return out


def solve_instances(problem: Problem, limits: Limits, backend: SolverBackend | None = None,
                    start: np.ndarray | None = None, carry: Carry | None = None) -> Answer:
    """Inputs for the problem's decision traces that satisfy its body in every instance.

    ``start``: first inputs ``(n_decision, N, nu)`` of a linearisation (nonlinear dynamics);
    ``carry``: a partial start of the first exact MILP from a related problem's (linear dynamics).
    """
    return decide(Planner(problem, limits, backend or backends.get(limits.solver), start=start, carry=carry))


def solve_plan(spec: C.Spec, *, body: C.Formula | None = None, fixed: dict[int, np.ndarray] | None = None,
               limits: Limits | None = None, use_objective: bool = True,
               backend: SolverBackend | None = None) -> Answer:
    """Inputs for the prefix's free traces that satisfy ``body`` (default: the spec's) with the fixed ones."""
    body = body if body is not None else spec.body
    if body is None:
        raise ValueError("the spec has no formula")
    n_dec, instances = instances_of(spec, fixed)
    problem = Problem(spec, body, n_dec, instances, spec.objective if use_objective else None)
    return solve_instances(problem, limits or Limits.of(spec.options), backend)
