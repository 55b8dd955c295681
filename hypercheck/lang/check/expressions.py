"""Gives back constants and core expressions: numbers, intervals, scalar and vector expressions of the surface AST.

Which names an expression may use depends on where it stands (dynamics see
states and inputs bare, formulas see them through a trace variable, constants
see neither); each function here is told which.
"""

from __future__ import annotations

import math

from ... import core as C
from ...core.expr import evaluate_const, substitute
from .. import syntax as A
from ..printer import expr_text
from .scope import CONSTANTS, MATH_FUNCS, NumberVal, Scope, TraceVal, Value, _Abort, _describe, _suggest


def const(scope: Scope, n: A.Node, what: str = "value", env: dict[str, Value] | None = None) -> float:
    """The value of a constant expression (numbers, params, pi, bound numbers, arithmetic, math functions)."""
    e = scalar(scope, n, env=env or {}, allow=frozenset())
    v = evaluate_const(e) if not isinstance(e, C.Const) else e.value
    if not math.isfinite(v):
        scope.fail(f"{what} is not a finite number", n.span)
    return v


def const_int(scope: Scope, n: A.Node, what: str, minimum: int | None = 0, env=None, unit: str = " of steps",
              maximum: int | None = None) -> int:
    v = const(scope, n, what, env)
    if not float(v).is_integer():
        scope.fail(f"{what} must be a whole number{unit}, not {v:g}", n.span)
    if minimum is not None and v < minimum:
        scope.fail(f"{what} must be at least {minimum}, not {v:g}", n.span)
    if maximum is not None and v > maximum:
        scope.fail(f"{what} must be at most {maximum:,}, not {f'{int(v):,}' if v < 1e16 else f'{v:g}'}", n.span)
    return int(v)


def interval(scope: Scope, iv: A.Interval, what: str, env=None) -> tuple[float, float]:
    lo = const(scope, iv.lo, f"lower bound of {what}", env)
    hi = const(scope, iv.hi, f"upper bound of {what}", env)
    if lo > hi:
        scope.fail(f"empty interval for {what}: lower bound {lo:g} is greater than upper bound {hi:g}", iv.span)
    return lo, hi


def time_interval(scope: Scope, iv: A.Interval, env) -> tuple[int, int]:
    lo = const_int(scope, iv.lo, "an interval's lower bound", env=env)
    hi = const_int(scope, iv.hi, "an interval's upper bound", env=env)
    if lo > hi:
        scope.fail(
            f"interval [{lo}, {hi}] is empty: its lower bound is greater than its upper bound",
            iv.span,
            "write the smaller time first, e.g. [2, 5]",
        )
    return lo, hi


def scalar(scope: Scope, n: A.Node, env: dict[str, Value], allow: frozenset[str], trace_ok: bool = False) -> C.Expr:
    """Core expression of a numeric AST node.

    ``allow`` holds the variable spaces permitted here: ``"x"`` (state names
    bare, as in dynamics), ``"u"`` (input names bare).  ``trace_ok`` permits
    ``a.px`` references to bound trace variables (formulas).
    """
    match n:
        case A.Number(v):
            if not math.isfinite(v):
                scope.fail("number is too large to be represented (not finite)", n.span)
            return C.Const(v)
        case A.Name(i):
            if i in env:
                val = env[i]  # not v: v is Number(v)'s float above
                if isinstance(val, NumberVal):
                    return C.Const(val.value)
                scope.fail(f"'{i}' is {_describe(val)}, not a number", n.span)
            if i in scope.states and "x" in allow:
                return C.Var("x", scope.states[i])
            if i in scope.inputs and "u" in allow:
                return C.Var("u", scope.inputs[i])
            if i in scope.params:
                return C.Const(scope.params[i])
            if i in CONSTANTS:
                return C.Const(CONSTANTS[i])
            if i in scope.states or i in scope.outputs:
                what = "state" if i in scope.states else "output"
                hint = f"refer to a trace's {what} as e.g. 'a.{i}'" if trace_ok else None
                where = "here" if not trace_ok else "without a trace variable"
                scope.fail(f"{what} '{i}' cannot be used {where}", n.span, hint)
            if i in scope.inputs:
                kind = scope.declared[i][0] if i in scope.declared else "input"  # "input" or "disturbance"
                scope.fail(f"{kind} '{i}' cannot be used here", n.span,
                           f"{'an' if kind == 'input' else 'a'} {kind} can appear in 'next' and 'der' equations only")
            if i in scope.regions:
                scope.fail(f"'{i}' is a region, not a number", n.span)
            known = list(scope.params) + list(CONSTANTS) + list(env)
            if "x" in allow:
                known += list(scope.states)
            if "u" in allow:
                known += list(scope.inputs)
            scope.fail(f"unknown name '{i}'", n.span, _suggest(i, known))
        case A.TraceRef():
            if not trace_ok:
                scope.fail(f"'{expr_text(n)}' refers to a trace, which is only possible inside a formula", n.span)
            vec = trace_vector(scope, n, env)
            if len(vec) != 1:
                scope.fail(
                    f"'{expr_text(n)}' is a {len(vec)}-vector where a number is needed",
                    n.span,
                    f"pick one component, e.g. {expr_text(n)}[0]",
                )
            return vec[0]
        case A.Index(base, idx):
            if not isinstance(base, A.TraceRef) or not trace_ok:
                scope.fail("only a trace's output can be indexed, e.g. a.pos[0]", n.span)
            vec = trace_vector(scope, base, env)
            k = const_int(scope, idx, "an index", env=env, unit="")
            if k >= len(vec):
                scope.fail(f"index {k} is out of range: '{expr_text(base)}' has {len(vec)} components", idx.span)
            return vec[k]
        case A.Neg(a):
            return fold(scope, C.Unary("neg", scalar(scope, a, env, allow, trace_ok)), n)
        case A.Arith(op, l, r):
            left = scalar(scope, l, env, allow, trace_ok)
            right = scalar(scope, r, env, allow, trace_ok)
            if op == "/" and isinstance(right, C.Const) and right.value == 0.0:
                scope.fail("division by zero: the denominator is the constant 0", r.span)
            return fold(scope, C.Binary(op, left, right), n)
        case A.Call(f, args):
            if f.id in MATH_FUNCS:
                if len(args) != 1:
                    scope.fail(f"{f.id}() takes 1 argument, got {len(args)}", n.span)
                return fold(scope, C.Unary(f.id, scalar(scope, args[0], env, allow, trace_ok)), n)
            if f.id in scope.defines:
                scope.fail(f"'{f.id}(...)' is a formula, not a number", n.span)
            scope.fail(f"unknown function '{f.id}'", f.span, _suggest(f.id, MATH_FUNCS))
        case A.Tuple():
            scope.fail("a tuple cannot be used where a number is needed", n.span)
        case A.BoolLit() | A.Compare() | A.Member() | A.Not() | A.And() | A.Or() | A.Implies() | A.Iff() | \
                A.Eventually() | A.Always() | A.Until() | A.Expansion():
            scope.fail("a formula cannot be used where a number is needed", n.span)
    scope.fail("expected a number", getattr(n, "span", None))


def fold(scope: Scope, e: C.Unary | C.Binary, n: A.Node) -> C.Expr:
    """``e``, evaluated to a constant when it has no variables (a non-finite result is an error).

    Every expression :func:`scalar` returns is a constant or has a variable, so
    ``e`` has none exactly when its operands are constants: looking at them,
    not walking the whole subtree again at every level, keeps a long sum linear.
    """
    operands = (e.arg,) if isinstance(e, C.Unary) else (e.left, e.right)
    if not all(isinstance(x, C.Const) for x in operands):
        return e
    v = evaluate_const(e)
    if not math.isfinite(v):
        scope.fail(f"'{expr_text(n)}' evaluates to {v}, which is not a finite number", n.span)
    return C.Const(v)


def trace_vector(scope: Scope, ref: A.TraceRef, env: dict[str, Value]) -> tuple[C.Expr, ...]:
    """The expressions (one per component) of ``trace.field``, with the trace's index set."""
    t, f = ref.trace.id, ref.field.id
    if t not in env:
        if t in scope.regions or t in scope.params or t in scope.states:
            scope.fail(f"'{t}' is not a trace variable", ref.trace.span)
        scope.fail(
            f"trace variable '{t}' is not quantified",
            ref.trace.span,
            f"add it to the quantifier prefix, e.g. 'exists {t}.'",
        )
    v = env[t]
    if not isinstance(v, TraceVal):
        scope.fail(f"'{t}' is {_describe(v)}, not a trace variable", ref.trace.span)
    if f in scope.failed:
        raise _Abort  # a failed output: already reported
    if f in scope.states:
        return (C.Var("x", scope.states[f], v.index),)
    if f in scope.outputs:
        q = v.index  # the trace's position, for every output row (a lambda default mypy cannot type)
        return tuple(substitute(e, lambda var: C.Var(var.kind, var.index, q)) for e in scope.outputs[f])
    if f in scope.inputs:
        if scope.declared.get(f, ("input",))[0] == "disturbance":
            scope.fail(f"disturbance '{f}' cannot be used in a predicate; predicates are over states and outputs",
                       ref.field.span, "a disturbance can appear in 'next' and 'der' equations only")
        scope.fail(
            f"input '{f}' cannot be used in a predicate; predicates are over states and outputs",
            ref.field.span,
            "inputs can appear in the objective's effort(...) terms",
        )
    scope.fail(
        f"unknown state or output '{f}'", ref.field.span, _suggest(f, list(scope.states) + list(scope.outputs))
    )


def vector(scope: Scope, n: A.Node, env) -> tuple[C.Expr, ...]:
    """Components of a vector-valued node (a trace output, a tuple, or a scalar as a 1-vector)."""
    match n:
        case A.TraceRef():
            return trace_vector(scope, n, env)
        case A.Tuple(items):
            return tuple(scalar(scope, x, env, frozenset(), True) for x in items)
    return (scalar(scope, n, env, frozenset(), True),)


def is_vector_node(n: A.Node) -> bool:
    return isinstance(n, (A.TraceRef, A.Tuple))
