"""The words of an answer and the rules that pick them: the one place these rules live.

A synthesis ends in a :class:`SynthStatus` known with a :class:`How`; a model
check ends in a :class:`Verdict` known with a :class:`Certainty`; each trace an
outcome shows has a :class:`TraceRole`; a spec's ``expect`` clause is an
:class:`Expect`.  Presentation (JSON, reports, pictures, the regression runner)
reads these values; it never decides them.
"""

from __future__ import annotations

from ..core.spec import Expect, Word

__all__ = ["Certainty", "Expect", "How", "RunStatus", "SynthStatus", "TraceRole", "Verdict", "command_for",
           "expect_word", "synth_certainty", "trace_roles"]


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
    UNKNOWN = "unknown"


class Verdict(Word):
    """Whether the system (or a trace set) satisfies the formula."""

    HOLDS = "holds"
    VIOLATED = "violated"
    UNKNOWN = "unknown"


class Certainty(Word):
    """How a verdict is known."""

    PROVED = "proved"  # exact MILP decisions throughout
    WITNESS = "witness"  # shown by concrete traces, re-simulated and re-checked
    NOT_PROVED = "no counterexample found"  # falsification or linearisation only
    UNKNOWN = "unknown"
    EXACT = "exact"  # the monitor over a given trace set


class TraceRole(Word):
    """What a trace shown with an outcome is."""

    PLAN = "plan"  # synth's first trace
    WITNESS = "witness"  # an existential trace that, with the plan, satisfies the formula
    COUNTEREXAMPLE = "counterexample"  # a universal trace that violates it
    SAMPLE = "sample"  # a universal trace the plan was checked against (the last one handled)
    CANDIDATE = "candidate"  # the best an undecided search reached: it does not satisfy the formula


class RunStatus(Word):
    """How one spec of a regression run compared with its ``expect`` clause."""

    PASS = "pass"
    FAIL = "FAIL"  # the verdict differs from the expectation (upper case: it must stand out in the table)
    ERROR = "error"  # the spec could not be run (bad input, internal error)
    SKIPPED = "skipped"  # no expectation, or no formula

    @property
    def passed(self) -> bool:
        return self in (RunStatus.PASS, RunStatus.SKIPPED)


def synth_certainty(status: SynthStatus, how: How) -> Certainty:
    """How certain a synthesis outcome is, in the verify vocabulary."""
    if status is SynthStatus.INFEASIBLE:
        return Certainty.PROVED
    if status is SynthStatus.PLAN:
        return Certainty.PROVED if how is How.PROVED else Certainty.WITNESS
    return Certainty.NOT_PROVED if how is How.NOT_PROVED else Certainty.UNKNOWN


def trace_roles(kinds: list[str], *, synth: bool, undecided: bool, violated: bool = False) -> tuple[TraceRole, ...]:
    """The role of each shown trace, given the quantifier kind ("exists"/"forall") of its variable.

    ``undecided``: the run reached no verdict and its traces are only the best candidates
    (not a plan against which merely no counterexample was found: that one is a plan).
    """
    if undecided:
        return tuple(TraceRole.CANDIDATE for _ in kinds)
    roles = []
    for i, kind in enumerate(kinds):
        if synth:
            roles.append(TraceRole.PLAN if i == 0 else (TraceRole.WITNESS if kind == "exists" else TraceRole.SAMPLE))
        elif violated:
            roles.append(TraceRole.COUNTEREXAMPLE if kind == "forall" else TraceRole.SAMPLE)
        else:
            roles.append(TraceRole.WITNESS if kind == "exists" else TraceRole.SAMPLE)
    return tuple(roles)


def command_for(expect: Expect, exists_first: bool) -> str:
    """The command an expectation asks for: ``synth`` for sat/unsat/candidate, ``verify`` for holds/violated.

    ``unknown`` runs ``synth`` for an exists-prefixed formula, ``verify`` otherwise.
    """
    if expect in (Expect.SAT, Expect.UNSAT, Expect.CANDIDATE):
        return "synth"
    if expect is Expect.UNKNOWN and exists_first:
        return "synth"
    return "verify"


def expect_word(status: SynthStatus, certainty: Certainty, has_traces: bool) -> Expect:
    """A synthesis outcome in the expectation vocabulary: sat, unsat, candidate or unknown."""
    if status is SynthStatus.PLAN:
        return Expect.SAT
    if status is SynthStatus.INFEASIBLE:
        return Expect.UNSAT
    return Expect.CANDIDATE if certainty is Certainty.NOT_PROVED and has_traces else Expect.UNKNOWN
