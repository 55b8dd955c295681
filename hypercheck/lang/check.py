"""Surface AST to checked core: resolve names, evaluate constants, expand definitions, desugar.

Every user mistake becomes a :class:`SpecError` carrying the span of the
offending text; independent mistakes are collected and raised together as
:class:`SpecErrors`.  What comes out (``core.Spec``) is the only thing later
stages see: no definitions, expansions, implications, unions, chained
comparisons, outputs or parameters are left in it.
"""

from __future__ import annotations

import difflib
import itertools
import math
from dataclasses import dataclass, fields, is_dataclass, replace
from typing import Union

import numpy as np

from . import syntax as A
from .. import core as C
from ..errors import HypercheckError, Span, SpecError, SpecErrors, SpecWarning
from ..core.expr import evaluate_const, linear_form, substitute, variables
from .printer import expr_text, region_text

MATH_FUNCS = ("sin", "cos", "tan", "exp", "log", "sqrt", "abs")
CONSTANTS = {"pi": math.pi}
METHODS = ("euler", "rk4", "zoh")
OBJECTIVE_NAMES = ("robustness", "pathlength", "effort", "inf")
# Names the lexer always reads as keywords in an expression, so a declaration of
# one could never be referred to.  (F, G, any, all are keywords only where a
# formula can start: a region called G works after 'in', as stlpy's examples have it.)
KEYWORDS = frozenset({"true", "false"})
OPTION_NAMES = {f.name for f in fields(C.Options)}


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


class _Checker:
    def __init__(self, spec: A.SpecFile, path: str):
        self.spec = spec
        self.path = path
        self.errors: list[HypercheckError] = []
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
        self.warnings: list[SpecWarning] = []

    # ------------------------------------------------------------ errors
    def fail(self, message: str, span: Span | None, hint: str | None = None):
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
        if name.id in self.declared:
            prev_kind, where = self.declared[name.id]
            at = f" at line {where.line}" if where else ""
            self.attempt(self.fail, f"'{name.id}' is already defined ({prev_kind}{at})", name.span)
            return False
        self.declared[name.id] = (kind, name.span)
        return True

    # ------------------------------------------------------------ constants
    def const(self, n: A.Node, what: str = "value", env: dict[str, "Value"] | None = None) -> float:
        """The value of a constant expression (numbers, params, pi, bound numbers, arithmetic, math functions)."""
        e = self.scalar(n, env=env or {}, allow=frozenset())
        v = evaluate_const(e) if not isinstance(e, C.Const) else e.value
        if not math.isfinite(v):
            self.fail(f"{what} is not a finite number", n.span)
        return v

    def const_int(self, n: A.Node, what: str, minimum: int | None = 0, env=None, unit: str = " of steps") -> int:
        v = self.const(n, what, env)
        if not float(v).is_integer():
            self.fail(f"{what} must be a whole number{unit}, not {v:g}", n.span)
        if minimum is not None and v < minimum:
            self.fail(f"{what} must be at least {minimum}, not {v:g}", n.span)
        return int(v)

    def interval(self, iv: A.Interval, what: str, env=None) -> tuple[float, float]:
        lo = self.const(iv.lo, f"lower bound of {what}", env)
        hi = self.const(iv.hi, f"upper bound of {what}", env)
        if lo > hi:
            self.fail(f"empty interval for {what}: lower bound {lo:g} is greater than upper bound {hi:g}", iv.span)
        return lo, hi

    def time_interval(self, iv: A.Interval, env) -> tuple[int, int]:
        lo = self.const_int(iv.lo, "an interval's lower bound", env=env)
        hi = self.const_int(iv.hi, "an interval's upper bound", env=env)
        if lo > hi:
            self.fail(
                f"interval [{lo}, {hi}] is empty: its lower bound is greater than its upper bound",
                iv.span,
                "write the smaller time first, e.g. [2, 5]",
            )
        return lo, hi

    # ------------------------------------------------------------ scalar expressions
    def scalar(self, n: A.Node, env: dict[str, Value], allow: frozenset[str], trace_ok: bool = False) -> C.Expr:
        """Core expression of a numeric AST node.

        ``allow`` holds the variable spaces permitted here: ``"x"`` (state names
        bare, as in dynamics), ``"u"`` (input names bare).  ``trace_ok`` permits
        ``a.px`` references to bound trace variables (formulas).
        """
        match n:
            case A.Number(v):
                if not math.isfinite(v):
                    self.fail("number is too large to be represented (not finite)", n.span)
                return C.Const(v)
            case A.Name(i):
                if i in env:
                    v = env[i]
                    if isinstance(v, NumberVal):
                        return C.Const(v.value)
                    self.fail(f"'{i}' is {_describe(v)}, not a number", n.span)
                if i in self.states and "x" in allow:
                    return C.Var("x", self.states[i])
                if i in self.inputs and "u" in allow:
                    return C.Var("u", self.inputs[i])
                if i in self.params:
                    return C.Const(self.params[i])
                if i in CONSTANTS:
                    return C.Const(CONSTANTS[i])
                if i in self.states or i in self.outputs:
                    what = "state" if i in self.states else "output"
                    hint = f"refer to a trace's {what} as e.g. 'a.{i}'" if trace_ok else None
                    where = "here" if not trace_ok else "without a trace variable"
                    self.fail(f"{what} '{i}' cannot be used {where}", n.span, hint)
                if i in self.inputs:
                    self.fail(f"input '{i}' cannot be used here", n.span)
                if i in self.regions:
                    self.fail(f"'{i}' is a region, not a number", n.span)
                known = list(self.params) + list(CONSTANTS) + list(env)
                if "x" in allow:
                    known += list(self.states)
                if "u" in allow:
                    known += list(self.inputs)
                self.fail(f"unknown name '{i}'", n.span, _suggest(i, known))
            case A.TraceRef():
                if not trace_ok:
                    self.fail(f"'{expr_text(n)}' refers to a trace, which is only possible inside a formula", n.span)
                vec = self.trace_vector(n, env)
                if len(vec) != 1:
                    self.fail(
                        f"'{expr_text(n)}' is a {len(vec)}-vector where a number is needed",
                        n.span,
                        f"pick one component, e.g. {expr_text(n)}[0]",
                    )
                return vec[0]
            case A.Index(base, idx):
                if not isinstance(base, A.TraceRef) or not trace_ok:
                    self.fail("only a trace's output can be indexed, e.g. a.pos[0]", n.span)
                vec = self.trace_vector(base, env)
                k = self.const_int(idx, "an index", env=env, unit="")
                if k >= len(vec):
                    self.fail(f"index {k} is out of range: '{expr_text(base)}' has {len(vec)} components", idx.span)
                return vec[k]
            case A.Neg(a):
                return self.fold(C.Unary("neg", self.scalar(a, env, allow, trace_ok)), n)
            case A.Arith(op, l, r):
                left = self.scalar(l, env, allow, trace_ok)
                right = self.scalar(r, env, allow, trace_ok)
                if op == "/" and not variables(right) and evaluate_const(right) == 0.0:
                    self.fail("division by zero: the denominator is the constant 0", r.span)
                return self.fold(C.Binary(op, left, right), n)
            case A.Call(f, args):
                if f.id in MATH_FUNCS:
                    if len(args) != 1:
                        self.fail(f"{f.id}() takes 1 argument, got {len(args)}", n.span)
                    return self.fold(C.Unary(f.id, self.scalar(args[0], env, allow, trace_ok)), n)
                if f.id in self.defines:
                    self.fail(f"'{f.id}(...)' is a formula, not a number", n.span)
                self.fail(f"unknown function '{f.id}'", f.span, _suggest(f.id, MATH_FUNCS))
            case A.Tuple():
                self.fail("a tuple cannot be used where a number is needed", n.span)
            case A.BoolLit() | A.Compare() | A.Member() | A.Not() | A.And() | A.Or() | A.Implies() | A.Iff() | \
                    A.Eventually() | A.Always() | A.Until() | A.Expansion():
                self.fail("a formula cannot be used where a number is needed", n.span)
        self.fail("expected a number", getattr(n, "span", None))

    def fold(self, e: C.Expr, n: A.Node) -> C.Expr:
        """``e``, evaluated to a constant when it has no variables (a non-finite result is an error)."""
        if variables(e):
            return e
        v = evaluate_const(e)
        if not math.isfinite(v):
            self.fail(f"'{expr_text(n)}' evaluates to {v}, which is not a finite number", n.span)
        return C.Const(v)

    def trace_vector(self, ref: A.TraceRef, env: dict[str, Value]) -> tuple[C.Expr, ...]:
        """The expressions (one per component) of ``trace.field``, with the trace's index set."""
        t, f = ref.trace.id, ref.field.id
        if t not in env:
            if t in self.regions or t in self.params or t in self.states:
                self.fail(f"'{t}' is not a trace variable", ref.trace.span)
            self.fail(
                f"trace variable '{t}' is not quantified",
                ref.trace.span,
                f"add it to the quantifier prefix, e.g. 'exists {t}.'",
            )
        v = env[t]
        if not isinstance(v, TraceVal):
            self.fail(f"'{t}' is {_describe(v)}, not a trace variable", ref.trace.span)
        if f in self.failed:
            raise _Abort  # a failed output: already reported
        if f in self.states:
            return (C.Var("x", self.states[f], v.index),)
        if f in self.outputs:
            return tuple(substitute(e, lambda var, q=v.index: C.Var(var.kind, var.index, q)) for e in self.outputs[f])
        if f in self.inputs:
            self.fail(
                f"input '{f}' cannot be used in a predicate; predicates are over states and outputs",
                ref.field.span,
                "inputs can appear in the objective's effort(...) terms",
            )
        self.fail(
            f"unknown state or output '{f}'", ref.field.span, _suggest(f, list(self.states) + list(self.outputs))
        )

    def vector(self, n: A.Node, env) -> tuple[C.Expr, ...]:
        """Components of a vector-valued node (a trace output, a tuple, or a scalar as a 1-vector)."""
        match n:
            case A.TraceRef():
                return self.trace_vector(n, env)
            case A.Tuple(items):
                return tuple(self.scalar(x, env, frozenset(), True) for x in items)
        return (self.scalar(n, env, frozenset(), True),)

    @staticmethod
    def is_vector_node(n: A.Node) -> bool:
        return isinstance(n, (A.TraceRef, A.Tuple))

    # ------------------------------------------------------------ system
    def system(self, sd: A.SystemDecl) -> C.System | None:
        state_decls: list[C.StateDecl] = []
        input_decls: list[C.InputDecl] = []
        for it in sd.items:
            if isinstance(it, A.StateDecl):
                for s in it.items:
                    if self.declare(s.name, "state"):
                        # After a bad interval, unbounded: no cascade of "outside its bounds" errors.
                        lo, hi = self.attempt(self.interval, s.interval, f"state '{s.name.id}'",
                                              default=(-math.inf, math.inf))
                        self.states[s.name.id] = len(state_decls)
                        state_decls.append(C.StateDecl(s.name.id, lo, hi))
            elif isinstance(it, A.InputDecl):
                for u in it.items:
                    if self.declare(u.name, "input"):
                        decl = self.attempt(self.input_item, u, default=C.InputDecl(u.name.id, 0.0, 0.0))
                        self.inputs[u.name.id] = len(input_decls)
                        input_decls.append(decl)
            elif isinstance(it, A.ParamDecl):
                self.param_decl(it)
        if not state_decls:
            self.attempt(self.fail, f"system '{sd.name.id}' declares no state", sd.name.span,
                         "add e.g. 'state x in [0, 10]'")
        # Outputs, updates, init and step refer to states/inputs/params: second pass.
        updates: dict[int, tuple[C.Expr, A.Update]] = {}
        kinds: set[bool] = set()
        step: tuple[float, str, A.StepDecl] | None = None
        init_items: list = []
        for it in sd.items:
            match it:
                case A.Update(name, value, cont):
                    kinds.add(cont)
                    if name.id not in self.states:
                        self.attempt(self.fail, f"'{name.id}' is not a state", name.span,
                                     _suggest(name.id, self.states))
                        continue
                    i = self.states[name.id]
                    if i in updates:
                        prev = updates[i][1].span
                        self.attempt(self.fail, f"state '{name.id}' already has an update"
                                     + (f" (line {prev.line})" if prev else ""), it.span)
                        continue
                    e = self.attempt(self.scalar, value, {}, frozenset({"x", "u"}))
                    if e is not None:
                        updates[i] = (e, it)
                case A.StepDecl(value, method):
                    h = self.attempt(self.const, value, "the step")
                    if h is not None and h <= 0:
                        self.attempt(self.fail, f"the step must be positive, not {h:g}", value.span)
                    m = method.id if method else "rk4"
                    if m not in METHODS:
                        self.attempt(self.fail, f"unknown integration method '{m}'", method.span,
                                     "choose one of: " + ", ".join(METHODS))
                    if step is not None:
                        self.attempt(self.fail, "the step is declared twice", it.span)
                    step = (h or 1.0, m, it)
                case A.InitDecl(items):
                    init_items.extend(items)
                case A.OutputDecl(name, value):
                    if self.declare(name, "output"):
                        comps = value.items if isinstance(value, A.Tuple) else (value,)
                        exprs = [self.attempt(self.scalar, c, {}, frozenset({"x"})) for c in comps]
                        if all(e is not None for e in exprs):
                            self.outputs[name.id] = tuple(exprs)
                        else:
                            self.failed.add(name.id)
        if len(kinds) > 1:
            self.attempt(self.fail, "the system mixes 'next' (discrete-time) and 'der' (continuous-time) updates",
                         sd.name.span)
        continuous = kinds == {True}
        for name, i in self.states.items():
            if i not in updates and not any(isinstance(it, A.Update) and it.name.id == name for it in sd.items):
                self.attempt(self.fail, f"state '{name}' has no update", sd.name.span,
                             f"add 'next {name} = ...' (or 'der {name} = ...' for continuous time)")
        method = None
        h = None
        if continuous:
            if step is None:
                self.attempt(self.fail, "a continuous-time ('der') system needs a sampling step", sd.name.span,
                             "add e.g. 'step 0.5 method rk4'")
            else:
                h, method = step[0], step[1]
        elif step is not None:
            self.attempt(self.fail, "'step' only applies to continuous-time ('der') systems", step[2].span,
                         "discrete-time updates ('next x = ...') already define one step")
        init = self.attempt(self.init_set, init_items, sd, state_decls, default=None)
        if len(updates) != len(state_decls) or init is None or self.errors:
            return None
        update = tuple(updates[i][0] for i in range(len(state_decls)))
        if method == "zoh":
            for i, (e, it) in sorted(updates.items()):
                if linear_form(e) is None:
                    self.attempt(self.fail, "method zoh (exact zero-order hold) needs affine dynamics, and this update"
                                 " is not affine", it.value.span, "use method rk4 or euler for nonlinear dynamics")
        return C.System(
            name=sd.name.id, states=tuple(state_decls), inputs=tuple(input_decls), update=update, init=init,
            outputs=tuple(C.Output(k, v) for k, v in self.outputs.items()),
            time="continuous" if continuous else "discrete", step=h, method=method,
        )

    def input_item(self, u: A.InputItem) -> C.InputDecl:
        name = u.name.id
        if u.domain == "set":
            vals = sorted({self.const(v, f"a value of input '{name}'") for v in u.values})
            return C.InputDecl(name, vals[0], vals[-1], "set", tuple(vals))
        lo, hi = self.interval(u.interval, f"input '{name}'")
        if u.domain == "int":
            if math.ceil(lo) > math.floor(hi):
                self.fail(f"integer input '{name}' has no integer value in [{lo:g}, {hi:g}]", u.interval.span)
            return C.InputDecl(name, float(math.ceil(lo)), float(math.floor(hi)), "int")
        return C.InputDecl(name, lo, hi, "real")

    def param_decl(self, pd: A.ParamDecl) -> None:
        for p in pd.items:
            if self.declare(p.name, "parameter"):
                v = self.attempt(self.const, p.value, f"parameter '{p.name.id}'")
                self.params[p.name.id] = v if v is not None else 0.0

    def init_set(self, items, sd: A.SystemDecl, states: list[C.StateDecl]) -> C.InitSet:
        n = len(states)
        lo = [s.lo for s in states]
        hi = [s.hi for s in states]
        given = [False] * n  # has an initial value: a point, an interval or a constraint
        pinned = [False] * n  # given as a point or an interval (at most once)
        rows: list[tuple[float, ...]] = []
        rhs: list[float] = []
        ok = True
        for it in items:
            try:
                match it:
                    case A.InitPoint(name, value) | A.InitBox(name, value):
                        if name.id not in self.states:
                            self.fail(f"'{name.id}' is not a state", name.span, _suggest(name.id, self.states))
                        i = self.states[name.id]
                        if pinned[i]:
                            self.fail(f"the initial value of '{name.id}' is given twice", it.span)
                        if isinstance(it, A.InitPoint):
                            a = b = self.const(value, f"the initial value of '{name.id}'")
                        else:
                            a, b = self.interval(value, f"the initial value of '{name.id}'")
                        s = states[i]
                        if a < s.lo or b > s.hi:
                            shown = f"{a:g}" if a == b else f"[{a:g}, {b:g}]"
                            self.fail(f"initial value {shown} of '{name.id}' is outside its bounds"
                                      f" [{s.lo:g}, {s.hi:g}]", value.span)
                        lo[i], hi[i], given[i], pinned[i] = a, b, True, True
                    case A.InitConstraint(l, op, r):
                        if op in ("==", "!="):
                            self.fail("an initial-set constraint must be an inequality (<= or >=)", it.span,
                                      "pin a state with 'init x = value'")
                        el = self.scalar(l, {}, frozenset({"x"}))
                        er = self.scalar(r, {}, frozenset({"x"}))
                        diff = C.Binary("-", el, er) if op in ("<=", "<") else C.Binary("-", er, el)
                        lf = linear_form(diff)  # diff <= 0
                        if lf is None:
                            self.fail("an initial-set constraint must be affine in the states", it.span)
                        coefs, c0 = lf
                        if not coefs:
                            self.fail("this initial-set constraint does not involve any state", it.span)
                        row = [0.0] * n
                        for v, c in coefs.items():
                            row[v.index] = c
                            given[v.index] = True
                        rows.append(tuple(row))
                        rhs.append(-c0)
            except _Abort:
                ok = False
        for i, s in enumerate(states):
            if not given[i] and ok:
                self.attempt(self.fail, f"no initial value for state '{s.name}'", sd.name.span,
                             f"add e.g. 'init {s.name} = ...' or 'init {s.name} in [lo, hi]'")
                ok = False
        if not ok:
            raise _Abort
        if rows:
            if self.is_empty(np.array(rows), np.array(rhs), np.array(lo), np.array(hi)):
                span = next((it.span for it in items if isinstance(it, A.InitConstraint)), sd.name.span)
                self.fail("the initial set is empty: no state satisfies all the init constraints within the bounds",
                          span)
        return C.InitSet(tuple(lo), tuple(hi), tuple(rows), tuple(rhs))

    # ------------------------------------------------------------ regions
    def region(self, r: A.Region, name: str, env: dict[str, Value] | None = None) -> C.Region:
        match r:
            case A.Box(out, ivs):
                bounds = [self.interval(iv, f"region {name}", env) for iv in ivs]
                region = C.Region(name, len(ivs), "box", out.id if out else None,
                                  tuple(b[0] for b in bounds), tuple(b[1] for b in bounds))
            case A.Polytope(out, rows):
                dims = {len(row.coefs) for row in rows}
                if len(dims) > 1:
                    self.fail(f"the rows of polytope {name} have different lengths ({sorted(dims)})", r.span)
                A_rows, b = [], []
                for row in rows:
                    coefs = [self.const(c, "a polytope coefficient", env) for c in row.coefs]
                    bound = self.const(row.bound, "a polytope bound", env)
                    norm = math.sqrt(sum(c * c for c in coefs))
                    if norm == 0.0:
                        self.fail("a polytope row needs a non-zero coefficient", row.span)
                    # Unit rows make the margin a Euclidean distance, comparable with a box's.
                    A_rows.append(tuple(c / norm for c in coefs))
                    b.append(bound / norm)
                region = C.Region(name, dims.pop(), "polytope", out.id if out else None, A=tuple(A_rows), b=tuple(b))
                k = region.dim
                if self.is_empty(np.array(A_rows), np.array(b), np.full(k, -np.inf), np.full(k, np.inf)):
                    self.fail(f"polytope {name} is empty: no point satisfies all its rows", r.span)
            case A.Union_(names):
                members = []
                for m in names:
                    members.append(self.region_by_name(m, env or {}))
                dims = {m.dim for m in members}
                if len(dims) > 1:
                    self.fail(f"union {name} mixes regions of different dimensions ({sorted(dims)})", r.span)
                region = C.Region(name, dims.pop(), "union", members=tuple(members))
            case _:
                raise TypeError(r)
        if region.output is not None:
            out = region.output
            if out not in self.outputs and out not in self.states:
                self.fail(f"unknown output '{out}'", r.output.span, _suggest(out, list(self.outputs) + list(self.states)))
            odim = len(self.outputs[out]) if out in self.outputs else 1
            if odim != region.dim:
                self.fail(f"region {name} has {region.dim} dimension(s) but output '{out}' has {odim}", r.span)
        return region

    def region_by_name(self, n: A.Name, env: dict[str, Value]) -> C.Region:
        if n.id in self.failed and n.id not in env:
            raise _Abort  # its own error is already reported; do not add "unknown region"
        if n.id in env:
            v = env[n.id]
            if isinstance(v, RegionVal):
                return v.region
            self.fail(f"'{n.id}' is {_describe(v)}, not a region", n.span)
        if n.id in self.regions:
            return self.regions[n.id]
        self.fail(f"unknown region '{n.id}'", n.span, _suggest(n.id, list(self.regions) + list(env)))

    # ------------------------------------------------------------ formulas
    def formula(self, n: A.Node, env: dict[str, Value], stack: tuple[str, ...] = ()) -> C.Formula:
        match n:
            case A.BoolLit(v):
                return C.BoolConst(v)
            case A.Not(a):
                return C.Not(self.formula(a, env, stack))
            case A.And(args):
                return C.And(self.formulas(args, env, stack))
            case A.Or(args):
                return C.Or(self.formulas(args, env, stack))
            case A.Implies(l, r):
                a, b = self.formulas((l, r), env, stack)
                return C.Or((C.Not(a), b), implication=self.label(l, env))
            case A.Iff(l, r):
                a, b = self.formulas((l, r), env, stack)
                return C.Or((C.And((a, b)), C.And((C.Not(a), C.Not(b)))))
            case A.Eventually(iv, a):
                lo, hi = self.time_interval(iv, env)
                return C.Eventually(lo, hi, self.formula(a, env, stack))
            case A.Always(iv, a):
                lo, hi = self.time_interval(iv, env)
                return C.Always(lo, hi, self.formula(a, env, stack))
            case A.Until(iv, l, r):
                lo, hi = self.time_interval(iv, env)
                a, b = self.formulas((l, r), env, stack)
                return C.Until(lo, hi, a, b)
            case A.Compare():
                return self.compare(n, env)
            case A.Member(subject, reg, negated):
                return self.member(subject, reg, negated, env, n)
            case A.Call():
                return self.call(n, env, stack)
            case A.Expansion():
                return self.expansion(n, env, stack)
            case A.Name(i) if i in self.defines:
                self.fail(f"'{i}' is a definition: call it with its arguments, e.g. {i}(...)", n.span)
        what = {A.Number: "a number", A.Name: "a name", A.TraceRef: "a signal", A.Tuple: "a tuple"}.get(
            type(n), "a numeric expression")
        self.fail(f"expected a formula, found {what} '{expr_text(n)}'", n.span,
                  "compare it with something, e.g. 'a.x >= 0'" if what != "a name" else None)

    def formulas(self, nodes, env, stack) -> tuple[C.Formula, ...]:
        """Each child's formula; errors in one child do not hide errors in the others."""
        out, failed = [], False
        for c in nodes:
            try:
                out.append(self.formula(c, env, stack))
            except _Abort:
                failed = True
        if failed:
            raise _Abort
        return tuple(out)

    def label(self, n: A.Node, env: dict[str, Value]) -> str:
        """Source text of ``n`` with bound names replaced by what they stand for (for reports)."""

        def rename(x):
            if isinstance(x, A.Name) and x.id in env:
                v = env[x.id]
                if isinstance(v, TraceVal):
                    return replace(x, id=v.name)
                if isinstance(v, RegionVal):
                    return replace(x, id=v.region.name)
                if isinstance(v, NumberVal):
                    return A.Number(v.value)
                return x
            if is_dataclass(x) and not isinstance(x, type):
                changes = {}
                for f in fields(x):
                    if f.name == "span":
                        continue
                    val = getattr(x, f.name)
                    if isinstance(val, tuple):
                        changes[f.name] = tuple(rename(v) for v in val)
                    elif is_dataclass(val):
                        changes[f.name] = rename(val)
                return replace(x, **changes) if changes else x
            return x

        return expr_text(rename(n))

    def compare(self, n: A.Compare, env) -> C.Formula:
        atoms = []
        for op, l, r in zip(n.ops, n.operands, n.operands[1:]):
            label = self.label(A.Compare((op,), (l, r)), env)
            if op in ("==", "!="):
                lv, rv = self.vector(l, env), self.vector(r, env)
                if len(lv) != len(rv):
                    self.fail(f"cannot compare a {len(lv)}-vector with a {len(rv)}-vector", n.span)
                if self.tolerance is None:
                    self.tolerance_needed_at = self.tolerance_needed_at or n.span
                tol = C.Const(self.tolerance or 0.0)
                rows = []
                for a, b in zip(lv, rv):
                    d = C.Binary("-", a, b)
                    rows += [C.Binary("-", tol, d), C.Binary("+", tol, d)]
                atom = C.Atom(C.AtomKind.EQUAL, tuple(rows), False, label.replace("!=", "=="))
                atoms.append(C.Not(atom) if op == "!=" else atom)
                continue
            if self.is_vector_node(l) or self.is_vector_node(r):
                lv, rv = self.vector(l, env), self.vector(r, env)
                if len(lv) != 1 or len(rv) != 1:
                    self.fail(f"'{op}' compares numbers, but one side is a vector", n.span,
                              "compare one component (e.g. a.pos[0]) or use 'in' with a region")
                a, b = lv[0], rv[0]
            else:
                a = self.scalar(l, env, frozenset(), True)
                b = self.scalar(r, env, frozenset(), True)
            row = C.Binary("-", b, a) if op in ("<=", "<") else C.Binary("-", a, b)
            if not variables(row):
                v = evaluate_const(row)
                atoms.append(C.BoolConst(v > 0 if op in ("<", ">") else v >= 0))
                continue
            atoms.append(C.Atom(C.AtomKind.COMPARE, (row,), op in ("<", ">"), label))
        return atoms[0] if len(atoms) == 1 else C.And(tuple(atoms))

    def member(self, subject, reg, negated, env, n) -> C.Formula:
        vec = self.vector(subject, env)
        if isinstance(reg, A.Name):
            region = self.region_by_name(reg, env)
        else:
            region = self.region(reg, region_text(reg), env)
        if region.dim != len(vec):
            self.fail(f"'{self.label(subject, env)}' has {len(vec)} dimension(s) but region {region.name}"
                      f" has {region.dim}", n.span)
        subj = self.label(subject, env)
        f = self.region_atom(vec, region, subj)
        return C.Not(f) if negated else f

    def region_atom(self, vec: tuple[C.Expr, ...], region: C.Region, subj: str) -> C.Formula:
        label = f"{subj} in {region.name}"
        match region.kind:
            case "box":
                rows = []
                for y, lo, hi in zip(vec, region.lo, region.hi):
                    rows += [C.Binary("-", y, C.Const(lo)), C.Binary("-", C.Const(hi), y)]
                return C.Atom(C.AtomKind.REGION, tuple(rows), False, label)
            case "polytope":
                rows = []
                for a, b in zip(region.A, region.b):
                    ay: C.Expr | None = None
                    for c, y in zip(a, vec):
                        if c == 0.0:
                            continue
                        term = C.Binary("*", C.Const(c), y)
                        ay = term if ay is None else C.Binary("+", ay, term)
                    rows.append(C.Binary("-", C.Const(b), ay))
                return C.Atom(C.AtomKind.REGION, tuple(rows), False, label)
            case "union":
                return C.Or(tuple(self.region_atom(vec, m, subj) for m in region.members))
        raise TypeError(region.kind)

    def value(self, n: A.Node, env: dict[str, Value]) -> Value:
        """What a definition argument or list element stands for."""
        if isinstance(n, A.Name):
            if n.id in env:
                return env[n.id]
            if n.id in self.regions:
                return RegionVal(self.regions[n.id])
            if n.id in self.params or n.id in CONSTANTS:
                return NumberVal(self.params.get(n.id, CONSTANTS.get(n.id)))
            self.fail(f"unknown name '{n.id}'", n.span, _suggest(n.id, list(env) + list(self.regions)))
        if isinstance(n, (A.Box, A.Polytope, A.Union_)):
            return RegionVal(self.region(n, region_text(n), env))
        if isinstance(n, (A.TraceRef, A.Index)):
            self.fail(f"'{expr_text(n)}' is a signal; definition arguments and list elements are trace variables,"
                      " regions or numbers", n.span)
        e = self.scalar(n, env, frozenset(), trace_ok=False)
        if variables(e):  # pragma: no cover - scalar() with no spaces allowed cannot return variables
            self.fail("expected a constant", n.span)
        return NumberVal(evaluate_const(e))

    def call(self, n: A.Call, env, stack) -> C.Formula:
        f = n.func.id
        if f not in self.defines:
            if f in MATH_FUNCS:
                self.fail(f"'{f}(...)' is a number, not a formula", n.span, "compare it, e.g. sin(a.th) >= 0")
            self.fail(f"unknown definition '{f}'", n.func.span, _suggest(f, self.defines))
        d = self.defines[f]
        self.used_defines.add(f)
        if f in stack:
            cycle = " -> ".join(stack[stack.index(f):] + (f,))
            self.fail(f"recursive definition: {cycle}", n.span, "definitions are expanded in place and cannot recurse")
        if len(n.args) != len(d.params):
            self.fail(f"'{f}' takes {len(d.params)} argument(s) but {len(n.args)} were given", n.span,
                      f"it is defined as {f}({', '.join(p.id for p in d.params)}) at line {d.span.line}"
                      if d.span else None)
        inner = {p.id: self.value(a, env) for p, a in zip(d.params, n.args)}
        # A definition sees its own parameters and the global names, never the caller's bindings.
        return self.formula(d.body, inner, stack + (f,))

    def list_values(self, src, env) -> list[Value]:
        match src:
            case A.ListLit(items):
                return [self.value(x, env) for x in items]
            case A.ListCall(fn, args):
                if fn in ("combinations", "permutations"):
                    if len(args) != 2 or not isinstance(args[0], (A.ListLit, A.ListCall)) or isinstance(
                            args[1], (A.ListLit, A.ListCall)):
                        self.fail(f"{fn}(list, k) takes a list and a count", src.span)
                    items = self.list_values(args[0], env)
                    k = self.const_int(args[1], f"the count of {fn}", env=env, unit="")
                    if k > len(items):
                        self.fail(f"{fn} of {len(items)} elements taken {k} at a time is empty", args[1].span)
                    gen = itertools.combinations if fn == "combinations" else itertools.permutations
                    return [TupleVal(tuple(c)) for c in gen(items, k)]
                # zip
                lists = []
                for a in args:
                    if not isinstance(a, (A.ListLit, A.ListCall)):
                        self.fail("zip(...) takes lists", a.span)
                    lists.append(self.list_values(a, env))
                if len({len(x) for x in lists}) > 1:
                    self.fail(f"zip of lists of different lengths ({', '.join(str(len(x)) for x in lists)})", src.span)
                return [TupleVal(tuple(t)) for t in zip(*lists)]
        raise TypeError(src)

    def expansion(self, n: A.Expansion, env, stack) -> C.Formula:
        elems = self.list_values(n.source, env)
        names = [x.id for x in n.names]
        if len(set(names)) != len(names):
            self.fail("an expansion binds the same name twice", n.span)
        parts = []
        for el in elems:
            if n.tuple_binder:
                items = el.items if isinstance(el, TupleVal) else (el,)
                if len(items) != len(names):
                    self.fail(f"the binder ({', '.join(names)}) has {len(names)} name(s) but the elements have"
                              f" {len(items)}", n.span)
            else:
                if isinstance(el, TupleVal):
                    self.fail(f"the elements are tuples of {len(el.items)}: bind them with a tuple, e.g."
                              f" ({', '.join(f'x{i + 1}' for i in range(len(el.items)))})", n.names[0].span)
                items = (el,)
            inner = dict(env)
            inner.update(zip(names, items))
            parts.append(self.formula(n.body, inner, stack))
        if not parts:
            return C.BoolConst(n.kind == "all")
        if len(parts) == 1:
            return parts[0]
        return C.Or(tuple(parts)) if n.kind == "any" else C.And(tuple(parts))

    # ------------------------------------------------------------ objective
    def objective(self, od: A.ObjectiveDecl, env, body: C.Formula | None) -> C.Objective:
        terms: list[C.ObjectiveTerm] = []
        constant = 0.0

        def linear(n, scale: float) -> None:
            nonlocal constant
            match n:
                case A.Arith("+" | "-", l, r):
                    linear(l, scale)
                    linear(r, scale if n.op == "+" else -scale)
                    return
                case A.Neg(a):
                    linear(a, -scale)
                    return
                case A.Arith("*", l, r):
                    lc, rc = self.is_const_node(l), self.is_const_node(r)
                    if lc:
                        linear(r, scale * self.const(l))
                        return
                    if rc:
                        linear(l, scale * self.const(r))
                        return
                    self.fail("the objective must be linear: a product of two terms is not", n.span)
                case A.Arith("/", l, r):
                    if self.is_const_node(r):
                        d = self.const(r)
                        if d == 0.0:
                            self.fail("division by zero: the denominator is the constant 0", r.span)
                        linear(l, scale / d)
                        return
                    self.fail("the objective must be linear: it can only be divided by a constant", n.span)
                case A.Arith("^", _, _):
                    self.fail("the objective must be linear: powers are not", n.span,
                              "the seed's squared step length is replaced by pathlength (L1 or inf norm);"
                              " see docs/language.md")
            if self.is_const_node(n):
                constant += scale * self.const(n)
                return
            terms.append(self.objective_term(n, scale, env, body))

        linear(od.value, 1.0)
        if od.sense == "maximize":
            terms = [replace(t, coef=-t.coef) for t in terms]
            constant = -constant
        return C.Objective(tuple(terms), constant, od.sense == "maximize")

    def is_const_node(self, n) -> bool:
        match n:
            case A.Number():
                return True
            case A.Name(i):
                return i in self.params or i in CONSTANTS
            case A.Neg(a):
                return self.is_const_node(a)
            case A.Arith(_, l, r):
                return self.is_const_node(l) and self.is_const_node(r)
            case A.Call(f, args):
                return f.id in MATH_FUNCS and all(self.is_const_node(a) for a in args)
        return False

    def objective_term(self, n, coef, env, body) -> C.ObjectiveTerm:
        K = C.ObjectiveTermKind
        match n:
            case A.Name("robustness"):
                if body is None:
                    self.fail("'robustness' refers to the formula, but the spec has none", n.span)
                return C.ObjectiveTerm(coef, K.ROBUSTNESS)
            case A.Call(A.Name("robustness"), args):
                if len(args) != 1:
                    self.fail("robustness(...) takes one formula", n.span)
                sub = self.formula(args[0], env)
                if self.horizon and C.depth(sub) > self.horizon:
                    self.fail(f"this formula looks {C.depth(sub)} steps ahead but the horizon is {self.horizon}",
                              args[0].span)
                return C.ObjectiveTerm(coef, K.ROBUSTNESS, formula=sub)
            case A.Call(A.Name("pathlength" | "effort") as f, args):
                if not 1 <= len(args) <= 2:
                    self.fail(f"{f.id}(signal) or {f.id}(signal, norm) with norm 1 or inf", n.span)
                norm = "1"
                if len(args) == 2:
                    a = args[1]
                    if isinstance(a, A.Name) and a.id == "inf":
                        norm = "inf"
                    elif isinstance(a, A.Number) and a.value == 1:
                        norm = "1"
                    else:
                        self.fail("the norm must be 1 or inf", a.span)
                return self.signal_term(f.id, args[0], coef, norm, env)
        self.fail(f"unknown objective term '{expr_text(n)}'", n.span,
                  "terms are robustness, robustness(formula), pathlength(a.out[, inf]) and effort(a[.input][, inf])")

    def signal_term(self, kind, arg, coef, norm, env) -> C.ObjectiveTerm:
        K = C.ObjectiveTermKind
        if kind == "effort":
            if isinstance(arg, A.Name):
                t = self.trace_of(arg, env)
                return C.ObjectiveTerm(coef, K.EFFORT, t.index, norm, inputs=tuple(range(len(self.inputs))))
            if isinstance(arg, A.TraceRef):
                t = self.trace_of(arg.trace, env)
                if arg.field.id not in self.inputs:
                    self.fail(f"'{arg.field.id}' is not an input", arg.field.span, _suggest(arg.field.id, self.inputs))
                return C.ObjectiveTerm(coef, K.EFFORT, t.index, norm, inputs=(self.inputs[arg.field.id],))
            self.fail("effort(...) takes a trace variable or one of its inputs, e.g. effort(a) or effort(a.v)",
                      arg.span)
        if not isinstance(arg, A.TraceRef):
            self.fail("pathlength(...) takes a trace's state or output, e.g. pathlength(a.pos)", arg.span)
        t = self.trace_of(arg.trace, env)
        return C.ObjectiveTerm(coef, K.PATHLENGTH, t.index, norm, exprs=self.trace_vector(arg, env))

    def trace_of(self, n: A.Name, env) -> TraceVal:
        v = env.get(n.id)
        if not isinstance(v, TraceVal):
            self.fail(f"'{n.id}' is not a quantified trace variable", n.span)
        if self.prefix_kinds[v.index] != "exists":
            self.fail(f"the objective can only measure existentially quantified traces; '{n.id}' is universal",
                      n.span, "a plan's cost is about the traces it chooses, not the ones it must withstand")
        return v

    # ------------------------------------------------------------ the whole spec
    def run(self) -> C.Spec:
        items = self.spec.items
        by_kind: dict[type, list] = {}
        for it in items:
            by_kind.setdefault(type(it), []).append(it)
        for kind, label in ((A.SystemDecl, "system"), (A.HorizonDecl, "horizon"), (A.ToleranceDecl, "tolerance"),
                            (A.FormulaDecl, "formula"), (A.ObjectiveDecl, "objective"), (A.ExpectDecl, "expect")):
            for extra in by_kind.get(kind, [])[1:]:
                self.attempt(self.fail, f"only one {label} is allowed per spec", extra.span)
        systems = by_kind.get(A.SystemDecl, [])
        if not systems:
            self.attempt(self.fail, "the spec has no system", None, "declare one with 'system NAME ... end'")
        # Top-level params may be used by the system (and vice versa) in source order.
        system = None
        for it in items:
            if isinstance(it, A.ParamDecl):
                self.param_decl(it)
            elif it is (systems[0] if systems else None):
                self.declare(it.name, "system")
                system = self.attempt(self.system, it)
        horizon = 0
        hz = by_kind.get(A.HorizonDecl, [])
        if not hz:
            self.attempt(self.fail, "the spec has no horizon", None, "add e.g. 'horizon 20'")
        else:
            horizon = self.attempt(self.const_int, hz[0].value, "the horizon", 1, default=0)
        tol = by_kind.get(A.ToleranceDecl, [])
        if tol:
            t = self.attempt(self.const, tol[0].value, "the tolerance")
            if t is not None and t < 0:
                self.attempt(self.fail, f"the tolerance must not be negative, not {t:g}", tol[0].value.span)
            self.tolerance = t
        options = self.options(by_kind.get(A.OptionDecl, []))
        expect = None
        for ex in by_kind.get(A.ExpectDecl, [])[:1]:
            if ex.value.id not in C.EXPECT_VALUES:
                self.attempt(self.fail, f"unknown expectation '{ex.value.id}'", ex.value.span,
                             "choose one of: " + ", ".join(C.EXPECT_VALUES))
            expect = C.Expect(ex.value.id) if ex.value.id in C.EXPECT_VALUES else None
        for it in items:
            if isinstance(it, A.RegionDecl):
                if self.declare(it.name, "region"):
                    r = self.attempt(self.region, it.region, it.name.id)
                    if r is not None:
                        self.regions[it.name.id] = r
                    else:
                        self.failed.add(it.name.id)
            elif isinstance(it, A.DefineDecl):
                if self.declare(it.name, "definition"):
                    if len({p.id for p in it.params}) != len(it.params):
                        self.attempt(self.fail, f"definition '{it.name.id}' repeats a parameter name", it.span)
                    self.defines[it.name.id] = it
        prefix: list[C.Quantifier] = []
        self.prefix_kinds = []
        self.horizon = horizon
        env: dict[str, Value] = {}
        body = None
        fd = (by_kind.get(A.FormulaDecl) or [None])[0]
        if fd is not None:
            for q in fd.prefix:
                for nm in q.names:
                    if nm.id in env:
                        self.attempt(self.fail, f"trace variable '{nm.id}' is quantified twice", nm.span)
                        continue
                    if nm.id in self.declared:
                        kind, _ = self.declared[nm.id]
                        article = "an" if kind[0] in "aeiou" else "a"
                        self.attempt(self.fail, f"trace variable '{nm.id}' has the name of {article} {kind}", nm.span)
                        continue
                    env[nm.id] = TraceVal(len(prefix), nm.id)
                    prefix.append(C.Quantifier(q.kind, nm.id))
                    self.prefix_kinds.append(q.kind)
            if not fd.prefix:
                self.attempt(self.fail, "the formula has no quantifier prefix", fd.span,
                             "start it with e.g. 'exists a.' and refer to states as a.x")
            if systems:  # check the formula even when the system had errors: its names are known
                body = self.attempt(self.formula, fd.body, env)
            if body is not None:
                d = C.depth(body)
                if horizon and d > horizon:
                    self.attempt(self.fail, f"the formula looks {d} steps ahead but the horizon is {horizon}"
                                 f" (it exceeds the horizon by {d - horizon})", fd.body.span,
                                 f"raise the horizon to at least {d} or shorten the intervals")
        objective = None
        od = (by_kind.get(A.ObjectiveDecl) or [None])[0]
        for name, d in self.defines.items():
            if name not in self.used_defines:
                self.warnings.append(SpecWarning(
                    f"definition '{name}' is never used, so its body was not checked", d.name.span))
        if od is not None and systems:
            objective = self.attempt(self.objective, od, env, body)
        if self.tolerance is None and self.tolerance_needed_at is not None:
            self.attempt(self.fail, "'==' between real values needs a tolerance", self.tolerance_needed_at,
                         "add e.g. 'tolerance 0.01' to the spec")
        if self.errors:
            raise SpecErrors(self.errors)
        assert system is not None
        return C.Spec(system=system, horizon=horizon, tolerance=self.tolerance, prefix=tuple(prefix), body=body,
                      objective=objective, options=options, expect=expect, regions=tuple(self.regions.values()),
                      warnings=tuple(self.warnings), path=self.path)

    def options(self, decls: list[A.OptionDecl]) -> C.Options:
        values = {}
        for od in decls:
            name = od.name.id
            if name not in OPTION_NAMES:
                self.attempt(self.fail, f"unknown option '{name}'", od.name.span,
                             _suggest(name, OPTION_NAMES) or "options: " + ", ".join(sorted(OPTION_NAMES)))
                continue
            if name in values:
                self.attempt(self.fail, f"option '{name}' is set twice", od.span)
                continue
            if name in ("max_iterations", "lin_iterations"):
                v = self.attempt(self.const_int, od.value, f"option {name}", 1)
            elif name == "seed":
                v = self.attempt(self.const_int, od.value, "option seed", 0)
            else:
                v = self.attempt(self.const, od.value, f"option {name}")
                if v is not None and (v <= 0 if name == "time_limit" else v < 0):
                    self.attempt(self.fail, f"option {name} must be {'positive' if name == 'time_limit' else 'non-negative'}",
                                 od.value.span)
                    v = None
            if v is not None:
                values[name] = v
        return C.Options(**values)


def check(spec: A.SpecFile, path: str = "<spec>", *, is_empty) -> C.Spec:
    """The core spec of a parsed one; raises :class:`SpecErrors` listing every problem found."""
    c = _Checker(spec, path)
    c.is_empty = is_empty
    return c.run()


def load_text(text: str, path: str = "<spec>") -> C.Spec:
    """Parse and check ``text``."""
    from .parse import parse

    return check(parse(text, path), path)
