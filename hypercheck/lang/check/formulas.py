"""Gives back core formulas: temporal operators, comparisons, region membership, definitions and expansions.

Definitions and expansions are expanded in place, implications and chained
comparisons desugared, so none of them reach the core.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import fields, is_dataclass, replace
from typing import Any, cast

from ... import core as C
from ...core.expr import evaluate_const, variables
from .. import syntax as A
from ..limits import MAX_EXPANSION_NODES
from ..printer import expr_text, region_text
from .expressions import const_int, is_vector_node, scalar, time_interval, vector
from .regions import region, region_atom, region_by_name
from .scope import CONSTANTS, MATH_FUNCS, NumberVal, RegionVal, Scope, TraceVal, TupleVal, Value, _Abort, _suggest


def formula(scope: Scope, n: A.Node, env: dict[str, Value], stack: tuple[str, ...] = ()) -> C.Formula:
    match n:
        case A.BoolLit(v):
            return C.BoolConst(v)
        case A.Not(a):
            return C.Not(formula(scope, a, env, stack))
        case A.And(args):
            return C.And(formulas(scope, args, env, stack))
        case A.Or(args):
            return C.Or(formulas(scope, args, env, stack))
        # fa, fb, not a, b: a is a syntax node in the cases above
        case A.Implies(l, r):
            fa, fb = formulas(scope, (l, r), env, stack)
            return C.Or((C.Not(fa), fb), implication=label(l, env))
        case A.Iff(l, r):
            fa, fb = formulas(scope, (l, r), env, stack)
            return C.Or((C.And((fa, fb)), C.And((C.Not(fa), C.Not(fb)))))
        case A.Eventually(iv, a):
            lo, hi = time_interval(scope, iv, env)
            return C.Eventually(lo, hi, formula(scope, a, env, stack))
        case A.Always(iv, a):
            lo, hi = time_interval(scope, iv, env)
            return C.Always(lo, hi, formula(scope, a, env, stack))
        case A.Until(iv, l, r):
            lo, hi = time_interval(scope, iv, env)
            fa, fb = formulas(scope, (l, r), env, stack)
            return C.Until(lo, hi, fa, fb)
        case A.Compare():
            return compare(scope, n, env)
        case A.Member(subject, reg, negated):
            return member(scope, subject, reg, negated, env, n)
        case A.Call():
            return call(scope, n, env, stack)
        case A.Expansion():
            return expansion(scope, n, env, stack)
        case A.Name(i) if i in scope.defines:
            scope.fail(f"'{i}' is a definition: call it with its arguments, e.g. {i}(...)", n.span)
    what = {A.Number: "a number", A.Name: "a name", A.TraceRef: "a signal", A.Tuple: "a tuple"}.get(
        type(n), "a numeric expression")
    scope.fail(f"expected a formula, found {what} '{expr_text(n)}'", n.span,
               "compare it with something, e.g. 'a.x >= 0'" if what != "a name" else None)


def formulas(scope: Scope, nodes, env, stack) -> tuple[C.Formula, ...]:
    """Each child's formula; errors in one child do not hide errors in the others."""
    out, failed = [], False
    for c in nodes:
        try:
            out.append(formula(scope, c, env, stack))
        except _Abort:
            failed = True
    if failed:
        raise _Abort
    return tuple(out)


def label(n: A.Node, env: dict[str, Value]) -> str:
    """Source text of ``n`` with bound names replaced by what they stand for (for reports)."""

    def rename(x):
        # A trace reference names a trace and a membership a region: a name bound to anything else stays
        # (the checker reports it; the label must not turn 'r.x' into '1.x', which is not a node it can print).
        if isinstance(x, A.TraceRef) and not isinstance(env.get(x.trace.id), TraceVal):
            return x
        if isinstance(x, A.Member) and isinstance(x.region, A.Name) and not isinstance(
                env.get(x.region.id, RegionVal(None)), RegionVal):  # type: ignore[arg-type]  # a default only its type is looked at
            return replace(x, subject=rename(x.subject))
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


def compare(scope: Scope, n: A.Compare, env) -> C.Formula:
    atoms: list[C.Formula] = []
    for op, l, r in zip(n.ops, n.operands, n.operands[1:]):
        text = label(A.Compare((op,), (l, r)), env)
        if op in ("==", "!="):
            lv, rv = vector(scope, l, env), vector(scope, r, env)
            if len(lv) != len(rv):
                scope.fail(f"cannot compare a {len(lv)}-vector with a {len(rv)}-vector", n.span)
            if scope.tolerance is None:
                scope.tolerance_needed_at = scope.tolerance_needed_at or n.span
            tol = C.Const(scope.tolerance or 0.0)
            rows = []
            for a, b in zip(lv, rv):
                d = C.Binary("-", a, b)
                rows += [C.Binary("-", tol, d), C.Binary("+", tol, d)]
            atom = C.Atom(C.AtomKind.EQUAL, tuple(rows), False, text.replace("!=", "=="), n.span)
            atoms.append(C.Not(atom) if op == "!=" else atom)
            continue
        if is_vector_node(l) or is_vector_node(r):
            lv, rv = vector(scope, l, env), vector(scope, r, env)
            if len(lv) != 1 or len(rv) != 1:
                scope.fail(f"'{op}' compares numbers, but one side is a vector", n.span,
                           "compare one component (e.g. a.pos[0]) or use 'in' with a region")
            a, b = lv[0], rv[0]
        else:
            a = scalar(scope, l, env, frozenset(), True)
            b = scalar(scope, r, env, frozenset(), True)
        row = C.Binary("-", b, a) if op in ("<=", "<") else C.Binary("-", a, b)
        if not variables(row):
            v = evaluate_const(row)
            atoms.append(C.BoolConst(v > 0 if op in ("<", ">") else v >= 0))
            continue
        atoms.append(C.Atom(C.AtomKind.COMPARE, (row,), op in ("<", ">"), text, n.span))
    return atoms[0] if len(atoms) == 1 else C.And(tuple(atoms))


def member(scope: Scope, subject, reg, negated, env, n) -> C.Formula:
    vec = vector(scope, subject, env)
    if isinstance(reg, A.Name):
        target = region_by_name(scope, reg, env)
    else:
        target = region(scope, reg, region_text(reg), env)
    if target.dim != len(vec):
        scope.fail(f"'{label(subject, env)}' has {len(vec)} dimension(s) but region {target.name}"
                   f" has {target.dim}", n.span)
    subj = label(subject, env)
    leaves = region_leaves(scope, target)
    if leaves > 1:  # a union is shared by name, but each use builds one atom per box or polytope it holds
        charge_nodes(scope, leaves, n.span, f"'{region_text(reg) if not isinstance(reg, A.Name) else reg.id}'"
                     f" (a union of {leaves:,} boxes and polytopes)")
    f = region_atom(vec, target, subj)
    return C.Not(f) if negated else f


def region_leaves(scope: Scope, region: C.Region) -> int:
    """The boxes and polytopes a region flattens to, counted over its unions without expanding them.

    A union of unions is shared, not copied (``R2 = union(R1, R1)``), so the count can
    double per level; each region's count is kept (with the region, so that its id is not
    reused), and the walk is a loop, not a recursion.
    """
    memo = scope.region_leaves
    stack = [region]
    while stack:
        r = stack[-1]
        if id(r) in memo:
            stack.pop()
        elif r.kind != "union":
            memo[id(r)] = (r, 1)
            stack.pop()
        elif todo := [m for m in r.members if id(m) not in memo]:
            stack.extend(todo)
        else:
            memo[id(r)] = (r, sum(memo[id(m)][1] for m in r.members))
            stack.pop()
    return memo[id(region)][1]


def value(scope: Scope, n: A.Node, env: dict[str, Value]) -> Value:
    """What a definition argument or list element stands for."""
    if isinstance(n, A.Name):
        if n.id in env:
            return env[n.id]
        if n.id in scope.regions:
            return RegionVal(scope.regions[n.id])
        if n.id in scope.params or n.id in CONSTANTS:
            return NumberVal(cast(float, scope.params.get(n.id, CONSTANTS.get(n.id))))  # in one of them: just checked
        scope.fail(f"unknown name '{n.id}'", n.span, _suggest(n.id, list(env) + list(scope.regions)))
    if isinstance(n, (A.Box, A.Polytope, A.Union_)):
        return RegionVal(region(scope, n, region_text(n), env))
    if isinstance(n, (A.TraceRef, A.Index)):
        scope.fail(f"'{expr_text(n)}' is a signal; definition arguments and list elements are trace variables,"
                   " regions or numbers", n.span)
    e = scalar(scope, n, env, frozenset(), trace_ok=False)
    if variables(e):  # pragma: no cover - scalar() with no spaces allowed cannot return variables
        scope.fail("expected a constant", n.span)
    return NumberVal(evaluate_const(e))


def call(scope: Scope, n: A.Call, env, stack) -> C.Formula:
    f = n.func.id
    if f not in scope.defines:
        if f in MATH_FUNCS:
            scope.fail(f"'{f}(...)' is a number, not a formula", n.span, "compare it, e.g. sin(a.th) >= 0")
        hint = A.stl_hint(f) if f in A.STL_SPELLINGS else _suggest(f, scope.defines)
        scope.fail(f"unknown definition '{f}'", n.func.span, hint)
    d = scope.defines[f]
    scope.used_defines.add(f)
    if f in stack:
        cycle = " -> ".join(stack[stack.index(f):] + (f,))
        scope.fail(f"recursive definition: {cycle}", n.span, "definitions are expanded in place and cannot recurse")
    if len(n.args) != len(d.params):
        scope.fail(f"'{f}' takes {len(d.params)} argument(s) but {len(n.args)} were given", n.span,
                   f"it is defined as {f}({', '.join(p.id for p in d.params)}) at line {d.span.line}"
                   if d.span else None)
    inner = {}
    for p, a in zip(d.params, n.args):
        inner[p.id] = v = value(scope, a, env)
        check_argument(scope, f, p.id, v, a)
    charge(scope, 1, d.body, n.span, f"expanding '{f}' here")
    # A definition sees its own parameters and the global names, never the caller's bindings.
    return formula(scope, d.body, inner, stack + (f,))


_KIND_WORDS = {"trace": "a trace variable", "region": "a region", "number": "a number"}


def _kind_of(v: Value) -> str | None:
    match v:
        case TraceVal():
            return "trace"
        case RegionVal():
            return "region"
        case NumberVal():
            return "number"
    return None


def check_argument(scope: Scope, f: str, param: str, v: Value, arg: A.Node) -> None:
    """Fail at ``arg`` if the definition ``f`` uses ``param`` as another kind of thing than ``v`` is.

    Checked here, at the call, so that the error points at the argument that is
    wrong rather than at a use inside the definition's body.
    """
    uses = parameter_uses(scope, f).get(param, ())
    kind = _kind_of(v)
    if not uses or kind is None or any(k == kind for k, _ in uses):
        return
    used_as, where = uses[0]
    at = f" (at line {where.line}, column {where.column})" if where else ""
    scope.fail(f"'{f}' uses its parameter '{param}' as {_KIND_WORDS[used_as]}{at}, but this argument is"
               f" {_KIND_WORDS[kind]}", arg.span, f"pass {_KIND_WORDS[used_as]} here")


# Fields of syntax nodes whose names are not references to values: a box's or polytope's output
# (an output of the system), a called function's or definition's name, a trace reference's field.
_NOT_REFERENCES = {(A.Box, "output"), (A.Polytope, "output"), (A.Call, "func"), (A.TraceRef, "field")}
# Nodes whose direct children are formulas: a bare name there is a formula (an error the body's check reports).
_FORMULA_PARENTS = (A.Not, A.And, A.Or, A.Implies, A.Iff, A.Eventually, A.Always, A.Until)


def parameter_uses(scope: Scope, f: str, _visiting: frozenset[str] = frozenset()) -> dict[str, tuple]:
    """For each parameter of definition ``f``: the kinds it is used as in the body, each with where it is first.

    A kind is ``"trace"`` (``r.x``), ``"region"`` (``... in r``, ``union(r, ...)``)
    or ``"number"`` (arithmetic, comparisons, interval bounds, indices); a
    parameter passed on to another definition has that definition's uses. A
    name an expansion in the body binds again is not the parameter. Walked
    without recursion over the syntax (a body may nest as deep as the syntax allows).
    """
    if f in scope.param_uses:
        return scope.param_uses[f]
    d = scope.defines[f]
    params = {p.id for p in d.params}
    uses: dict[str, dict[str, object]] = {p: {} for p in params}  # the first use of each kind, in source order
    stack: list[tuple[object, frozenset[str], bool]] = [(d.body, frozenset(), False)]
    while stack:
        x, hidden, as_formula = stack.pop()

        def visit(child, hid=hidden, formula_pos=False):
            stack.append((child, hid, formula_pos))

        def ref(name: A.Name, kind: str, hid=hidden):
            if name.id in params and name.id not in hid:
                uses[name.id].setdefault(kind, name.span)

        match x:
            case A.Name():
                if not as_formula:
                    ref(x, "number")
                continue
            case A.TraceRef(t, _):
                ref(t, "trace")
                continue
            case A.Member(subject, reg, _):
                if isinstance(reg, A.Name):
                    ref(reg, "region")
                else:
                    visit(reg)
                visit(subject)
                continue
            case A.Union_(names):
                for m in names:
                    ref(m, "region")
                continue
            case A.Call(fn, args) if fn.id in scope.defines:
                callee = scope.defines[fn.id]
                cycle = fn.id == f or fn.id in _visiting  # a recursive definition: reported where it is expanded
                inner = {} if cycle else parameter_uses(scope, fn.id, _visiting | {f})
                for p, a in zip(callee.params, args):
                    if isinstance(a, A.Name):
                        for kind, _ in inner.get(p.id, ()):
                            ref(a, kind)
                    else:
                        visit(a)
                continue
            case A.Expansion(_, names, _, source, body):
                # List elements are whatever the body makes of the binder: only their sub-expressions are numbers.
                # A list's items are nodes or, nested, lists.
                srcs: list[A.Node | A.ListLit | A.ListCall] = [source]
                while srcs:
                    lst = srcs.pop()  # not s: s is a node above
                    if isinstance(lst, A.ListLit):
                        srcs.extend(i for i in lst.items if isinstance(i, (A.ListLit, A.ListCall)))
                        for i in lst.items:
                            if not isinstance(i, (A.Name, A.ListLit, A.ListCall)):
                                visit(i)
                    elif isinstance(lst, A.ListCall):
                        for arg in lst.args:  # not a: a is a node above
                            (srcs.append if isinstance(arg, (A.ListLit, A.ListCall)) else visit)(arg)
                visit(body, hidden | {m.id for m in names}, True)
                continue
        if not is_dataclass(x) or isinstance(x, type):
            continue
        children_are_formulas = isinstance(x, _FORMULA_PARENTS)
        for fl in reversed(fields(x)):
            if fl.name == "span" or (type(x), fl.name) in _NOT_REFERENCES:
                continue
            val = getattr(x, fl.name)
            formula_child = children_are_formulas and fl.name != "interval"
            for c in reversed(val if isinstance(val, tuple) else (val,)):
                if is_dataclass(c) and not isinstance(c, type):
                    visit(c, hidden, formula_child)
    # Cached even when a cycle was cut short: recursive definitions are an error of their own.
    out = scope.param_uses[f] = {p: tuple(u.items()) for p, u in uses.items()}
    return out


def list_values(scope: Scope, src, env) -> list[Value]:
    match src:
        case A.ListLit(items):
            return [value(scope, x, env) for x in items]
        case A.ListCall(fn, args):
            if fn in ("combinations", "permutations"):
                if len(args) != 2 or not isinstance(args[0], (A.ListLit, A.ListCall)) or isinstance(
                        args[1], (A.ListLit, A.ListCall)):
                    scope.fail(f"{fn}(list, k) takes a list and a count", src.span)
                elems = list_values(scope, args[0], env)  # not items: ListLit(items) binds syntax nodes above
                k = const_int(scope, args[1], f"the count of {fn}", env=env, unit="")
                if k > len(elems):
                    scope.fail(f"{fn} of {len(elems)} elements taken {k} at a time is empty", args[1].span)
                count = math.comb(len(elems), k) if fn == "combinations" else math.perm(len(elems), k)
                if count > MAX_EXPANSION_NODES:
                    scope.fail(f"{fn} of {len(elems)} elements taken {k} at a time has {count:,} elements,"
                               f" more than an expansion may build ({MAX_EXPANSION_NODES:,})", src.span,
                               "use fewer elements or a smaller count")
                gen = itertools.combinations if fn == "combinations" else itertools.permutations
                return [TupleVal(tuple(c)) for c in gen(elems, k)]
            # zip
            lists = []
            for a in args:
                if not isinstance(a, (A.ListLit, A.ListCall)):
                    scope.fail("zip(...) takes lists", a.span)
                lists.append(list_values(scope, a, env))
            if len({len(x) for x in lists}) > 1:
                scope.fail(f"zip of lists of different lengths ({', '.join(str(len(x)) for x in lists)})", src.span)
            return [TupleVal(tuple(t)) for t in zip(*lists)]
    raise TypeError(src)


def expansion(scope: Scope, n: A.Expansion, env, stack) -> C.Formula:
    elems = list_values(scope, n.source, env)
    names = [x.id for x in n.names]
    if len(set(names)) != len(names):
        scope.fail("an expansion binds the same name twice", n.span)
    charge(scope, len(elems), n.body, n.span, f"this expansion over {len(elems):,} elements")
    parts = []
    for el in elems:
        if n.tuple_binder:
            items = el.items if isinstance(el, TupleVal) else (el,)
            if len(items) != len(names):
                scope.fail(f"the binder ({', '.join(names)}) has {len(names)} name(s) but the elements have"
                           f" {len(items)}", n.span)
        else:
            if isinstance(el, TupleVal):
                scope.fail(f"the elements are tuples of {len(el.items)}: bind them with a tuple, e.g."
                           f" ({', '.join(f'x{i + 1}' for i in range(len(el.items)))})", n.names[0].span)
            items = (el,)
        inner = dict(env)
        inner.update(zip(names, items))
        parts.append(formula(scope, n.body, inner, stack))
    if not parts:
        return C.BoolConst(n.kind == "all")
    if len(parts) == 1:
        return parts[0]
    return C.Or(tuple(parts)) if n.kind == "any" else C.And(tuple(parts))


def syntax_size(scope: Scope, n: A.Node) -> int:
    """The number of syntax nodes in ``n`` (counted once per node, without recursion)."""
    key = id(n)
    if key not in scope.sizes:
        stack: list[Any]  # syntax nodes and the dataclasses inside them (items, intervals)
        count, stack = 0, [n]
        while stack:
            x = stack.pop()
            count += 1
            for f in fields(x):
                v = getattr(x, f.name)
                if isinstance(v, tuple):
                    stack.extend(c for c in v if is_dataclass(c) and not isinstance(c, type))
                elif is_dataclass(v) and not isinstance(v, type) and f.name != "span":
                    stack.append(v)
        scope.sizes[key] = count
    return scope.sizes[key]


def charge_nodes(scope: Scope, nodes: int, span, what: str,
                 hint: str = "a union of unions is shared, but each use of it builds every box and polytope it holds"
                 ) -> None:
    """Count ``nodes`` about to be built against the expansion limit; fail at ``span`` past it (see charge)."""
    if scope.expansion_over:
        raise _Abort
    scope.expanded += nodes
    if scope.expanded > MAX_EXPANSION_NODES:
        scope.expansion_over = True
        scope.fail(f"{what} makes the formula larger than {MAX_EXPANSION_NODES:,} nodes, the limit of"
                   " definitions and expansions", span, hint)


def charge(scope: Scope, copies: int, body: A.Node, span, what: str) -> None:
    """Count ``copies`` of ``body`` against the expansion limit before they are built; fail at ``span`` past it.

    A definition that calls another twice doubles per level, and nested
    expansions multiply: counted as they are built, the formula cannot
    outgrow the limit by more than one body, and the error points at the
    use that crossed it (reported once: the uses still pending stop quietly).
    """
    if scope.expansion_over:
        raise _Abort
    charge_nodes(scope, copies * syntax_size(scope, body), span, what,
                 "a definition that uses another twice doubles in size per level; nested expansions multiply")
