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


@dataclass(frozen=True, eq=False)
class Pin:
    """Input columns ``columns`` of decision trace ``trace`` are fixed to ``values`` ``(N, len(columns))``.

    ``x0``, when given, fixes the initial state as well. A robust plan's check pins the
    candidate's controls and start and searches nature's disturbances; a scenario of the
    plan pins its disturbance sequence (``solve.cegis``).
    """

    trace: int
    columns: tuple[int, ...]
    values: np.ndarray
    x0: np.ndarray | None = None


@dataclass(frozen=True)
class Share:
    """Decision trace ``trace`` has the input columns ``columns`` and the initial state of decision trace ``leader``.

    The same variables: a robust plan's scenarios are the plan's run (its controls and its
    start), each under a disturbance of its own.
    """

    trace: int
    leader: int
    columns: tuple[int, ...]


def project(inputs: np.ndarray, x0: np.ndarray, pins: tuple[Pin, ...],
            shares: tuple[Share, ...]) -> tuple[np.ndarray, np.ndarray]:
    """``inputs (n, N, nu)`` and ``x0 (n, nx)`` with every pin and share applied exactly (copies when any applies).

    Whatever a strategy proposes, the traces judged are the ones the problem means: pinned
    columns at their values, shared columns and starts equal to their leader's.
    """
    if not pins and not shares:
        return inputs, x0
    u, x = np.array(inputs, dtype=float), np.array(x0, dtype=float)
    for p in pins:
        u[p.trace][:, list(p.columns)] = p.values
        if p.x0 is not None:
            x[p.trace] = p.x0
    for s in shares:  # a leader is never itself a sharing trace (the encoder's rule): one pass suffices
        u[s.trace][:, list(s.columns)] = u[s.leader][:, list(s.columns)]
        x[s.trace] = x[s.leader]
    return u, x


@dataclass(frozen=True)
class Problem:
    """SolvePlan's question: inputs for ``n_decision`` traces satisfying ``body`` in every instance.

    ``objective`` is minimised among the plans (None: any plan); ``margin_cap`` bounds the
    margin from above (the solver may stop at any plan reaching it); ``ties`` share the
    columns of trace prefixes (each tied trace's leader comes earlier and is not tied itself);
    ``min_robustness`` is the least robustness a plan must have (0: any plan that holds);
    ``prove_first`` says that a proof that no plan exists is the likely answer (a
    counterexample search after falsification found none), so nonlinear dynamics try
    their sound relaxation before the linearisation. ``pins`` and ``shares`` tie input
    columns of decision traces to values or to another trace's (robust plans).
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
    pins: tuple[Pin, ...] = ()  # input columns of decision traces fixed to values
    shares: tuple[Share, ...] = ()  # input columns of decision traces that are another's
    # Decision traces whose states may leave the state bounds (a robust plan's run under nature's
    # search: leaving them is a counterexample, which the body then says): no bound rows for them.
    unbounded: tuple[int, ...] = ()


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
