"""The surface syntax tree of a ``.hstl`` spec, exactly as written (spans excluded from equality).

One node per construct of ``grammar/hyperstl.lark``; nothing is resolved or
desugared here (that is the checker's job, ``lang/check``), so
``printer.to_text`` can give the spec back and ``parse(to_text(t)) == t``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Union

from ..errors import Span


def _span():
    return field(default=None, compare=False, repr=False, kw_only=True)


# ---------------------------------------------------------------- expressions


@dataclass(frozen=True, slots=True)
class Number:
    value: float
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Name:
    id: str
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class BoolLit:
    value: bool
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class TraceRef:
    """``trace.field``: a state or output of the trace bound to ``trace``."""

    trace: Name
    field: Name
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Call:
    """``func(args)``: a math function, a definition, or an objective term."""

    func: Name
    args: tuple["Node", ...]
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Index:
    base: "Node"
    index: "Node"
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Tuple:
    items: tuple["Node", ...]
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Neg:
    arg: "Node"
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Arith:
    op: str  # + - * / ^
    left: "Node"
    right: "Node"
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Compare:
    """``e0 op0 e1 op1 e2 ...`` (a chain means each adjacent pair holds)."""

    ops: tuple[str, ...]
    operands: tuple["Node", ...]
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Member:
    subject: "Node"
    region: "RegionRef"
    negated: bool = False
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Not:
    arg: "Node"
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class And:
    args: tuple["Node", ...]
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Or:
    args: tuple["Node", ...]
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Implies:
    left: "Node"
    right: "Node"
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Iff:
    left: "Node"
    right: "Node"
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Interval:
    lo: "Node"
    hi: "Node"
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Eventually:
    interval: Interval
    arg: "Node"
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Always:
    interval: Interval
    arg: "Node"
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Until:
    interval: Interval
    left: "Node"
    right: "Node"
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class ListLit:
    items: tuple["Node", ...]
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class ListCall:
    """``combinations(list, k)``, ``permutations(list, k)``, ``zip(list, list, ...)``."""

    func: str
    args: tuple[Union["ListLit", "ListCall", "Node"], ...]
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Expansion:
    """``any|all binder in list: body``: the or/and of body over the list's elements."""

    kind: str  # "any" | "all"
    names: tuple[Name, ...]
    tuple_binder: bool  # written as (a, b, ...) even if one name
    source: Union[ListLit, ListCall]
    body: "Node"
    span: Span | None = _span()


# ---------------------------------------------------------------- regions


@dataclass(frozen=True, slots=True)
class Box:
    output: Name | None
    intervals: tuple[Interval, ...]
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class PolyRow:
    coefs: tuple["Node", ...]
    bound: "Node"
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Polytope:
    output: Name | None
    rows: tuple[PolyRow, ...]
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Union_:
    names: tuple[Name, ...]
    span: Span | None = _span()


Region = Union[Box, Polytope, Union_]
RegionRef = Union[Name, Box, Polytope, Union_]

Node = Union[
    Number, Name, BoolLit, TraceRef, Call, Index, Tuple, Neg, Arith, Compare, Member,
    Not, And, Or, Implies, Iff, Eventually, Always, Until, Expansion,
]


# ---------------------------------------------------------------- declarations


@dataclass(frozen=True, slots=True)
class StateItem:
    name: Name
    interval: Interval
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class InputItem:
    name: Name
    domain: str  # "real" | "int" | "set" | "law" (a disturbance's distribution: ``values`` its arguments)
    interval: Interval | None = None
    values: tuple[Node, ...] = ()
    span: Span | None = _span()
    law: Name | None = None  # "law": the distribution's name (normal, uniform)


@dataclass(frozen=True, slots=True)
class ParamItem:
    name: Name
    value: Node
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class StateDecl:
    items: tuple[StateItem, ...]
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class InputDecl:
    """``input ...`` or, with ``disturbance``, ``disturbance ...`` (values nature picks)."""

    items: tuple[InputItem, ...]
    span: Span | None = _span()
    disturbance: bool = False


@dataclass(frozen=True, slots=True)
class ParamDecl:
    items: tuple[ParamItem, ...]
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Update:
    """``next x = e`` (``continuous=False``) or ``der x = e``."""

    name: Name
    value: Node
    continuous: bool
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class StepDecl:
    value: Node
    method: Name | None
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class InitPoint:
    name: Name
    value: Node
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class InitBox:
    name: Name
    interval: Interval
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class InitConstraint:
    left: Node
    op: str
    right: Node
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class InitDecl:
    items: tuple[Union[InitPoint, InitBox, InitConstraint], ...]
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class OutputDecl:
    name: Name
    value: Node  # a Tuple for vector outputs
    span: Span | None = _span()


SystemItem = Union[StateDecl, InputDecl, ParamDecl, Update, StepDecl, InitDecl, OutputDecl]


@dataclass(frozen=True, slots=True)
class SimulatorRef:
    """``from "module.path:attribute"``: the Python callable that simulates a black-box system, as written."""

    reference: str  # the text between the quotes
    span: Span | None = _span()  # the quoted string


@dataclass(frozen=True, slots=True)
class SystemDecl:
    name: Name
    items: tuple[SystemItem, ...]
    simulator: SimulatorRef | None = None
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class HorizonDecl:
    value: Node
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class ToleranceDecl:
    value: Node
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class OptionDecl:
    name: Name
    value: Node
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class ExpectDecl:
    value: Name
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class RegionDecl:
    name: Name
    region: Region
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class DefineDecl:
    name: Name
    params: tuple[Name, ...]
    body: Node
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class QuantifierDecl:
    kind: str  # "exists" | "forall"
    names: tuple[Name, ...]
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class FormulaDecl:
    prefix: tuple[QuantifierDecl, ...]
    body: Node
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class ObjectiveDecl:
    sense: str  # "minimize" | "maximize"
    value: Node
    span: Span | None = _span()


Item = Union[
    SystemDecl, HorizonDecl, ToleranceDecl, ParamDecl, RegionDecl, DefineDecl,
    FormulaDecl, ObjectiveDecl, OptionDecl, ExpectDecl,
]


@dataclass(frozen=True, slots=True)
class SpecFile:
    items: tuple[Item, ...]
    span: Span | None = _span()


# Spellings of RTAMT and other STL tools, and what a spec writes instead (for hints only: they are
# not keywords, so a region or definition may still be called 'always').
STL_SPELLINGS = {"always": "G[a, b] phi", "eventually": "F[a, b] phi", "until": "phi U[a, b] psi", "and": "&",
                 "or": "|", "not": "!", "implies": "->", "iff": "<->"}


def stl_hint(word: str) -> str:
    """The hint for an STL tool's spelling ``word`` (a key of :data:`STL_SPELLINGS`)."""
    return (f"'{word}' is another STL tool's spelling: write '{STL_SPELLINGS[word]}' here (always -> G,"
            " eventually -> F, until -> U, and -> &, or -> |, not -> !, implies -> ->, intervals as [a, b])")
