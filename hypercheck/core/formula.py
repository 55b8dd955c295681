"""Core formulas: atoms (conjunctions of rows ``e >= 0``), Boolean connectives and bounded temporal operators."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Union

from ..errors import Span
from .expr import CachedHash, Expr, cached_hash


class AtomKind(Enum):
    COMPARE = "compare"  # a scalar (in)equality between expressions
    REGION = "region"  # membership of a vector in a box or polytope
    EQUAL = "equal"  # vector equality within the spec's tolerance


@dataclass(frozen=True, slots=True)
class BoolConst:
    value: bool


@cached_hash
@dataclass(frozen=True, slots=True)
class Atom(CachedHash):
    """Conjunction of rows ``e_k >= 0`` (``> 0`` when ``strict``).

    Robustness is ``min_k e_k``; Boolean truth is every row non-negative
    (positive when strict).  ``label`` is the source text and ``span`` where it is
    written (a comparison's), for reports and messages only; so is ``region``, the
    name of the declared region a membership atom tests (pictures colour a region
    by how the formula uses it).
    """

    kind: AtomKind
    rows: tuple[Expr, ...]
    strict: bool = False
    label: str = field(default="", compare=False)
    span: Span | None = field(default=None, compare=False, repr=False)
    region: str = field(default="", compare=False, repr=False)


@cached_hash
@dataclass(frozen=True, slots=True)
class Not(CachedHash):
    arg: "Formula"


@cached_hash
@dataclass(frozen=True, slots=True)
class And(CachedHash):
    args: tuple["Formula", ...]


@cached_hash
@dataclass(frozen=True, slots=True)
class Or(CachedHash):
    args: tuple["Formula", ...]
    # Set when this disjunction is a desugared implication ``p -> q`` (args[0] is Not(p)):
    # the premise's source text, so reports can say when an implication holds vacuously.
    implication: str = field(default="", compare=False)


@cached_hash
@dataclass(frozen=True, slots=True)
class Eventually(CachedHash):
    lo: int
    hi: int
    arg: "Formula"


@cached_hash
@dataclass(frozen=True, slots=True)
class Always(CachedHash):
    lo: int
    hi: int
    arg: "Formula"


@cached_hash
@dataclass(frozen=True, slots=True)
class Until(CachedHash):
    """``left U[lo,hi] right`` in the seed paper's convention.

    True at ``t`` iff some ``t'`` in ``[t+lo, t+hi]`` has ``right`` and every
    ``t''`` in ``[t+lo, t']`` (both ends included) has ``left``.
    """

    lo: int
    hi: int
    left: "Formula"
    right: "Formula"


Formula = Union[BoolConst, Atom, Not, And, Or, Eventually, Always, Until]
