"""The checked system and spec: what a ``.hstl`` file means once the checker is done with it."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Literal

from .. import options as O
from ..errors import Span
from .expr import Expr
from .formula import Formula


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

    A *disturbance* is an input column too (simulations, trace files and universal
    traces treat it as one), but the plan does not choose it: a plan must hold for every
    value nature picks (``docs/language.md``, disturbances).
    """

    name: str
    lo: float
    hi: float
    domain: Literal["real", "int", "set"] = "real"
    values: tuple[float, ...] = ()
    disturbance: bool = False  # declared with 'disturbance': nature picks it, not the plan
    # A random disturbance's distribution: ("normal", mean, standard deviation) or ("uniform", lo, hi).
    law: tuple[str, float, float] | None = None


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
    """``x[t+1] = update(x[t], u[t])`` (discrete) or ``dx/dt = update(x, u)`` (continuous).

    A black-box system names a Python ``simulator`` (``"module.path:attribute"``)
    and may have no ``update`` at all; with equations too, synth and verify use
    the equations.  The callable itself is never imported by the checker: it is
    bound, on the user's explicit choice, by ``semantics.blackbox.bind``, which
    fills ``bound_simulator`` (not compared: the same spec with and without it
    is the same system).
    """

    name: str
    states: tuple[StateDecl, ...]
    inputs: tuple[InputDecl, ...]
    update: tuple[Expr, ...]  # one per state, over Var(trace=None)
    init: InitSet
    outputs: tuple[Output, ...] = ()
    time: Literal["discrete", "continuous"] = "discrete"
    step: float | None = None  # sampling period, continuous time only
    method: Literal["euler", "rk4", "zoh"] | None = None  # None for a black box without 'der' equations
    simulator: str | None = None  # "module.path:attribute" of a black-box system's Python simulator
    simulator_span: Span | None = field(default=None, compare=False)  # the quoted reference in the spec
    update_spans: tuple[Span | None, ...] = field(default=(), compare=False)  # where each update is written
    bound_simulator: object = field(default=None, compare=False, repr=False)  # semantics.blackbox.Bound

    @property
    def is_black_box(self) -> bool:
        """Whether the system has no equations, only a simulator."""
        return self.simulator is not None and not self.update

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.states)

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(u.name for u in self.inputs)

    @property
    def controls(self) -> tuple[int, ...]:
        """The input columns a plan chooses (every input that is not a disturbance)."""
        return tuple(k for k, u in enumerate(self.inputs) if not u.disturbance)

    @property
    def disturbances(self) -> tuple[int, ...]:
        """The input columns nature picks (declared with ``disturbance``)."""
        return tuple(k for k, u in enumerate(self.inputs) if u.disturbance)


class QuantifierKind(Enum):
    """Which quantifier binds a trace variable.  Text (JSON, reports, the language) shows its ``value``."""

    EXISTS = "exists"
    FORALL = "forall"

    @property
    def dual(self) -> QuantifierKind:
        """The other kind: the quantifier a negation turns this one into."""
        return QuantifierKind.FORALL if self is QuantifierKind.EXISTS else QuantifierKind.EXISTS


@dataclass(frozen=True, slots=True)
class Quantifier:
    kind: QuantifierKind
    name: str


class ObjectiveTermKind(Enum):
    ROBUSTNESS = "robustness"  # robustness of ``formula`` (the body when None)
    PATHLENGTH = "pathlength"  # sum over t of ||y[t+1]-y[t]|| (or its square) for the rows in ``exprs``
    EFFORT = "effort"  # sum over t of ||u[t]|| (or its square) for the inputs in ``inputs``


@dataclass(frozen=True, slots=True)
class ObjectiveTerm:
    coef: float
    kind: ObjectiveTermKind
    trace: int | None = None
    norm: Literal["1", "2", "inf", "squared"] = "1"  # per step: L1, Euclidean, max, squared Euclidean
    exprs: tuple[Expr, ...] = ()  # PATHLENGTH: the output rows (Var with trace set)
    inputs: tuple[int, ...] = ()  # EFFORT: input indices
    formula: Formula | None = None  # ROBUSTNESS of a subformula


@dataclass(frozen=True, slots=True)
class Objective:
    """Always stated as a minimisation: ``maximize f`` is stored as ``minimize -f``."""

    terms: tuple[ObjectiveTerm, ...]
    constant: float = 0.0
    sense_was_max: bool = False


class Word(str, Enum):
    """A word of the vocabulary: a string enum that prints, formats and serialises as its value."""

    def __str__(self) -> str:
        return self.value


class Expect(Word):
    """The verdicts an ``expect`` clause can ask for (``solve.verdict`` holds the rules that use them)."""

    SAT = "sat"  # synth finds a validated plan
    UNSAT = "unsat"  # synth proves that none exists
    CANDIDATE = "candidate"  # synth finds a plan but cannot prove it (no counterexample found)
    HOLDS = "holds"  # verify
    VIOLATED = "violated"  # verify
    UNKNOWN = "unknown"  # synth for an exists-prefixed formula, verify otherwise


EXPECT_VALUES = tuple(e.value for e in Expect)


@dataclass(frozen=True, slots=True)
class Options:
    """A spec's options: one field per option of :mod:`hypercheck.options`, its default the schema's."""

    time_limit: float | None = O.TIME_LIMIT.default  # seconds of the whole run (synth, verify): the total budget
    solve_time_limit: float | None = O.SOLVE_TIME_LIMIT.default  # seconds per MILP solve
    node_limit: int | None = O.NODE_LIMIT.default  # branch-and-bound nodes per MILP solve: does not depend on load
    max_iterations: int = O.MAX_ITERATIONS.default  # CEGIS iterations
    lin_iterations: int = O.LIN_ITERATIONS.default  # sequential-linearisation iterations
    mip_gap: float = O.MIP_GAP.default
    seed: int = O.SEED.default
    solver: str = O.SOLVER.default  # the MILP backend: one of SOLVERS
    witness: str = O.WITNESS.default  # one of WITNESSES: "nonvacuous" asks every top-level premise to hold once
    min_robustness: float = O.MIN_ROBUSTNESS.default  # synth: a plan's robustness must be at least this
    confirm: str = O.CONFIRM.default  # one of CONFIRMERS: a second solver confirms every infeasibility proof
    # Variables plus rows the MILP of synth/verify may have, estimated from below before it is built
    # (solve/size.py): a huge horizon is refused at once rather than failing with MemoryError.
    max_size: int = O.MAX_SIZE.default


# The words of the options whose value is a name, and the largest seed and node limit: the schema's
# (hypercheck/options.py), named here too for the core's users.
SOLVERS, WITNESSES, CONFIRMERS, WORD_OPTIONS = O.SOLVERS, O.WITNESSES, O.CONFIRMERS, O.WORD_OPTIONS
SEED_MAX, NODE_LIMIT_MAX = O.SEED_MAX, O.NODE_LIMIT_MAX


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
    expect: Expect | None = None
    regions: tuple[Region, ...] = ()
    warnings: tuple = field(default=(), compare=False)  # errors.SpecWarning, in source order
    path: str = field(default="<spec>", compare=False)
    horizon_span: Span | None = field(default=None, compare=False)  # where the horizon is declared
    # Seconds spent reading the spec: {"parse": ..., "check": ...} (filled by api.loads).
    front_seconds: dict = field(default_factory=dict, compare=False)
    # The body's top-level conjuncts as written (a definition's call by its name and arguments),
    # one per argument of ``body`` when it is an And, else one; () when not known. For reports.
    conjuncts: tuple[str, ...] = field(default=(), compare=False)

    @property
    def trace_names(self) -> tuple[str, ...]:
        return tuple(q.name for q in self.prefix)
