"""The options of a run, each declared once: its name, type, bounds or words, default and messages.

Three places take an option's value, each in its own form, and all of them judge it here:

* a spec's ``option NAME = VALUE`` line (``lang/check/spec.py``: a constant expression, or a word),
* the :class:`~hypercheck.solve.limits.Limits` of a run (``Limits.__post_init__``: a Python value,
  an override given to the API included),
* the command line's flags (``cli/commands.py``: the text of ``--seed`` and the others).

:meth:`Option.refusal` says whether a value is accepted and, if not, which rule it breaks (a
:class:`Reason`); :meth:`Option.message` words the refusal as the place that met it has always
worded it (a :class:`Place`): ``option seed must be at most 4,294,967,295, not ...`` in a spec,
``the seed must be a whole number of at least 0, not -1`` from ``Limits``, ``needs a whole number
from 0 to 4,294,967,295, not '-1'`` from the command line. The bounds behind each wording are the
option's own, so the three places cannot disagree on what they accept.

The words of the options whose value is a name (:data:`SOLVERS`, :data:`WITNESSES`,
:data:`CONFIRMERS`) and of the ``falsify`` command (:data:`OPTIMIZERS`, :data:`INTERPOLATIONS`)
live here too. This module imports nothing, numpy least of all: the command line builds its
parser from it without loading the rest of the package (``tests/test_startup.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Generic, Literal, Mapping, TypeVar

# The words of the options whose value is a name.
SOLVERS = ("highs", "scipy")  # the MILP backends (solve/backends)
WITNESSES = ("any", "nonvacuous")  # "nonvacuous": synth asks every top-level premise to hold once
CONFIRMERS = ("off", "scip")  # "scip": every solver-decided infeasibility and claimed optimum is confirmed by SCIP
# The words of the falsify command's --optimizer and --interpolation (solve/backends/optimizers.py, solve/falsify.py).
OPTIMIZERS = ("de", "dual_annealing", "random", "cma")
INTERPOLATIONS = ("constant", "linear")
# The falsify search's defaults, here once for the command line, the API and the engine.
FALSIFY_BUDGET = 1000  # simulations (trace rollouts) of one run
FALSIFY_OPTIMIZER = "de"
FALSIFY_CONTROL_POINTS = 6  # values per input over the horizon
FALSIFY_INTERPOLATION = "linear"
# The largest values the solvers take: a seed is numpy's (32 bits unsigned), a node limit HiGHS's
# (a 32-bit int); larger ones are refused where they are written, not by the solver mid-run.
SEED_MAX = 2**32 - 1
NODE_LIMIT_MAX = 2**31 - 1


class Place(Enum):
    """Where a value was given: each place words a refusal its own way."""

    SPEC = "spec"  # an 'option NAME = VALUE' line: "option NAME must be ..." (the checker adds the position)
    LIMITS = "limits"  # a Limits field, an API override included: "NAME must be ..., not VALUE"
    FLAG = "flag"  # a command-line flag's text: "needs ..., not 'TEXT'" (argparse adds the flag)


class Reason(Enum):
    """The rule a refused value breaks."""

    TYPE = "type"  # not a whole number (int), not a finite number (float), or None where a value is needed
    LOW = "low"  # below the least value (at most 0 where it must be positive)
    HIGH = "high"  # above the largest value
    WORD = "word"  # not one of the option's words


Kind = Literal["int", "float", "word"]
T = TypeVar("T")


@dataclass(frozen=True)
class Option(Generic[T]):
    """One option: what values it takes, its default, and how a refusal of each kind is worded.

    ``lo`` and ``hi`` are inclusive bounds, except that ``positive`` excludes ``lo`` (0).
    ``optional``: None is a value (no limit). The wording is built from the bounds; ``unit``
    follows "a positive number" (" of seconds"), ``noun`` names a number of a kind
    ("a relative gap"), ``example`` explains it ("1e-4 is 0.01%"), ``hi_note`` says where the
    largest value comes from, and ``subject`` is what ``Limits`` calls the option. ``needs``
    holds the exceptions: the phrase after "needs" / "must be" for one place and reason, where
    a place has always said more or less than the rule.
    """

    name: str
    kind: Kind
    default: T
    flag: str | None = None  # the command-line flag that sets it (None: none, or one that takes no value)
    lo: float | None = None
    hi: float | None = None
    positive: bool = False
    optional: bool = False
    words: tuple[str, ...] = ()
    help: str = ""
    unit: str = ""
    noun: str = ""
    example: str = ""
    hi_note: str = ""
    subject: str = ""
    needs: Mapping[tuple[Place, Reason], str] = field(default_factory=dict)

    # ------------------------------------------------------------------ judging a value
    def refusal(self, value: object) -> Reason | None:
        """Why ``value`` is refused (None: it is accepted).

        An ``int`` option takes a Python int (not a bool, not a float: a spec's whole constant is
        made an int before it is judged); a ``float`` option an int or a float, finite; a ``word``
        option one of its words.
        """
        if value is None:
            return None if self.optional else (Reason.WORD if self.kind == "word" else Reason.TYPE)
        if self.kind == "word":
            return None if isinstance(value, str) and value in self.words else Reason.WORD
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            return Reason.TYPE
        if self.kind == "int" and not isinstance(value, int):
            return Reason.TYPE
        if self.lo is not None and (value <= self.lo if self.positive else value < self.lo):
            return Reason.LOW
        if self.hi is not None and value > self.hi:
            return Reason.HIGH
        return None

    def accepts(self, value: object) -> bool:
        return self.refusal(value) is None

    # ------------------------------------------------------------------ wording a refusal
    def need(self, place: Place, reason: Reason) -> str:
        """What a value must be, as the refusal of ``reason`` at ``place`` says it ("a positive number of seconds")."""
        if (place, reason) in self.needs:
            return self.needs[place, reason]
        if self.kind == "word":
            return "one of " + ", ".join(self.words)
        if self.kind == "int":
            if reason is Reason.HIGH and self.hi is not None:
                return f"a whole number from {_num(self.lo)} to {int(self.hi):,}{self.hi_note}"
            return f"a whole number of at least {_num(self.lo)}"
        if self.positive:
            return f"a positive number{self.unit}"
        if self.hi is not None:
            gap = f"{self.noun or 'a number'} between {_num(self.lo)} and {_num(self.hi)}"
            return gap + (f" ({self.example})" if self.example and place is Place.FLAG else "")
        return f"a number of at least {_num(self.lo)}"

    def message(self, place: Place, reason: Reason, value: Any) -> str:
        """The refusal of ``value`` for ``reason``, worded for ``place``.

        ``value`` is what the place was given: the spec's evaluated constant (a float) or word,
        the Python value of a ``Limits`` field, the flag's text.
        """
        if place is Place.FLAG:
            return f"needs {self.need(place, reason)}, not '{value}'"
        if place is Place.LIMITS:
            return f"{self.subject or self.name} must be {self.need(place, reason)}, not {value!r}"
        return f"option {self.name} " + self._spec_rule(reason, value)

    def _spec_rule(self, reason: Reason, v: Any) -> str:
        """A spec's refusal after "option NAME " (the checker's own style: the bound, then the value if it says it)."""
        if self.kind == "word":
            return "must be one of: " + ", ".join(self.words)
        if self.kind == "int":
            if reason is Reason.TYPE:
                return f"must be a whole number, not {v:g}"
            if reason is Reason.LOW:
                return f"must be at least {_num(self.lo)}, not {v:g}"
            assert self.hi is not None
            return f"must be at most {int(self.hi):,}, not {f'{int(v):,}' if v < 1e16 else f'{v:g}'}"
        if reason is Reason.HIGH:
            assert self.hi is not None
            what = f"is {self.noun}: at most {_num(self.hi)}" if self.noun else f"must be at most {_num(self.hi)}"
            return what + (f" ({self.example})" if self.example else "")
        if reason is Reason.LOW:
            return "must be positive" if self.positive else "must be non-negative"
        return "must be a finite number"


def _num(x: float | None) -> str:
    assert x is not None
    return f"{x:g}"


# ---------------------------------------------------------------------- the options, in core.Options's order
TIME_LIMIT: Option[float | None] = Option(
    "time_limit", "float", None, "--time-limit", lo=0, positive=True, optional=True, unit=" of seconds",
    help="seconds of the whole run (synth, verify, falsify): the total budget")
SOLVE_TIME_LIMIT: Option[float | None] = Option(
    "solve_time_limit", "float", None, "--solve-time-limit", lo=0, positive=True, optional=True, unit=" of seconds",
    help="seconds per MILP solve")
NODE_LIMIT: Option[int | None] = Option(
    "node_limit", "int", None, "--node-limit", lo=1, hi=NODE_LIMIT_MAX, optional=True, hi_note=" (HiGHS's largest)",
    help="branch-and-bound nodes per MILP solve: a limit that does not depend on load")
MAX_ITERATIONS: Option[int] = Option(
    "max_iterations", "int", 30, "--max-iterations", lo=1, help="CEGIS iterations")
LIN_ITERATIONS: Option[int] = Option(
    "lin_iterations", "int", 20, "--iterations", lo=1, help="sequential-linearisation iterations")
MIP_GAP: Option[float] = Option(
    "mip_gap", "float", 1e-4, "--mip-gap", lo=0, hi=1, noun="a relative gap", example="1e-4 is 0.01%",
    subject="the MIP gap", help="the relative MIP gap of every MILP solve")
SEED: Option[int] = Option(
    "seed", "int", 0, "--seed", lo=0, hi=SEED_MAX, subject="the seed",
    # The command line has always named the whole range, whichever end was crossed.
    needs={(Place.FLAG, Reason.TYPE): f"a whole number from 0 to {SEED_MAX:,}",
           (Place.FLAG, Reason.LOW): f"a whole number from 0 to {SEED_MAX:,}"},
    help="the seed of falsification (verify's and the falsify command's)")
SOLVER: Option[str] = Option(
    "solver", "word", "highs", "--solver", words=SOLVERS, help="the MILP backend")
WITNESS: Option[str] = Option(
    "witness", "word", "any", None, words=WITNESSES,  # the flag is --non-vacuous, which takes no value
    help="what kind of plan synth looks for: 'nonvacuous' asks every top-level premise to hold once")
MIN_ROBUSTNESS: Option[float] = Option(
    "min_robustness", "float", 0.0, "--min-robustness", lo=0,
    help="synth: a plan's robustness must be at least this (0: any plan that holds)")
CONFIRM: Option[str] = Option(
    "confirm", "word", "off", None, words=CONFIRMERS,  # the flag is --confirm, which takes no value
    help="a second solver confirms every infeasibility a solver decided and every optimum claimed")
MAX_SIZE: Option[int] = Option(
    "max_size", "int", 20_000_000, "--max-size", lo=1,
    help="variables plus rows the MILP of synth/verify may have, estimated from below before it is built"
         " (solve/size.py): a huge horizon is refused at once rather than failing with MemoryError")

OPTIONS: dict[str, Option[Any]] = {o.name: o for o in (
    TIME_LIMIT, SOLVE_TIME_LIMIT, NODE_LIMIT, MAX_ITERATIONS, LIN_ITERATIONS, MIP_GAP, SEED, SOLVER, WITNESS,
    MIN_ROBUSTNESS, CONFIRM, MAX_SIZE)}
WORD_OPTIONS: dict[str, tuple[str, ...]] = {o.name: o.words for o in OPTIONS.values() if o.kind == "word"}
