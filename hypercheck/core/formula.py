"""Core formulas: atoms (conjunctions of rows ``e >= 0``), Boolean connectives and bounded temporal operators."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Union

from .expr import Binary, Expr, Unary, Var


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
