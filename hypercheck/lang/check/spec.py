"""Gives back the checked core of a whole spec: its parts checked in order, every error collected.

The order matters for which names each part can see (top-level parameters and
the system in source order, then regions and definitions, then the formula,
then the objective) and for reporting each independent mistake once.
"""

from __future__ import annotations

from typing import Any

from ... import core as C
from ...core.normal import split_abs
from ...errors import SpecErrors, SpecWarning
from ...options import OPTIONS, Option, Place
from .. import syntax as A
from ..limits import MAX_FORMULA_NESTING
from .expressions import const, const_int
from .formulas import formula
from .objective import objective
from .regions import region
from .scope import OPTION_NAMES, Scope, TraceVal, Value, _suggest
from .system import param_decl, system


def check_spec(scope: Scope, tree: A.SpecFile) -> C.Spec:
    """The core of ``tree``; raises :class:`SpecErrors` listing every problem found."""
    items = tree.items
    by_kind: dict[type, list] = {}
    for it in items:
        by_kind.setdefault(type(it), []).append(it)
    for kind, label in ((A.SystemDecl, "system"), (A.HorizonDecl, "horizon"), (A.ToleranceDecl, "tolerance"),
                        (A.FormulaDecl, "formula"), (A.ObjectiveDecl, "objective"), (A.ExpectDecl, "expect")):
        for extra in by_kind.get(kind, [])[1:]:
            scope.attempt(scope.fail, f"only one {label} is allowed per spec", extra.span)
    systems = by_kind.get(A.SystemDecl, [])
    if not systems:
        scope.attempt(scope.fail, "the spec has no system", None, "declare one with 'system NAME ... end'")
    # Top-level params may be used by the system (and vice versa) in source order.
    checked_system = None
    for it in items:
        if isinstance(it, A.ParamDecl):
            param_decl(scope, it)
        elif it is (systems[0] if systems else None):
            scope.declare(it.name, "system")
            checked_system = scope.attempt(system, scope, it)
    horizon = 0
    hz = by_kind.get(A.HorizonDecl, [])
    if not hz:
        scope.attempt(scope.fail, "the spec has no horizon", None, "add e.g. 'horizon 20'")
    else:
        horizon = scope.attempt(const_int, scope, hz[0].value, "the horizon", 1, default=0)
    tol = by_kind.get(A.ToleranceDecl, [])
    if tol:
        t = scope.attempt(const, scope, tol[0].value, "the tolerance")
        if t is not None and t < 0:
            scope.attempt(scope.fail, f"the tolerance must not be negative, not {t:g}", tol[0].value.span)
        scope.tolerance = t
    checked_options = options(scope, by_kind.get(A.OptionDecl, []))
    expect = None
    for ex in by_kind.get(A.ExpectDecl, [])[:1]:
        if ex.value.id not in C.EXPECT_VALUES:
            scope.attempt(scope.fail, f"unknown expectation '{ex.value.id}'", ex.value.span,
                          "choose one of: " + ", ".join(C.EXPECT_VALUES))
        expect = C.Expect(ex.value.id) if ex.value.id in C.EXPECT_VALUES else None
    for it in items:
        if isinstance(it, A.RegionDecl):
            if scope.declare(it.name, "region"):
                r = scope.attempt(region, scope, it.region, it.name.id)
                if r is not None:
                    scope.regions[it.name.id] = r
                else:
                    scope.failed.add(it.name.id)
        elif isinstance(it, A.DefineDecl):
            if scope.declare(it.name, "definition"):
                if len({p.id for p in it.params}) != len(it.params):
                    scope.attempt(scope.fail, f"definition '{it.name.id}' repeats a parameter name", it.span)
                scope.defines[it.name.id] = it
    prefix: list[C.Quantifier] = []
    scope.horizon = horizon
    env: dict[str, Value] = {}
    body = None
    fd = (by_kind.get(A.FormulaDecl) or [None])[0]
    if fd is not None:
        for q in fd.prefix:
            for nm in q.names:
                if nm.id in env:
                    scope.attempt(scope.fail, f"trace variable '{nm.id}' is quantified twice", nm.span)
                    continue
                if nm.id in scope.declared:
                    what, _ = scope.declared[nm.id]  # not kind: kind is a declaration class above
                    article = "an" if what[0] in "aeiou" else "a"
                    scope.attempt(scope.fail, f"trace variable '{nm.id}' has the name of {article} {what}", nm.span)
                    continue
                env[nm.id] = TraceVal(len(prefix), nm.id)
                qkind = C.QuantifierKind(q.kind)  # the grammar admits only these two words
                prefix.append(C.Quantifier(qkind, nm.id))
                scope.prefix_kinds.append(qkind)
        if not fd.prefix:
            scope.attempt(scope.fail, "the formula has no quantifier prefix", fd.span,
                          "start it with e.g. 'exists a.' and refer to states as a.x")
        if systems:  # check the formula even when the system had errors: its names are known
            body = too_deep_at(scope, fd.body.span, formula, scope, fd.body, env)
        if body is not None and C.nesting(body) > MAX_FORMULA_NESTING:
            scope.attempt(scope.fail, f"with its definitions expanded the formula nests {C.nesting(body):,} levels"
                          f" deep, more than {MAX_FORMULA_NESTING:,}", fd.body.span,
                          "a chain of definitions nests as deep as all of them together: flatten some of them")
            body = None
        if body is not None:
            # abs standing alone in a comparison ('abs(r.px - s.px) <= d') as the rows or the
            # disjunction it is: the same robustness, and affine, so it is solved exactly.
            body = split_abs(body)
            d = C.depth(body)
            if horizon and d > horizon:
                scope.attempt(scope.fail, f"the formula looks {d} steps ahead but the horizon is {horizon}"
                              f" (it exceeds the horizon by {d - horizon})", fd.body.span,
                              f"raise the horizon to at least {d} or shorten the intervals")
    checked_objective = None
    od = (by_kind.get(A.ObjectiveDecl) or [None])[0]
    for name, define in scope.defines.items():  # not d: d is the formula's depth above
        if name not in scope.used_defines:
            scope.warnings.append(SpecWarning(
                f"definition '{name}' is never used, so its body was not checked", define.name.span))
    if od is not None and systems:
        checked_objective = too_deep_at(scope, od.span, objective, scope, od, env, body)
    if scope.tolerance is None and scope.tolerance_needed_at is not None:
        scope.attempt(scope.fail, "'==' between real values needs a tolerance", scope.tolerance_needed_at,
                      "add e.g. 'tolerance 0.01' to the spec")
    if scope.errors:
        raise SpecErrors(scope.errors)
    assert checked_system is not None
    return C.Spec(system=checked_system, horizon=horizon, tolerance=scope.tolerance, prefix=tuple(prefix), body=body,
                  objective=checked_objective, options=checked_options, expect=expect,
                  regions=tuple(scope.regions.values()), warnings=tuple(scope.warnings), path=scope.path,
                  horizon_span=hz[0].value.span if hz else None, conjuncts=_conjuncts(fd, body))


def _conjuncts(fd, body: C.Formula | None) -> tuple[str, ...]:
    """The text of the body's top-level conjuncts as written, where they map one to one onto the core
    body's (an ``&`` of the syntax is an And of its arguments' formulas, in order); () otherwise."""
    from ..printer import expr_text

    if fd is None or body is None:
        return ()
    items = fd.body.args if isinstance(fd.body, A.And) else (fd.body,)
    count = len(body.args) if isinstance(body, C.And) and isinstance(fd.body, A.And) else 1
    if len(items) != count:
        return ()
    return tuple(expr_text(n) for n in items)


def too_deep_at(scope: Scope, span, fn, *args):
    """``fn(*args)`` as :meth:`Scope.attempt` does it, with a stack overflow reported at ``span``.

    The syntax's nesting is bounded, but a chain of definitions can nest deeper
    than the stack allows while the checker expands it.
    """
    try:
        return scope.attempt(fn, *args)
    except RecursionError:
        scope.attempt(scope.fail, "with its definitions expanded this nests too deeply to be checked", span,
                      "a chain of definitions nests as deep as all of them together: flatten some of them")
        return None


def options(scope: Scope, decls: list[A.OptionDecl]) -> C.Options:
    """The spec's ``option`` lines, each value judged by the option schema (:mod:`hypercheck.options`)."""
    values: dict[str, Any] = {}  # by option name: a word, an integer or a number, as each field of Options takes
    for od in decls:
        name = od.name.id
        if name not in OPTION_NAMES:
            scope.attempt(scope.fail, f"unknown option '{name}'", od.name.span,
                          _suggest(name, OPTION_NAMES) or "options: " + ", ".join(sorted(OPTION_NAMES)))
            continue
        if name in values:
            scope.attempt(scope.fail, f"option '{name}' is set twice", od.span)
            continue
        v = scope.attempt(option_value, scope, OPTIONS[name], od.value)
        if v is not None:
            values[name] = v
    return C.Options(**values)


def option_value(scope: Scope, option: Option[Any], node: A.Node) -> Any:
    """The value ``node`` gives ``option``: a word, or a constant (a whole one made an int for an int option)."""
    hint = None
    value: Any
    if option.kind == "word":
        value = node.id if isinstance(node, A.Name) else None
        shown = value
        hint = _suggest(value, set(option.words)) if value else None
    else:
        shown = const(scope, node, f"option {option.name}")  # a constant that is not finite is refused here
        value = int(shown) if option.kind == "int" and float(shown).is_integer() else shown
    reason = option.refusal(value)
    if reason is not None:
        scope.fail(option.message(Place.SPEC, reason, shown), node.span, hint)
    return value
