"""The checked, normalised core: what the monitor, simulator and (later) encoder see.

The surface language (``ast.py``) is rich: definitions, expansions, implications,
region unions, chained equalities, named outputs and parameters.  ``check.py``
reduces all of that, once, to the small core defined here:

* expressions over numbered state/input variables (:class:`Var`), with
  parameters folded to constants and outputs substituted by their definition;
* atoms that are conjunctions of scalar rows ``e_k >= 0`` (robustness
  ``min_k e_k``), tagged with what they came from;
* ``Not``, n-ary ``And``/``Or``, and the bounded temporal operators
  ``Eventually``, ``Always`` and ``Until`` (seed-paper convention).

``Eventually`` and ``Always`` stay primitive rather than being rewritten into
``Until``: every consumer (monitor, MILP encoder) has a direct, cheaper rule for
a sliding max/min than for an until with a constant-true left side.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Literal, Union

# ---------------------------------------------------------------------------
# Expressions


@dataclass(frozen=True, slots=True)
class Const:
    value: float


@dataclass(frozen=True, slots=True)
class Var:
    """State (``kind='x'``) or input (``kind='u'``) component ``index``.

    ``trace`` is the position of the trace variable in the quantifier prefix
    for expressions inside formulas, and ``None`` inside the system dynamics.
    """

    kind: Literal["x", "u"]
    index: int
    trace: int | None = None


UNARY_OPS = ("neg", "sin", "cos", "tan", "exp", "log", "sqrt", "abs")
BINARY_OPS = ("+", "-", "*", "/", "^")


@dataclass(frozen=True, slots=True)
class Unary:
    op: str  # one of UNARY_OPS
    arg: "Expr"


@dataclass(frozen=True, slots=True)
class Binary:
    op: str  # one of BINARY_OPS
    left: "Expr"
    right: "Expr"


Expr = Union[Const, Var, Unary, Binary]


# ---------------------------------------------------------------------------
# Formulas


class AtomKind(Enum):
    COMPARE = "compare"  # a scalar (in)equality between expressions
    REGION = "region"  # membership of a vector in a box or polytope
    EQUAL = "equal"  # vector equality within the spec's tolerance


@dataclass(frozen=True, slots=True)
class BoolConst:
    value: bool


@dataclass(frozen=True, slots=True)
class Atom:
    """Conjunction of rows ``e_k >= 0`` (``> 0`` when ``strict``).

    Robustness is ``min_k e_k``; Boolean truth is every row non-negative
    (positive when strict).  ``label`` is the source text, for reports only.
    """

    kind: AtomKind
    rows: tuple[Expr, ...]
    strict: bool = False
    label: str = field(default="", compare=False)


@dataclass(frozen=True, slots=True)
class Not:
    arg: "Formula"


@dataclass(frozen=True, slots=True)
class And:
    args: tuple["Formula", ...]


@dataclass(frozen=True, slots=True)
class Or:
    args: tuple["Formula", ...]
    # Set when this disjunction is a desugared implication ``p -> q`` (args[0] is Not(p)):
    # the premise's source text, so reports can say when an implication holds vacuously.
    implication: str = field(default="", compare=False)


@dataclass(frozen=True, slots=True)
class Eventually:
    lo: int
    hi: int
    arg: "Formula"


@dataclass(frozen=True, slots=True)
class Always:
    lo: int
    hi: int
    arg: "Formula"


@dataclass(frozen=True, slots=True)
class Until:
    """``left U[lo,hi] right`` in the seed paper's convention.

    True at ``t`` iff some ``t'`` in ``[t+lo, t+hi]`` has ``right`` and every
    ``t''`` in ``[t+lo, t']`` (both ends included) has ``left``.
    """

    lo: int
    hi: int
    left: "Formula"
    right: "Formula"


Formula = Union[BoolConst, Atom, Not, And, Or, Eventually, Always, Until]


def depth(f: Formula) -> int:
    """Number of steps after ``t`` that ``f`` at ``t`` looks at."""
    match f:
        case BoolConst() | Atom():
            return 0
        case Not(arg):
            return depth(arg)
        case And(args) | Or(args):
            return max((depth(a) for a in args), default=0)
        case Eventually(_, hi, arg) | Always(_, hi, arg):
            return hi + depth(arg)
        case Until(_, hi, left, right):
            return hi + max(depth(left), depth(right))
    raise TypeError(f"not a core formula: {f!r}")


def traces_used(f: Formula) -> frozenset[int]:
    """Trace-prefix positions that the formula's atoms refer to."""
    out: set[int] = set()

    def expr(e: Expr) -> None:
        match e:
            case Var(_, _, trace) if trace is not None:
                out.add(trace)
            case Unary(_, a):
                expr(a)
            case Binary(_, a, b):
                expr(a)
                expr(b)

    def walk(g: Formula) -> None:
        match g:
            case Atom(_, rows):
                for r in rows:
                    expr(r)
            case Not(a):
                walk(a)
            case And(args) | Or(args):
                for a in args:
                    walk(a)
            case Eventually(_, _, a) | Always(_, _, a):
                walk(a)
            case Until(_, _, a, b):
                walk(a)
                walk(b)

    walk(f)
    return frozenset(out)


# ---------------------------------------------------------------------------
# System and spec


@dataclass(frozen=True, slots=True)
class StateDecl:
    name: str
    lo: float
    hi: float


@dataclass(frozen=True, slots=True)
class InputDecl:
    """An input with its bounds; ``domain`` says which values inside them are allowed.

    ``real``: the whole interval; ``int``: the integers in it; ``set``: exactly
    ``values`` (sorted, and ``lo``/``hi`` are their min and max).
    """

    name: str
    lo: float
    hi: float
    domain: Literal["real", "int", "set"] = "real"
    values: tuple[float, ...] = ()


@dataclass(frozen=True, slots=True)
class InitSet:
    """Box ``lo <= x0 <= hi`` intersected with ``A x0 <= b`` (``lo == hi`` pins a state)."""

    lo: tuple[float, ...]
    hi: tuple[float, ...]
    A: tuple[tuple[float, ...], ...] = ()
    b: tuple[float, ...] = ()

    @property
    def is_point(self) -> bool:
        return not self.A and all(l == h for l, h in zip(self.lo, self.hi))


@dataclass(frozen=True, slots=True)
class Output:
    name: str
    exprs: tuple[Expr, ...]  # over Var(kind='x', trace=None)


@dataclass(frozen=True, slots=True)
class System:
    """``x[t+1] = update(x[t], u[t])`` (discrete) or ``dx/dt = update(x, u)`` (continuous)."""

    name: str
    states: tuple[StateDecl, ...]
    inputs: tuple[InputDecl, ...]
    update: tuple[Expr, ...]  # one per state, over Var(trace=None)
    init: InitSet
    outputs: tuple[Output, ...] = ()
    time: Literal["discrete", "continuous"] = "discrete"
    step: float | None = None  # sampling period, continuous time only
    method: Literal["euler", "rk4", "zoh"] | None = None

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.states)

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(u.name for u in self.inputs)


@dataclass(frozen=True, slots=True)
class Quantifier:
    kind: Literal["exists", "forall"]
    name: str


class ObjectiveTermKind(Enum):
    ROBUSTNESS = "robustness"  # robustness of ``formula`` (the body when None)
    PATHLENGTH = "pathlength"  # sum over t of ||y[t+1]-y[t]|| for the rows in ``exprs``
    EFFORT = "effort"  # sum over t of ||u[t]|| for the inputs in ``inputs``


@dataclass(frozen=True, slots=True)
class ObjectiveTerm:
    coef: float
    kind: ObjectiveTermKind
    trace: int | None = None
    norm: Literal["1", "inf"] = "1"
    exprs: tuple[Expr, ...] = ()  # PATHLENGTH: the output rows (Var with trace set)
    inputs: tuple[int, ...] = ()  # EFFORT: input indices
    formula: Formula | None = None  # ROBUSTNESS of a subformula


@dataclass(frozen=True, slots=True)
class Objective:
    """Always stated as a minimisation: ``maximize f`` is stored as ``minimize -f``."""

    terms: tuple[ObjectiveTerm, ...]
    constant: float = 0.0
    sense_was_max: bool = False


EXPECT_VALUES = ("sat", "unsat", "candidate", "holds", "violated", "unknown")


@dataclass(frozen=True, slots=True)
class Options:
    time_limit: float | None = None  # seconds per solver call
    max_iterations: int = 30  # CEGIS iterations
    lin_iterations: int = 20  # sequential-linearisation iterations
    mip_gap: float = 1e-4
    seed: int = 0


@dataclass(frozen=True, slots=True)
class Region:
    """A named region of an output space: a box, a polytope ``A y <= b``, or a union of regions."""

    name: str
    dim: int
    kind: Literal["box", "polytope", "union"]
    output: str | None = None  # the output it was declared over, if any
    lo: tuple[float, ...] = ()
    hi: tuple[float, ...] = ()
    A: tuple[tuple[float, ...], ...] = ()  # rows normalised to unit Euclidean norm
    b: tuple[float, ...] = ()
    members: tuple["Region", ...] = ()


@dataclass(frozen=True, slots=True)
class Spec:
    system: System
    horizon: int  # traces are x[0..horizon], inputs u[0..horizon-1]
    tolerance: float | None
    prefix: tuple[Quantifier, ...]
    body: Formula | None  # None when the spec has no 'formula'
    objective: Objective | None = None
    options: Options = Options()
    expect: str | None = None
    regions: tuple[Region, ...] = ()
    warnings: tuple = field(default=(), compare=False)  # errors.SpecWarning, in source order
    path: str = field(default="<spec>", compare=False)
    # Seconds spent reading the spec: {"parse": ..., "check": ...} (filled by api.loads).
    front_seconds: dict = field(default_factory=dict, compare=False)

    @property
    def trace_names(self) -> tuple[str, ...]:
        return tuple(q.name for q in self.prefix)
