"""Gives back the core objective: a linear sum of robustness, path-length and effort terms.

The terms measure traces the plan chooses, so they may only name existentially
quantified trace variables.
"""

from __future__ import annotations

from dataclasses import replace

from ... import core as C
from ...core.normal import nnf, simplify
from ...core.walk import nodes
from .. import syntax as A
from ..printer import expr_text
from .expressions import const, trace_vector
from .formulas import formula
from .scope import CONSTANTS, MATH_FUNCS, Scope, TraceVal, _suggest


def objective(scope: Scope, od: A.ObjectiveDecl, env, body: C.Formula | None) -> C.Objective:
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
                lc, rc = is_const_node(scope, l), is_const_node(scope, r)
                if lc:
                    linear(r, scale * const(scope, l))
                    return
                if rc:
                    linear(l, scale * const(scope, r))
                    return
                scope.fail("the objective must be linear: a product of two terms is not", n.span)
            case A.Arith("/", l, r):
                if is_const_node(scope, r):
                    d = const(scope, r)
                    if d == 0.0:
                        scope.fail("division by zero: the denominator is the constant 0", r.span)
                    linear(l, scale / d)
                    return
                scope.fail("the objective must be linear: it can only be divided by a constant", n.span)
            case A.Arith("^", _, _):
                scope.fail("the objective must be linear: powers are not", n.span,
                           "the seed's squared step length is pathlength(a.pos, squared); see docs/language.md")
        if is_const_node(scope, n):
            constant += scale * const(scope, n)
            return
        terms.append(objective_term(scope, n, scale, env, body))
        spans.append(n.span)

    spans: list = []
    linear(od.value, 1.0)
    if od.sense == "maximize":
        terms = [replace(t, coef=-t.coef) for t in terms]
        constant = -constant
    for t, span in zip(terms, spans):
        if t.kind is C.ObjectiveTermKind.ROBUSTNESS and t.coef > 0:
            # The encoder bounds robustness from below only (a margin r <= rho, of the body or of
            # phi); minimising it would need the equality, which the MILP does not state: the
            # solver would lower the margin, not the plan's robustness, and its optimum be wrong.
            what = "robustness(...) of a formula" if t.formula is not None else "robustness"
            scope.fail(f"{what} can only be maximised: here it is minimised", span,
                       "write '- c * robustness' in a minimize (or '+ c * robustness' in a maximize)")
    return C.Objective(tuple(terms), constant, od.sense == "maximize")


def is_const_node(scope: Scope, n) -> bool:
    match n:
        case A.Number():
            return True
        case A.Name(i):
            return i in scope.params or i in CONSTANTS
        case A.Neg(a):
            return is_const_node(scope, a)
        case A.Arith(_, l, r):
            return is_const_node(scope, l) and is_const_node(scope, r)
        case A.Call(f, args):
            return f.id in MATH_FUNCS and all(is_const_node(scope, a) for a in args)
    return False


def objective_term(scope: Scope, n, coef, env, body) -> C.ObjectiveTerm:
    K = C.ObjectiveTermKind
    match n:
        case A.Name("robustness"):
            if body is None:
                scope.fail("'robustness' refers to the formula, but the spec has none", n.span)
            return C.ObjectiveTerm(coef, K.ROBUSTNESS)
        case A.Call(A.Name("robustness"), args):
            if len(args) != 1:
                scope.fail("robustness(...) takes one formula", n.span)
            sub = formula(scope, args[0], env)
            if scope.horizon and C.depth(sub) > scope.horizon:
                scope.fail(f"this formula looks {C.depth(sub)} steps ahead but the horizon is {scope.horizon}",
                           args[0].span)
            universal = sorted(q for q in C.traces_used(sub) if scope.prefix_kinds[q] is not C.QuantifierKind.EXISTS)
            if universal:
                scope.fail("the objective can only measure existentially quantified traces; this formula uses a"
                           " universal one", args[0].span,
                           "a plan's cost is about the traces it chooses, not the ones it must withstand")
            if any(isinstance(m, C.BoolConst) for m in nodes(simplify(nnf(simplify(sub))))):
                scope.fail("the robustness of this formula is infinite or has an infinite part (it contains"
                           " true or false once simplified)", args[0].span)
            return C.ObjectiveTerm(coef, K.ROBUSTNESS, formula=sub)
        case A.Call(A.Name("pathlength" | "effort") as f, args):
            if not 1 <= len(args) <= 2:
                scope.fail(f"{f.id}(signal) or {f.id}(signal, norm) with norm 1, 2, inf or squared", n.span)
            norm = "1"
            if len(args) == 2:
                a = args[1]
                if isinstance(a, A.Name) and a.id in ("inf", "squared"):
                    norm = a.id
                elif isinstance(a, A.Number) and a.value in (1, 2):
                    norm = "1" if a.value == 1 else "2"
                else:
                    scope.fail("the norm must be 1, 2, inf or squared", a.span,
                               "squared is the sum of squared Euclidean norms, the seed paper's step cost")
            return signal_term(scope, f.id, args[0], coef, norm, env)
    scope.fail(f"unknown objective term '{expr_text(n)}'", n.span,
               "terms are robustness, robustness(formula), pathlength(a.out[, norm]) and effort(a[.input][, norm]),"
               " with norm 1, 2, inf or squared")


def signal_term(scope: Scope, kind, arg, coef, norm, env) -> C.ObjectiveTerm:
    K = C.ObjectiveTermKind
    if kind == "effort":
        # A plan's effort is over the inputs it chooses: a disturbance is nature's, not a cost it can lower.
        controls = {n: i for n, i in scope.inputs.items() if scope.declared[n][0] == "input"}
        if isinstance(arg, A.Name):
            t = trace_of(scope, arg, env)
            return C.ObjectiveTerm(coef, K.EFFORT, t.index, norm, inputs=tuple(sorted(controls.values())))
        if isinstance(arg, A.TraceRef):
            t = trace_of(scope, arg.trace, env)
            if arg.field.id in scope.inputs and arg.field.id not in controls:
                scope.fail(f"'{arg.field.id}' is a disturbance: nature picks it, so it has no effort to minimise",
                           arg.field.span, "effort(...) sums the inputs a plan chooses")
            if arg.field.id not in scope.inputs:
                scope.fail(f"'{arg.field.id}' is not an input", arg.field.span, _suggest(arg.field.id, controls))
            return C.ObjectiveTerm(coef, K.EFFORT, t.index, norm, inputs=(scope.inputs[arg.field.id],))
        scope.fail("effort(...) takes a trace variable or one of its inputs, e.g. effort(a) or effort(a.v)",
                   arg.span)
    if not isinstance(arg, A.TraceRef):
        scope.fail("pathlength(...) takes a trace's state or output, e.g. pathlength(a.pos)", arg.span)
    t = trace_of(scope, arg.trace, env)
    return C.ObjectiveTerm(coef, K.PATHLENGTH, t.index, norm, exprs=trace_vector(scope, arg, env))


def trace_of(scope: Scope, n: A.Name, env) -> TraceVal:
    v = env.get(n.id)
    if not isinstance(v, TraceVal):
        scope.fail(f"'{n.id}' is not a quantified trace variable", n.span)
    if scope.prefix_kinds[v.index] is not C.QuantifierKind.EXISTS:
        scope.fail(f"the objective can only measure existentially quantified traces; '{n.id}' is universal",
                   n.span, "a plan's cost is about the traces it chooses, not the ones it must withstand")
    return v
