"""The words of an answer and the rules that pick them: the one place these rules live.

Strategies, the portfolio and CEGIS return one internal :class:`~.answer.Answer`, whose
:class:`Truth` (sat, unsat, unknown) is about whatever sentence was asked (a counterexample
search's "sat" is a counterexample). The command words are made from it here and only here:
:func:`synth_words`, :func:`check_words` (and :func:`falsify_words` for the falsify search).
A synthesis ends in a :class:`SynthStatus` known with a :class:`How`; a model
check ends in a :class:`Verdict` known with a :class:`Certainty`; each trace an
outcome shows has a :class:`TraceRole`; a spec's ``expect`` clause is an
:class:`Expect`; a CEGIS round's counterexample check was decided by a
:class:`CheckSource`; a MILP solve's record says a :class:`RecordStatus`.
Presentation (JSON, reports, pictures, the regression runner) reads these
values; it never decides them.

``How`` and ``Certainty`` are kept apart on purpose: ``How`` is synth's account of a
plan's evidence (a validated witness, proved against every universal trace, on a
boundary, only no counterexample found, or the linearisation's failure), which the JSON
and the report show as ``how``; ``Certainty`` is the one scale every command is ranked
on (proved > witness > no counterexample found > unknown; ``exact`` for the monitor).
A synthesis has both: :func:`synth_certainty` maps its ``How`` onto the common scale,
and that mapping is the only place where the two meet.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING, Protocol

from ..core.spec import Expect, QuantifierKind, Word

if TYPE_CHECKING:
    from .backends.base import SolveStatus

__all__ = ["Truth", "Certainty", "CheckSource", "Expect", "How", "RecordStatus", "RunStatus", "SynthStatus", "TraceRole",
           "Verdict", "SynthWords", "CheckWords", "synth_words", "check_words", "falsify_words", "command_for",
           "expect_word", "plan_status", "synth_certainty", "trace_roles", "chance_words"]


class Truth(Word):
    """Whether an answer's sentence holds."""

    SAT = "sat"
    UNSAT = "unsat"
    UNKNOWN = "unknown"

    @property
    def negated(self) -> Truth:
        """The truth of the negated sentence (the duality of CEGIS): undecided stays undecided."""
        return {Truth.SAT: Truth.UNSAT, Truth.UNSAT: Truth.SAT}.get(self, Truth.UNKNOWN)


class Decided(Protocol):
    """What the words are made from: an :class:`~.answer.Answer` (read only; named here so that the words need
    nothing of the answer's evidence, and ``answer.py`` alone imports this module)."""

    @property
    def truth(self) -> Truth: ...

    @property
    def exact(self) -> bool: ...

    @property
    def message(self) -> str: ...


class SynthStatus(Word):
    """What ``synth`` found."""

    PLAN = "plan"  # a plan re-simulated and re-checked by the monitor
    INFEASIBLE = "infeasible"  # proved: no plan exists
    UNKNOWN = "unknown"


class How(Word):
    """How a synthesis status is known."""

    WITNESS = "witness"  # the plan itself, validated on the true dynamics
    PROVED = "proved"  # exact decisions throughout (and, with alternation, no counterexample exists)
    BOUNDARY = "boundary"  # validated, but with robustness 0 (not robust)
    LINEARISATION = "linearisation"  # the linearisation found no plan: not a proof
    NOT_PROVED = "no counterexample found"  # a plan no counterexample was found against: not a proof
    CERTIFIED = "certified"  # a chance plan: its violation probability bounded by sampling (never a proof)
    UNKNOWN = "unknown"


class Verdict(Word):
    """Whether the system (or a trace set) satisfies the formula."""

    HOLDS = "holds"
    VIOLATED = "violated"
    ESTIMATED = "estimated"  # verify --chance without a threshold: a probability estimated, with its interval
    UNKNOWN = "unknown"


class Certainty(Word):
    """How a verdict is known."""

    PROVED = "proved"  # exact MILP decisions throughout
    WITNESS = "witness"  # shown by concrete traces, re-simulated and re-checked
    NOT_PROVED = "no counterexample found"  # falsification or linearisation only
    CERTIFIED = "certified"  # synth --chance: the violation probability bounded by sampling, at a confidence
    UNKNOWN = "unknown"
    EXACT = "exact"  # the monitor over a given trace set


class TraceRole(Word):
    """What a trace shown with an outcome is."""

    PLAN = "plan"  # synth's first trace
    WITNESS = "witness"  # an existential trace that, with the plan, satisfies the formula
    COUNTEREXAMPLE = "counterexample"  # a universal trace that violates it
    SAMPLE = "sample"  # a universal trace the plan was checked against (the last one handled)
    CANDIDATE = "candidate"  # the best an undecided search reached: it does not satisfy the formula
    CLOSEST = "closest"  # falsify, not falsified: the universal traces of lowest robustness reached (they satisfy it)


class RunStatus(Word):
    """How one spec of a regression run compared with its ``expect`` clause."""

    PASS = "pass"
    FAIL = "FAIL"  # the verdict differs from the expectation (upper case: it must stand out in the table)
    ERROR = "error"  # the spec could not be run (bad input, internal error)
    SKIPPED = "skipped"  # no expectation, or no formula

    @property
    def passed(self) -> bool:
        return self in (RunStatus.PASS, RunStatus.SKIPPED)


class CheckSource(Enum):
    """What decided a counterexample check of CEGIS (a round's ``source``).  JSON and reports show its value."""

    DE = "DE"  # differential evolution found a counterexample
    MILP = "MILP"  # the exact MILP on the negated body (linear dynamics)
    RELAXED_MILP = "relaxed MILP"  # the sound relaxation of nonlinear dynamics
    LINEARISED_MILP = "linearised MILP"  # sequential linearisation (nonlinear dynamics): "none found" proves nothing
    RECURSION = "recursion"  # a deeper alternation, decided by duality
    TUBE = "tube"  # shared drift: the plan's margins cover every disturbance (solve/tube.py)
    NONE = "none"  # nothing decided the check (or the round had none)


class RecordStatus(Enum):
    """What a solve record says: the solver's :class:`SolveStatus` (the same members and values), or why no
    solver ran.  JSON and reports show its value."""

    OPTIMAL = "optimal"
    INFEASIBLE = "infeasible"
    UNBOUNDED = "unbounded"
    TIME_LIMIT = "time limit"
    ITERATION_LIMIT = "iteration limit"
    TARGET = "target reached"
    FEASIBLE = "feasible, optimality not proved"
    INTERRUPTED = "interrupted"
    NUMERICAL = "numerical trouble"
    DISAGREED = "solvers disagree"
    INFEASIBLE_BY_BOUNDS = "infeasible by bounds"  # the encoder's variable bounds leave no solution: no solver ran
    NOT_BUILT = "not built"  # the sound relaxation could not be built: no solver ran

    @classmethod
    def of(cls, status: SolveStatus) -> RecordStatus:
        """The record of a solver's status (tests/test_backends.py checks that every one has its own)."""
        return cls[status.name]


@dataclass(frozen=True)
class SynthWords:
    """What a synthesis says, in words: status, how it is known, certainty, the message, and whether undecided."""

    status: SynthStatus
    how: How
    certainty: Certainty
    message: str
    undecided: bool  # no verdict, and the traces shown are only the best candidates reached


@dataclass(frozen=True)
class CheckWords:
    """What a model check says, in words."""

    verdict: Verdict
    certainty: Certainty
    message: str
    undecided: bool


def synth_words(answer: Decided, *, alternating: bool, linearised: bool, robustness: float | None,
                nonvacuous: bool = False, min_robustness: float = 0.0,
                disturbances: tuple[str, ...] = ()) -> SynthWords:
    """The words of ``E ... body`` answered ``answer`` (its truth, exact or not, and its reasons), for a plan.

    ``robustness`` is the body's on the plan and its companions (None when not every trace
    is known); a plan at robustness 0 holds only on a boundary.  ``nonvacuous``: the body
    was strengthened to ask every top-level premise to hold once, so "infeasible" is about
    non-vacuous plans only; with ``min_robustness`` > 0, it is about plans of at least that robustness.
    ``disturbances``: the plan's, which nature picks (a plan holds for every value of them).
    """
    why, exact = answer.message, answer.exact
    status = plan_status(answer)  # exact sat: a plan; exact unsat: infeasible; anything else: unknown
    if answer.truth is Truth.SAT:
        if exact:
            how = How.PROVED if alternating else How.WITNESS
            message = "plan found" + (": no counterexample exists" if alternating and not disturbances else "")
        else:
            how = How.NOT_PROVED
            message = "candidate plan: no counterexample found, but that is not a proof"
    elif answer.truth is Truth.UNSAT:
        if exact:
            how = How.PROVED
            message = ("infeasible: no plan satisfies the formula with every top-level premise holding at least"
                       " once (a plan that satisfies it vacuously may exist)" if nonvacuous
                       else "infeasible: no plan satisfies the formula")
            if min_robustness > 0:
                message += (f" with robustness at least {min_robustness:g} (option min_robustness; a less"
                            " robust plan may exist)")
        else:
            how, message = How.LINEARISATION, "no plan found; " + why
    else:
        how = How.LINEARISATION if linearised else How.UNKNOWN
        message = "no verdict: " + why
    if answer.truth is Truth.SAT and exact and disturbances:
        message += f": robust, it holds for every value of the disturbances {', '.join(disturbances)} in their bounds"
    if answer.truth is Truth.SAT and nonvacuous:
        message += " (non-vacuous: every top-level premise holds at least once)"
    if status is SynthStatus.PLAN and robustness is not None and robustness <= 0:
        how = How.BOUNDARY
        message += " (robustness 0: it holds only on a boundary, not robustly)"
    undecided = status is SynthStatus.UNKNOWN and how is not How.NOT_PROVED
    return SynthWords(status, how, synth_certainty(status, how), message, undecided)


def chance_words(answer: Decided, note) -> SynthWords:
    """The words of a chance plan (``solve.chance``): certified with its bound, or undecided (never proved)."""
    if answer.truth is Truth.SAT:
        message = (f"plan found: it holds with probability at least {1 - note.epsilon:.4g} (confidence"
                   f" {note.confidence:g}; {note.samples} samples, {note.violations} violation(s)): certified by"
                   " sampling, not proved")
        return SynthWords(SynthStatus.PLAN, How.CERTIFIED, synth_certainty(SynthStatus.PLAN, How.CERTIFIED),
                          message, False)
    return SynthWords(SynthStatus.UNKNOWN, How.UNKNOWN, Certainty.UNKNOWN, "no verdict: " + answer.message, True)


def probability_words(p) -> CheckWords:
    """The words of ``verify --chance`` (a :class:`~.outcome.Probability`): an estimate, or a sequential test's decision."""
    bounds = (f"; {p.out_of_bounds} sampled run(s) left the state bounds and count as failures"
              if p.out_of_bounds else "")
    if p.samples == 0:
        return CheckWords(Verdict.UNKNOWN, Certainty.UNKNOWN, "no verdict: no sample was drawn", True)
    if p.asked is None:
        return CheckWords(Verdict.ESTIMATED, Certainty.CERTIFIED,
                          f"the formula holds with probability {p.estimate:.4g}, in [{p.lower:.4g}, {p.upper:.4g}]"
                          f" with confidence {p.confidence:g} ({p.holds} of {p.samples} samples){bounds}", False)
    lo, hi, e = p.asked - p.indifference, p.asked + p.indifference, 1 - p.confidence
    test = (f"sequential probability ratio test of P >= {hi:g} against P <= {lo:g}: {p.holds} of {p.samples}"
            f" samples hold{bounds}")
    if p.decision == "at least":
        return CheckWords(Verdict.HOLDS, Certainty.CERTIFIED, f"the formula holds with probability at least"
                          f" {p.asked:g}, by the {test} (were P <= {lo:g}, this answer would come with probability"
                          f" at most {e:.3g}; within {p.asked:g} +- {p.indifference:g} either may); certified by"
                          " sampling, not proved", False)
    if p.decision == "below":
        return CheckWords(Verdict.VIOLATED, Certainty.CERTIFIED, f"the formula holds with probability below"
                          f" {p.asked:g}, by the {test} (were P >= {hi:g}, this answer would come with probability"
                          f" at most {e:.3g}; within {p.asked:g} +- {p.indifference:g} either may); certified by"
                          " sampling, not proved", False)
    return CheckWords(Verdict.UNKNOWN, Certainty.UNKNOWN, f"no verdict: the {test}; undecided", True)


def check_words(answer: Decided, *, starts_exists: bool, alternating: bool) -> CheckWords:
    """The words of a model check whose first block answered ``answer`` (its truth, exact or not)."""
    why, exact = answer.message, answer.exact
    if answer.truth is Truth.UNKNOWN:
        return CheckWords(Verdict.UNKNOWN, Certainty.UNKNOWN, "no verdict: " + why, True)
    value = answer.truth is Truth.SAT
    if not exact:
        message = ("no counterexample found (not proved): " if value else "no witness found: ") + why
        return CheckWords(Verdict.UNKNOWN, Certainty.NOT_PROVED, message, False)
    verdict = Verdict.HOLDS if value else Verdict.VIOLATED
    # A verdict shown by concrete traces alone (a witness of an exists-only formula, a
    # counterexample of a forall-only one) is a 'witness'; one that needed a proof that no
    # trace exists is 'proved'.
    by_traces = not alternating and value == starts_exists
    message = f"the system {'satisfies' if value else 'violates'} the formula"
    if by_traces:
        message += ": a witness" if value else ": a counterexample"
    return CheckWords(verdict, Certainty.WITNESS if by_traces else Certainty.PROVED, message, False)


def falsify_words(falsified: bool, *, budget: int, simulations: int, reasons) -> CheckWords:
    """The words of a falsification: violated (shown by a counterexample) or unknown, never holds.

    A search that found no counterexample proves nothing: its verdict is ``unknown`` with the
    certainty ``no counterexample found``, and the message says within what it looked.
    """
    if falsified:
        return CheckWords(Verdict.VIOLATED, Certainty.WITNESS,
                          "falsified: a counterexample, re-simulated and checked by the monitor", False)
    why = "; ".join(reasons)
    return CheckWords(Verdict.UNKNOWN, Certainty.NOT_PROVED,
                      f"not falsified within the budget ({simulations} of {budget} simulations used"
                      + (f"; {why}" if why else "") + "): not a proof that the formula holds", False)


def plan_status(answer: Decided) -> SynthStatus:
    """An answer's status in synth's words: a plan (exact sat), infeasible (exact unsat), or unknown.

    :func:`synth_words` takes its status from here; benchmarks and tools that call the
    portfolio directly print it.
    """
    if answer.exact and answer.truth is Truth.SAT:
        return SynthStatus.PLAN
    if answer.exact and answer.truth is Truth.UNSAT:
        return SynthStatus.INFEASIBLE
    return SynthStatus.UNKNOWN


def synth_certainty(status: SynthStatus | str, how: How | str) -> Certainty:
    """How certain a synthesis outcome is, in the verify vocabulary."""
    status, how = SynthStatus(status), How(how)
    if status is SynthStatus.INFEASIBLE:
        return Certainty.PROVED
    if status is SynthStatus.PLAN:
        if how is How.CERTIFIED:  # sampled, with a confidence: not proved, not shown by the traces alone
            return Certainty.CERTIFIED
        return Certainty.PROVED if how is How.PROVED else Certainty.WITNESS
    return Certainty.NOT_PROVED if how is How.NOT_PROVED else Certainty.UNKNOWN


def trace_roles(kinds: list[QuantifierKind], *, synth: bool, undecided: bool,
                violated: bool = False) -> tuple[TraceRole, ...]:
    """The role of each shown trace, given the quantifier kind of its variable.

    ``undecided``: the run reached no verdict and its traces are only the best candidates
    (not a plan against which merely no counterexample was found: that one is a plan).
    """
    if undecided:
        return tuple(TraceRole.CANDIDATE for _ in kinds)
    roles = []
    E = QuantifierKind.EXISTS
    for i, kind in enumerate(kinds):
        if synth:
            roles.append(TraceRole.PLAN if i == 0 else (TraceRole.WITNESS if kind is E else TraceRole.SAMPLE))
        elif violated:
            roles.append(TraceRole.COUNTEREXAMPLE if kind is QuantifierKind.FORALL else TraceRole.SAMPLE)
        else:
            roles.append(TraceRole.WITNESS if kind is E else TraceRole.SAMPLE)
    return tuple(roles)


def command_for(expect: Expect | str, exists_first: bool) -> str:
    """The command an expectation asks for: ``synth`` for sat/unsat/candidate, ``verify`` for holds/violated.

    ``unknown`` runs ``synth`` for an exists-prefixed formula, ``verify`` otherwise.
    """
    expect = Expect(expect)
    if expect in (Expect.SAT, Expect.UNSAT, Expect.CANDIDATE):
        return "synth"
    if expect is Expect.UNKNOWN and exists_first:
        return "synth"
    return "verify"


def expect_word(status: SynthStatus | str, certainty: Certainty | str, has_traces: bool) -> Expect:
    """A synthesis outcome in the expectation vocabulary: sat, unsat, candidate or unknown."""
    status, certainty = SynthStatus(status), Certainty(certainty)
    if status is SynthStatus.PLAN:
        return Expect.SAT
    if status is SynthStatus.INFEASIBLE:
        return Expect.UNSAT
    return Expect.CANDIDATE if certainty is Certainty.NOT_PROVED and has_traces else Expect.UNKNOWN
