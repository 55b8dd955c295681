"""What every command returns: plain data carrying everything a report, a JSON document or a picture needs.

Nothing downstream recomputes or decides anything from these: verdicts,
certainty and trace roles are filled in by the engine (``solve.engine``) with
the rules of ``solve.verdict``; presentation only renders them.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from functools import cached_property
from html import escape
from typing import TYPE_CHECKING

import numpy as np

from .. import core as C
from ..errors import Span
from ..tolerances import margin_floor
from ..traceio import SignalSet
from .verdict import Certainty, How, SynthStatus, TraceRole, Verdict

if TYPE_CHECKING:  # annotations only: reading an outcome needs no solver
    from ..semantics.monitor import Choice
    from .cegis import Round
    from .answer import SolveRecord


def _deprecated_iterations(rounds):
    warnings.warn("the outcome's 'iterations' is now 'rounds' (CEGIS rounds; 'iterations' are the linearisation's"
                  " steps); the JSON document's key is unchanged", DeprecationWarning, stacklevel=3)
    return rounds


def _where(spec: C.Spec) -> str:
    return f"{spec.path!r}" if spec.path else f"system {spec.system.name!r}"


def _rob(v) -> str:
    return "none" if v is None else f"{v + 0.0:.6g}"


def _violation_step(spec: C.Spec, signals) -> int | None:
    """The step at which traces (one per quantifier, in prefix order) violate the body, if one step is to blame."""
    if spec.body is None or signals is None or len(signals) != len(spec.prefix):
        return None
    from ..semantics.violation import violation_time  # the monitor: only when a picture asks

    return violation_time(spec.body, list(signals))


def _traces_text(names, roles) -> str:
    return ", ".join(f"{n} ({r})" for n, r in zip(names, roles)) or "none"


def _html(title: str, rows: list[tuple[str, str]]) -> str:
    """A small HTML table (a notebook's rich display of an outcome): the title, then one row per field.

    Plain string formatting with every value escaped: outcomes are plain data, and nothing here
    may import the presentation layer (docs/architecture.md).
    """
    body = "".join(f"<tr><th style=\"text-align:left\">{escape(k)}</th><td style=\"text-align:left\">{escape(v)}</td>"
                   "</tr>" for k, v in rows)
    return f"<table><caption style=\"text-align:left\"><b>{escape(title)}</b></caption>{body}</table>"


def _table(spec: C.Spec, names, inputs, traces, name: str | None) -> dict[str, np.ndarray]:
    """Columns of one shown trace: ``t``, its states, and its inputs (nan at the last step, which has none)."""
    if traces is None:
        raise ValueError("this outcome has no traces")
    k = 0 if name is None else names.index(name)
    x = traces[k]
    out = {"t": np.arange(len(x))}
    out.update({s: x[:, i] for i, s in enumerate(spec.system.state_names)})
    u = inputs[k] if inputs is not None else np.zeros((len(x) - 1, 0))
    for i, n in enumerate(spec.system.input_names):
        out[n] = np.append(u[:, i], np.nan)
    return out


@dataclass(frozen=True)
class NonlinearPart:
    """What made a run linearise: an update or a predicate that is not affine (nor affine with
    ``abs``), and where it is written (None: the spec is not from a file, or was built in Python)."""

    span: Span | None
    what: str  # "next px", "predicate 'dist(a, b) <= 1'"


@dataclass(frozen=True)
class RobustNote:
    """A spec whose plan has disturbances: the plan is made for every value nature picks in their bounds.

    ``scenarios``: the disturbance sequences the plan was finally re-solved against (nature's
    counterexamples and the nominal one; None when no plan was found); ``nominal``: each
    disturbance's value in the plan's trace as shown (0, or the allowed value nearest to it);
    ``shared``: the plan was proved by shared drift (its companions take its disturbance, and
    every predicate keeps the margin the disturbances can use up), not by scenarios.
    """

    disturbances: tuple[str, ...]
    scenarios: int | None
    nominal: tuple[float, ...]
    shared: bool = False  # proved by shared drift: each companion takes the plan's disturbance (solve/tube.py)


@dataclass(frozen=True)
class ChanceNote:
    """The certificate of a chance plan: ``violations`` of ``samples`` fresh sequences, the upper bound
    ``epsilon`` on the violation probability at ``confidence``; the plan was solved against ``scenarios``
    sampled sequences in ``rounds`` round(s); ``chance`` is what was asked (at least this probability)."""

    chance: float
    confidence: float
    samples: int
    violations: int
    epsilon: float
    scenarios: int
    rounds: int


@dataclass(frozen=True)
class Probability:
    """What ``verify --chance`` measured (``solve/statistical.py``): ``holds`` of ``samples`` sampled tuples satisfied the body
    (``out_of_bounds`` of the others left the state bounds), the estimate, and the interval or test.

    ``lower``/``upper``: the exact two-sided Clopper-Pearson interval at ``confidence`` (an estimate;
    None after a sequential test, whose stopping rule such an interval does not account for);
    ``asked``/``indifference``: the sequential test's ``p`` and ``d`` (None for an estimate);
    ``decision``: ``"at least"`` (H0 accepted), ``"below"`` (H1 accepted) or None (undecided, or an
    estimate)."""

    samples: int
    holds: int
    out_of_bounds: int
    estimate: float
    confidence: float
    lower: float | None = None
    upper: float | None = None
    asked: float | None = None
    indifference: float | None = None
    decision: str | None = None
    seed: int = 0


@dataclass(frozen=True, repr=False, kw_only=True)
class SynthOutcome:
    """A plan (validated on the true dynamics), a proof of infeasibility, or an honest 'unknown'.

    ``names``/``inputs``/``traces`` hold the plan (index 0, the first quantified trace) and the
    companion traces found with it: the other existential witnesses and, for alternating
    prefixes, the counterexamples of the last round; ``roles`` says which is which.

    ``robustness`` is the body's on the traces shown. Without alternation that is the plan's
    robustness; with it (``robustness_of == "samples"``) it is the plan's against the universal
    traces shown only, and ``robustness_floor`` is what is proved over all of them (0 when no
    counterexample exists, None when that is not proved). ``optimal``: no plan of robustness
    at least the floor (``min_robustness`` lifted by 1e-6, :func:`~hypercheck.solve.plan.margin_floor`)
    costs less, within the MIP gap (None: no objective). A plan that satisfies the formula only
    on a boundary, with robustness below the floor (exactly 0, say), is outside the claim and
    may cost less.
    """

    spec: C.Spec
    status: SynthStatus
    how: How
    certainty: Certainty
    message: str
    names: tuple[str, ...]
    roles: tuple[TraceRole, ...]
    inputs: np.ndarray | None  # (k, N, nu)
    traces: np.ndarray | None  # (k, N+1, nx), simulated on the true dynamics
    robustness: float | None  # the monitor's value of the body on the traces (all positions known)
    cost: float | None  # the objective as minimised (a maximised objective is stored negated)
    solves: tuple[SolveRecord, ...]
    linearised: bool
    big_m: tuple[float, float]
    seconds: dict
    rounds: tuple[Round, ...] = ()  # CEGIS rounds (the JSON's "iterations")
    reasons: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    optimal: bool | None = None
    robustness_of: str = "plan"  # "plan", or "samples": against the universal traces shown only
    robustness_floor: float | None = None  # with "samples": proved over every universal trace
    min_robustness: float = 0.0
    wall_clock_limited: bool = False  # a wall-clock time limit cut the run: another load may answer otherwise
    linearised_by: tuple[NonlinearPart, ...] = ()  # what made the run linearise (empty when it did not)
    disturbed: RobustNote | None = None  # the plan's disturbances (None: it has none)
    chance: ChanceNote | None = None  # synth --chance: the plan's certificate (None: not asked)
    # For pictures: sampled runs of the traces shown under the plan's disturbances (n_traces, M, T, nx),
    # NaN for traces that do not take them (None: no plan, or no disturbances).
    drifted: np.ndarray | None = None
    # The plan's proved gap (absolute) between its cost and a lower bound on every plan's, when its
    # objective has convex norm terms and the plan is an exact solve's (None otherwise).
    gap: float | None = None

    @property
    def iterations(self) -> tuple[Round, ...]:
        """Deprecated: :attr:`rounds` (``iterations`` are the linearisation's steps).

        The JSON document's key stays ``iterations``.
        """
        return _deprecated_iterations(self.rounds)

    @property
    def milp_size(self) -> dict:
        return self.solves[-1].size if self.solves else {}

    @property
    def robust(self) -> bool:
        """The traces satisfy the body with a positive margin (robustness > 0)."""
        return self.robustness is not None and self.robustness > 0

    @property
    def cuts(self) -> int:
        """Tangent cuts the outer approximation of the objective's convex terms added, over every solve."""
        return sum(r.cuts for r in self.solves)

    @property
    def relative_gap(self) -> float | None:
        """:attr:`gap` relative to the cost (None without a gap, or at cost 0)."""
        if self.gap is None or not self.cost:
            return None
        return self.gap / abs(self.cost)

    @property
    def optimal_floor(self) -> float:
        """The least robustness of the plans an ``optimal`` claim is about (``min_robustness`` lifted by 1e-6)."""
        return margin_floor(self.min_robustness)

    @property
    def objective(self) -> float | None:
        """The objective in the spec's own sense (a maximised objective as its maximum)."""
        if self.cost is None or self.spec.objective is None:
            return None
        return -self.cost if self.spec.objective.sense_was_max else self.cost

    def table(self, name: str | None = None) -> dict[str, np.ndarray]:
        """One trace (the plan by default, else ``name``) as columns: ``t``, the states, the inputs."""
        return _table(self.spec, self.names, self.inputs, self.traces, name)

    def __repr__(self) -> str:
        extra = "" if self.objective is None else f", objective {_rob(self.objective)}"
        return (f"SynthOutcome({self.status.value} ({self.how.value}), robustness {_rob(self.robustness)}{extra},"
                f" traces {list(self.names)}, spec {_where(self.spec)})")

    def _repr_html_(self) -> str:
        rows = [("status", f"{self.status.value} ({self.how.value})"), ("certainty", self.certainty.value),
                ("message", self.message), ("robustness", _rob(self.robustness))]
        if self.objective is not None:
            rows.append(("objective", _rob(self.objective)))
        rows += [("traces", _traces_text(self.names, self.roles)), ("spec", _where(self.spec))]
        return _html("SynthOutcome", rows + [("warning", w) for w in self.warnings])


@dataclass(frozen=True, repr=False, kw_only=True)
class VerifyOutcome:
    """Does the system satisfy the formula: holds, violated, or unknown, and how that is known."""

    spec: C.Spec
    verdict: Verdict
    certainty: Certainty
    message: str
    names: tuple[str, ...]
    roles: tuple[TraceRole, ...]
    inputs: np.ndarray | None  # the witness (holds, exists first) or counterexample (violated, forall first)
    traces: np.ndarray | None
    solves: tuple[SolveRecord, ...]
    linearised: bool
    seconds: dict
    rounds: tuple[Round, ...] = ()  # CEGIS rounds (the JSON's "iterations")
    reasons: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    wall_clock_limited: bool = False  # a wall-clock time limit cut the run: another load may answer otherwise
    linearised_by: tuple[NonlinearPart, ...] = ()  # what made the run linearise (empty when it did not)
    disturbed: RobustNote | None = None  # the plan's disturbances (None: it has none)
    probability: Probability | None = None  # verify --chance: the estimate or the sequential test

    @cached_property
    def violation_step(self) -> int | None:
        """For a violated verdict, the step at which the counterexample traces fail the body (for pictures)."""
        return _violation_step(self.spec, self.traces) if self.verdict is Verdict.VIOLATED else None

    @cached_property
    def counterexample_robustness(self) -> float | None:
        """For a violated verdict whose traces fill every position of the prefix (no trace of the
        formula is left to range over), the body's robustness at 0 on them, by the monitor; else None."""
        if (self.verdict is not Verdict.VIOLATED or self.spec.body is None or self.traces is None
                or len(self.traces) != len(self.spec.prefix)):
            return None
        from ..semantics.monitor import robustness  # the monitor: only when a report asks

        return float(robustness(self.spec.body, list(self.traces))[0])

    @property
    def milp_size(self) -> dict:
        return self.solves[-1].size if self.solves else {}

    @property
    def iterations(self) -> tuple[Round, ...]:
        """Deprecated: :attr:`rounds` (``iterations`` are the linearisation's steps).

        The JSON document's key stays ``iterations``.
        """
        return _deprecated_iterations(self.rounds)

    def table(self, name: str | None = None) -> dict[str, np.ndarray]:
        """One trace (the first shown by default, else ``name``) as columns: ``t``, the states, the inputs."""
        return _table(self.spec, self.names, self.inputs, self.traces, name)

    def __repr__(self) -> str:
        return (f"VerifyOutcome({self.verdict.value} ({self.certainty.value}), traces {list(self.names)},"
                f" spec {_where(self.spec)})")

    def _repr_html_(self) -> str:
        rows = [("verdict", self.verdict.value), ("certainty", self.certainty.value), ("message", self.message),
                ("traces", _traces_text(self.names, self.roles)), ("spec", _where(self.spec))]
        return _html("VerifyOutcome", rows + [("warning", w) for w in self.warnings])


@dataclass(frozen=True, repr=False, kw_only=True)
class FalsifyOutcome:
    """A falsification: a counterexample re-simulated and re-monitored (violated), or none found (unknown).

    ``traces`` are the counterexample (roles ``counterexample``), or, without one, the universal
    traces of lowest robustness the search reached (roles ``closest``; None if it reached no trace
    of the system). ``robustness`` is the body's on the traces shown (the lowest reached).
    ``simulations`` counts trace rollouts (one trace over the horizon is one; a candidate of a
    prefix of m traces costs m), the confirmation's included, never more than ``budget``;
    ``simulations_to_falsify``: those up to and including the counterexample's candidate.
    ``progress``: (simulations, lowest robustness) at each improvement.
    """

    spec: C.Spec
    verdict: Verdict
    certainty: Certainty
    message: str
    names: tuple[str, ...]
    roles: tuple[TraceRole, ...]
    inputs: np.ndarray | None  # (m, N, nu)
    traces: np.ndarray | None  # (m, N+1, nx), simulated on the true dynamics
    robustness: float | None
    simulations: int
    simulations_to_falsify: int | None
    budget: int
    optimizer: str
    control_points: int
    interpolation: str
    seed: int
    progress: tuple[tuple[int, float], ...]
    seconds: dict
    reasons: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    wall_clock_limited: bool = False  # a wall-clock limit ended the search: another load may answer otherwise

    @cached_property
    def violation_step(self) -> int | None:
        """For a falsified formula, the step at which the counterexample fails the body (for pictures)."""
        return _violation_step(self.spec, self.traces) if self.verdict is Verdict.VIOLATED else None

    @property
    def falsified(self) -> bool:
        return self.verdict is Verdict.VIOLATED

    def table(self, name: str | None = None) -> dict[str, np.ndarray]:
        """One trace (the first shown by default, else ``name``) as columns: ``t``, the states, the inputs."""
        return _table(self.spec, self.names, self.inputs, self.traces, name)

    def __repr__(self) -> str:
        return (f"FalsifyOutcome({self.verdict.value} ({self.certainty.value}), robustness {_rob(self.robustness)},"
                f" {self.simulations}/{self.budget} simulations, spec {_where(self.spec)})")

    def _repr_html_(self) -> str:
        rows = [("verdict", self.verdict.value), ("certainty", self.certainty.value), ("message", self.message),
                ("lowest robustness", _rob(self.robustness)),
                ("simulations", f"{self.simulations} of {self.budget} ({self.optimizer})"),
                ("traces", _traces_text(self.names, self.roles)), ("spec", _where(self.spec))]
        return _html("FalsifyOutcome", rows + [("warning", w) for w in self.warnings])


@dataclass(frozen=True)
class SignalPart:
    """The robustness signal of one top-level conjunct of the body, under the same quantifiers."""

    formula: str  # its text
    robustness: np.ndarray  # (T - depth(conjunct),): at t = 0, 1, ...
    holds: np.ndarray  # bool, the same length


@dataclass(frozen=True)
class MonitorSignal:
    """The quantified formula's robustness and truth at every ``t`` where it is defined: ``t = 0 .. T-1-depth``.

    At each ``t`` the quantifiers are taken over the traces' values at ``t`` (docs/language.md §9);
    the value at 0 is the outcome's ``robustness`` and ``satisfied``.
    """

    robustness: np.ndarray  # (T - depth,)
    holds: np.ndarray  # bool, the same length
    parts: tuple[SignalPart, ...] = ()

    @property
    def times(self) -> np.ndarray:
        return np.arange(len(self.robustness))


@dataclass(frozen=True, repr=False, kw_only=True)
class MonitorOutcome:
    """Verdict of a HyperSTL formula over a finite trace set (exact)."""

    spec: C.Spec
    traces: SignalSet
    robustness: float
    satisfied: bool
    choices: tuple[Choice, ...]  # one per quantifier along the critical path
    warnings: tuple[str, ...] = ()
    seconds: dict = field(default_factory=dict)
    signal: MonitorSignal | None = None  # with monitor(..., signal=True)

    @cached_property
    def violation_step(self) -> int | None:
        """When violated, the step at which the critical traces (one per quantifier) fail the body (for pictures)."""
        if self.satisfied:
            return None
        return _violation_step(self.spec, [self.traces.values[c.trace] for c in self.choices])

    @property
    def verdict(self) -> Verdict:
        return Verdict.HOLDS if self.satisfied else Verdict.VIOLATED

    @property
    def certainty(self) -> Certainty:
        return Certainty.EXACT

    @property
    def robust(self) -> bool:
        """The verdict has a margin: robustness is not 0 and its sign agrees with the Boolean verdict.

        When it is not, the verdict rests on a boundary case (a predicate holding with
        equality), and an arbitrarily small change of the traces can flip it.
        """
        return self.robustness != 0 and (self.robustness > 0) == self.satisfied

    def __repr__(self) -> str:
        return (f"MonitorOutcome({self.verdict.value}, robustness {_rob(self.robustness)},"
                f" {len(self.traces.ids)} traces, spec {_where(self.spec)})")

    def _repr_html_(self) -> str:
        sig = self.traces
        rows = [("verdict", f"{self.verdict.value} ({self.certainty.value})"), ("robustness", _rob(self.robustness)),
                ("traces", f"{len(sig.ids)} traces of {sig.values.shape[1]} samples"), ("spec", _where(self.spec))]
        return _html("MonitorOutcome", rows + [("warning", w) for w in self.warnings])


@dataclass(frozen=True, repr=False, kw_only=True)
class SimulationOutcome:
    """Input sequences rolled out on the system (no formula is evaluated: there is no verdict)."""

    spec: C.Spec
    traces: SignalSet  # states, (n, N+1, nx)
    inputs: SignalSet  # (n, N, nu)
    warnings: tuple[str, ...] = ()
    seconds: dict = field(default_factory=dict)

    @property
    def names(self) -> tuple[str, ...]:
        """The traces' labels (those of the inputs), as ``names`` of synth and verify outcomes."""
        return self.traces.ids

    def table(self, name: str | None = None) -> dict[str, np.ndarray]:
        """One trace (the first by default, else the one labelled ``name``) as columns: ``t``, states, inputs."""
        return _table(self.spec, self.traces.ids, self.inputs.values, self.traces.values, name)

    def __repr__(self) -> str:
        return (f"SimulationOutcome({len(self.traces.ids)} traces of {self.traces.values.shape[1]} samples,"
                f" spec {_where(self.spec)})")

    def _repr_html_(self) -> str:
        n, T = self.traces.values.shape[:2]
        rows = [("traces", f"{n} traces of {T} samples: {', '.join(self.traces.ids[:10])}"
                           + (", ..." if n > 10 else "")), ("spec", _where(self.spec))]
        return _html("SimulationOutcome", rows + [("warning", w) for w in self.warnings])
