"""What the planner, the encoder, the falsifier and CEGIS exchange: trace sources, instances, candidates.

An *instance* is one copy of the body to satisfy: for each prefix position, a
:class:`Decision` trace (the solver chooses its inputs; several instances may
share one) or a :class:`Fixed` trace (known states: a plan, a counterexample).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Union

import numpy as np

from .. import core as C
from ..semantics.traces import Trace, stack


@dataclass(frozen=True)
class Decision:
    """A trace the solver chooses: decision trace ``index`` of the MILP."""

    index: int


@dataclass(frozen=True, eq=False)
class Fixed:
    """A trace with known states ``(N+1, nx)``."""

    states: np.ndarray


Source = Union[Decision, Fixed]


@dataclass(frozen=True, eq=False)
class Instance:
    """One copy of the body: a source for each prefix position."""

    sources: tuple[Source, ...]

    def signals(self, decided: np.ndarray) -> list[np.ndarray]:
        """The states of every position, the decision traces' taken from ``decided (n_dec, N+1, nx)``."""
        return [decided[s.index] if isinstance(s, Decision) else s.states for s in self.sources]


@dataclass(frozen=True)
class Tie:
    """Decision trace ``trace`` *is* decision trace ``leader`` up to step ``until``.

    The MILP gives both the same columns for the states at steps ``0..until`` and the
    inputs at steps ``0..until-1`` (no equality rows); ``trace`` has dynamics rows of its
    own only from step ``until`` on.  A tie is a restriction: every plan of a tied MILP is
    a plan of the untied one, with ``trace``'s prefix a copy of ``leader``'s.
    """

    trace: int
    leader: int
    until: int


@dataclass(frozen=True)
class Problem:
    """SolvePlan's question: inputs for ``n_decision`` traces satisfying ``body`` in every instance.

    ``objective`` is minimised among the plans (None: any plan); ``margin_cap`` bounds the
    margin from above (the solver may stop at any plan reaching it); ``ties`` share the
    columns of trace prefixes (each tied trace's leader comes earlier and is not tied itself);
    ``min_robustness`` is the least robustness a plan must have (0: any plan that holds);
    ``prove_first`` says that a proof that no plan exists is the likely answer (a
    counterexample search after falsification found none), so nonlinear dynamics try
    their sound relaxation before the linearisation.
    """

    spec: C.Spec
    body: C.Formula
    n_decision: int
    instances: tuple[Instance, ...]
    objective: C.Objective | None = None
    margin_cap: float | None = None
    ties: tuple[Tie, ...] = ()
    min_robustness: float = 0.0
    prove_first: bool = False  # a counterexample search: try the relaxation's proof before linearising
    # A restriction of the question (only its plans count: a caller falls back to the whole
    # body when it has none), so a proof that it has no plan is worth nothing and is not sought.
    restriction: bool = False


@dataclass(frozen=True, eq=False)
class Judged:
    """Decision traces with the monitor's judgement of them on the true dynamics.

    ``satisfied`` is the Boolean semantics over every instance and only holds for
    traces of the system; ``robustness`` is the least over the instances; ``cost``
    is the objective's value on the true traces (None without an objective).
    """

    traces: tuple[Trace, ...]
    robustness: float
    satisfied: bool
    cost: float | None = None

    @property
    def inputs(self) -> np.ndarray:
        """``(n, N, nu)``."""
        return stack(self.traces)[0]

    @property
    def x0(self) -> np.ndarray:
        """``(n, nx)``."""
        return stack(self.traces)[1]

    @property
    def states(self) -> np.ndarray:
        """``(n, N+1, nx)``."""
        return stack(self.traces)[2]
