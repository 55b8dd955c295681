"""The checker's one scope: the names declared so far, the errors found so far, and what a name can stand for.

Every other module of the checker reads and extends one :class:`Scope` and
reports through it; this module is the bottom of their dependency order and
imports none of them.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from typing import Callable, NoReturn, Union

import numpy as np

from ... import core as C
from ...errors import HypercheckError, Span, SpecError, SpecWarning
from ...options import OPTIONS
from ...traceio import LABEL_COLUMNS
from .. import syntax as A

MATH_FUNCS = ("sin", "cos", "tan", "exp", "log", "sqrt", "abs")
CONSTANTS = {"pi": math.pi}
METHODS = ("euler", "rk4", "zoh")
OBJECTIVE_NAMES = ("robustness", "pathlength", "effort", "inf")
# Names the lexer always reads as keywords in an expression, so a declaration of
# one could never be referred to.  (F, G, any, all are keywords only where a
# formula can start: a region called G works after 'in', as stlpy's examples have it.)
KEYWORDS = frozenset({"true", "false"})
OPTION_NAMES = set(OPTIONS)  # the option schema's (hypercheck/options.py)

# Whether {x : A x <= b, lo <= x <= hi} is empty, as is_empty(A, b, lo, hi).  The
# caller supplies it so that the language layer never depends on an LP backend.
EmptinessTest = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], bool]


class _Abort(Exception):
    """An error was recorded; abandon the current construct."""


# Values a name can stand for inside a formula.
@dataclass(frozen=True)
class TraceVal:
    index: int
    name: str


@dataclass(frozen=True)
class RegionVal:
    region: C.Region


@dataclass(frozen=True)
class NumberVal:
    value: float


@dataclass(frozen=True)
class TupleVal:
    items: tuple["Value", ...]


Value = Union[TraceVal, RegionVal, NumberVal, TupleVal]


def _describe(v: Value) -> str:
    match v:
        case TraceVal():
            return "a trace variable"
        case RegionVal():
            return "a region"
        case NumberVal():
            return "a number"
        case TupleVal():
            return "a tuple"
    return "something else"


def _suggest(name: str, candidates) -> str | None:
    # Short names differ by a larger fraction for one typo ('A7' vs 'A1' scores 0.5).
    cutoff = 0.5 if len(name) <= 3 else 0.6
    close = difflib.get_close_matches(name, list(candidates), n=1, cutoff=cutoff)
    return f"did you mean '{close[0]}'?" if close else None


class Scope:
    """The state one check shares between its parts, all of it created here."""

    def __init__(self, path: str, is_empty: EmptinessTest):
        self.path = path
        self.is_empty = is_empty
        self.errors: list[HypercheckError] = []
        self.warnings: list[SpecWarning] = []
        self.params: dict[str, float] = {}
        self.declared: dict[str, tuple[str, Span | None]] = {}  # global names -> (kind, where)
        self.states: dict[str, int] = {}
        self.inputs: dict[str, int] = {}
        self.outputs: dict[str, tuple[C.Expr, ...]] = {}
        self.regions: dict[str, C.Region] = {}
        self.defines: dict[str, A.DefineDecl] = {}
        self.tolerance: float | None = None
        self.tolerance_needed_at: Span | None = None
        self.failed: set[str] = set()  # declared names whose declaration had an error
        self.used_defines: set[str] = set()
        self.param_uses: dict[str, dict[str, tuple]] = {}  # definition -> parameter -> ((kind, span), ...)
        # Known once the spec's horizon and quantifier prefix are checked; the
        # objective's robustness(...) and trace terms read them.
        self.horizon = 0
        self.prefix_kinds: list[C.QuantifierKind] = []
        # Syntax nodes built by expanding definitions and expansions so far (limits.MAX_EXPANSION_NODES),
        # and whether the limit has been reported (it is reported once, at the use that crossed it).
        self.expanded = 0
        self.expansion_over = False
        self.region_leaves: dict[int, tuple] = {}  # id(region) -> (it, the boxes and polytopes it flattens to)
        self.sizes: dict[int, int] = {}  # id(syntax node) -> its number of nodes, for bodies expanded

    def fail(self, message: str, span: Span | None, hint: str | None = None) -> NoReturn:
        self.errors.append(SpecError(message, span, hint))
        raise _Abort

    def attempt(self, fn, *args, default=None):
        """``fn(*args)``, or ``default`` once its error has been recorded."""
        try:
            return fn(*args)
        except _Abort:
            return default

    def declare(self, name: A.Name, kind: str) -> bool:
        if name.id in KEYWORDS:
            article = "an" if kind[0] in "aeiou" else "a"
            self.attempt(self.fail, f"'{name.id}' is a keyword and cannot name {article} {kind}", name.span)
            return False
        if name.id in CONSTANTS or name.id in MATH_FUNCS or name.id in OBJECTIVE_NAMES:
            self.attempt(self.fail, f"'{name.id}' is a built-in name and cannot be redefined", name.span)
            return False
        if kind in ("state", "input") and name.id in LABEL_COLUMNS:
            # A trace file's columns are named after the states and inputs, beside these two.
            self.attempt(self.fail, f"'{name.id}' cannot name {'an' if kind == 'input' else 'a'} {kind}: trace files"
                         f" (CSV) use the columns {' and '.join(repr(c) for c in LABEL_COLUMNS)} for the trace and"
                         " its time step", name.span, f"rename it, e.g. '{name.id}_'")
            # Declared all the same: its uses are not errors of their own.
        if name.id in self.declared:
            prev_kind, where = self.declared[name.id]
            at = f" at line {where.line}" if where else ""
            self.attempt(self.fail, f"'{name.id}' is already defined ({prev_kind}{at})", name.span)
            return False
        self.declared[name.id] = (kind, name.span)
        return True
