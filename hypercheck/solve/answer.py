"""The one internal answer: what a planning strategy, the portfolio and CEGIS each return.

An :class:`Answer` says whether a sentence holds (:class:`Truth`), whether that is exact,
why not when it is not, and the evidence it rests on. The sentence depends on who asks:

* a planning strategy and the portfolio (``solve_instances``, ``solve_plan``) decide a
  SolvePlan problem: ``SAT`` when decision traces satisfy the body in every instance
  (validated on the true dynamics, ``judged`` holds them), ``UNSAT`` when none do;
* CEGIS decides a (sub)formula with quantifiers: ``E B0 . rest . body`` is ``SAT`` with
  the traces of its first block (and companions) in ``traces``; ``A B0 . rest . body`` is
  ``UNSAT`` with a counterexample in ``traces``. A counterexample search is a SolvePlan
  problem over the negated body, so there ``SAT`` is a counterexample, said as such.

``exact`` is about the truth value: a ``SAT`` shown by validated traces, or an ``UNSAT``
proved, is exact; a ``SAT`` that only no counterexample was found against, or an ``UNSAT``
only the linearisation reached, is not. ``UNKNOWN`` is never exact.

The command words (plan, infeasible, holds, violated) are made from an answer in one place,
:mod:`solve.verdict`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .verdict import CheckSource, RecordStatus, Truth

if TYPE_CHECKING:
    from ..semantics.traces import Trace
    from .encode import Encoding
    from .problem import Judged

__all__ = ["Answer", "SolveRecord"]


@dataclass(frozen=True, kw_only=True)
class SolveRecord:
    """One MILP solve, for reports."""

    phase: str
    status: RecordStatus
    seconds: float
    encode_seconds: float
    size: dict
    value: float | None = None
    true_robustness: float | None = None
    accepted: bool | None = None
    note: str = ""
    big_m: tuple[float, float] = (0.0, 0.0)  # (largest, median) big-M of this MILP
    validate_seconds: float = 0.0  # decoding, re-simulation and the monitor's check of its plan
    nodes: int | None = None  # branch-and-bound nodes the solver explored (None: not a MIP, or not solved)
    # Convex cost terms by outer approximation: the tangent cuts its re-solves added, and the
    # proved gap (absolute) between the solution's true cost and the lower bound (None: no bound).
    cuts: int = 0
    gap: float | None = None


@dataclass(frozen=True, kw_only=True)
class Answer:
    """A decided (or undecided) sentence (:class:`~.verdict.Truth`) and its evidence.

    The module docstring says who fills which field.

    ``optimal``: no plan whose robustness is at least the margin floor
    (:func:`tolerances.margin_floor`) costs less, within the MIP gap (exact decisions
    throughout); plans below the floor (on a boundary, robustness 0) are outside the claim.
    """

    truth: Truth
    exact: bool
    reasons: tuple[str, ...] = ()  # the account of the answer: why it is not exact, or not given
    optimal: bool = False
    not_optimal: str = ""  # why a plan whose solver said optimal is not claimed so (--confirm disagreed)
    # The plan's own solve's proved gap (absolute) when its objective has convex terms solved by
    # outer approximation (an exact solve only; None otherwise).
    gap: float | None = None
    # Evidence of CEGIS: traces by prefix position (a plan and its companions, a counterexample,
    # or the best candidate reached); how a counterexample check decided; a counterexample's
    # robustness of the body.
    traces: dict[int, Trace] = field(default_factory=dict)
    source: CheckSource | None = None
    robustness: float | None = None
    # Evidence of planning: the decision traces with the monitor's judgement (the plan, or the
    # best reached), every MILP solve, and how it was decided.
    judged: Judged | None = None
    solves: tuple[SolveRecord, ...] = ()
    linearised: bool = False  # decided by (or left undecided after) sequential linearisation
    big_m: tuple[float, float] = (0.0, 0.0)
    boundary: bool = False  # undecided only because the best robustness is 0 (``judged`` reaches it)
    refinements: int | None = None  # decided on the sound relaxation of the dynamics, after this many splits
    relaxation: str = ""  # why the sound relaxation decided nothing (when it was tried)
    # The exact MILP's encoding and solution ``judged`` was read from (linear dynamics), so a
    # related problem can start from it (``plan.Carry``); None otherwise.
    solution: tuple[Encoding, np.ndarray] | None = None

    @property
    def message(self) -> str:
        return "; ".join(self.reasons)
