"""Gives back the core system: states, inputs, parameters, updates, outputs, the sampling step and the initial set.

The initial set's emptiness is asked of the scope's emptiness test, so the
language layer needs no LP backend of its own.
"""

from __future__ import annotations

import math
import re

import numpy as np

from ... import core as C
from ...core.expr import linear_form
from .. import syntax as A
from .expressions import const, interval, scalar
from .scope import METHODS, Scope, _Abort, _suggest


def system(scope: Scope, sd: A.SystemDecl) -> C.System | None:
    state_decls: list[C.StateDecl] = []
    input_decls: list[C.InputDecl] = []
    for it in sd.items:
        if isinstance(it, A.StateDecl):
            for s in it.items:
                if scope.declare(s.name, "state"):
                    # After a bad interval, unbounded: no cascade of "outside its bounds" errors.
                    lo, hi = scope.attempt(interval, scope, s.interval, f"state '{s.name.id}'",
                                           default=(-math.inf, math.inf))
                    scope.states[s.name.id] = len(state_decls)
                    state_decls.append(C.StateDecl(s.name.id, lo, hi))
        elif isinstance(it, A.InputDecl):
            kind = "disturbance" if it.disturbance else "input"
            for u in it.items:
                if scope.declare(u.name, kind):
                    decl = scope.attempt(input_item, scope, u, kind,
                                         default=C.InputDecl(u.name.id, 0.0, 0.0, disturbance=it.disturbance))
                    scope.inputs[u.name.id] = len(input_decls)
                    input_decls.append(decl)
        elif isinstance(it, A.ParamDecl):
            param_decl(scope, it)
    if not state_decls:
        scope.attempt(scope.fail, f"system '{sd.name.id}' declares no state", sd.name.span,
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
                if name.id not in scope.states:
                    scope.attempt(scope.fail, f"'{name.id}' is not a state", name.span,
                                  _suggest(name.id, scope.states))
                    continue
                i = scope.states[name.id]
                if i in updates:
                    prev = updates[i][1].span
                    scope.attempt(scope.fail, f"state '{name.id}' already has an update"
                                  + (f" (line {prev.line})" if prev else ""), it.span)
                    continue
                e = scope.attempt(scalar, scope, value, {}, frozenset({"x", "u"}))
                if e is not None:
                    updates[i] = (e, it)
            case A.StepDecl(value, method_name):  # not method: that is the core's below
                h = scope.attempt(const, scope, value, "the step")
                if h is not None and h <= 0:
                    scope.attempt(scope.fail, f"the step must be positive, not {h:g}", value.span)
                m = method_name.id if method_name else "rk4"
                if m not in METHODS:
                    assert method_name is not None  # the default, rk4, is a method
                    scope.attempt(scope.fail, f"unknown integration method '{m}'", method_name.span,
                                  "choose one of: " + ", ".join(METHODS))
                if step is not None:
                    scope.attempt(scope.fail, "the step is declared twice", it.span)
                step = (h or 1.0, m, it)
            case A.InitDecl(items):
                init_items.extend(items)
            case A.OutputDecl(name, value):
                if scope.declare(name, "output"):
                    comps = value.items if isinstance(value, A.Tuple) else (value,)
                    exprs = [scope.attempt(scalar, scope, c, {}, frozenset({"x"})) for c in comps]
                    if all(e is not None for e in exprs):
                        scope.outputs[name.id] = tuple(exprs)
                    else:
                        scope.failed.add(name.id)
    if len(kinds) > 1:
        scope.attempt(scope.fail, "the system mixes 'next' (discrete-time) and 'der' (continuous-time) updates",
                      sd.name.span)
    simulator = scope.attempt(simulator_reference, scope, sd.simulator) if sd.simulator is not None else None
    # A black box: a simulator and no equations at all. Its time is discrete unless a step gives its period.
    black_box = sd.simulator is not None and not kinds
    continuous = kinds == {True} or (black_box and step is not None)
    for state, i in scope.states.items():  # not name: name is an A.Name above
        if black_box:
            break
        if i not in updates and not any(isinstance(it, A.Update) and it.name.id == state for it in sd.items):
            scope.attempt(scope.fail, f"state '{state}' has no update", sd.name.span,
                          f"add 'next {state} = ...' (or 'der {state} = ...' for continuous time)")
    method = None
    h = None
    if black_box:
        if step is not None:
            h = step[0]
            if step[2].method is not None:
                scope.attempt(scope.fail, "a black-box system has no equations to integrate: 'method' applies to"
                              " 'der' equations", step[2].method.span,
                              "drop 'method ...': the simulator steps the system itself, 'step H' is its period")
    elif continuous:
        if step is None:
            scope.attempt(scope.fail, "a continuous-time ('der') system needs a sampling step", sd.name.span,
                          "add e.g. 'step 0.5 method rk4'")
        else:
            h, method = step[0], step[1]
    elif step is not None:
        scope.attempt(scope.fail, "'step' only applies to continuous-time ('der') systems", step[2].span,
                      "discrete-time updates ('next x = ...') already define one step")
    init = scope.attempt(init_set, scope, init_items, sd, state_decls, default=None)
    if (len(updates) != len(state_decls) and not black_box) or init is None or scope.errors:
        return None
    update = () if black_box else tuple(updates[i][0] for i in range(len(state_decls)))
    if method == "zoh":
        for i, (e, it) in sorted(updates.items()):
            if linear_form(e) is None:
                scope.attempt(scope.fail, "method zoh (exact zero-order hold) needs affine dynamics, and this update"
                              " is not affine", it.value.span, "use method rk4 or euler for nonlinear dynamics")
    return C.System(
        name=sd.name.id, states=tuple(state_decls), inputs=tuple(input_decls), update=update, init=init,
        outputs=tuple(C.Output(k, v) for k, v in scope.outputs.items()),
        time="continuous" if continuous else "discrete", step=h, method=method,  # type: ignore[arg-type]  # a name of METHODS: any other was an error, and no system is made
        simulator=simulator, simulator_span=sd.simulator.span if sd.simulator is not None else None,
        update_spans=() if black_box else tuple(updates[i][1].span for i in range(len(state_decls))),
    )


# module.path:attribute, each part a Python identifier (ASCII), the attribute possibly dotted (Class.method).
_IDENT = r"[A-Za-z_][A-Za-z0-9_]*"
_REFERENCE = re.compile(rf"{_IDENT}(\.{_IDENT})*:{_IDENT}(\.{_IDENT})*")


def simulator_reference(scope: Scope, ref: A.SimulatorRef) -> str:
    """The reference ``module.path:attribute`` of a black-box system's simulator, checked as text only.

    Nothing is imported here: running code that a spec names is the user's choice, made later
    (``--allow-python``, ``semantics.blackbox``).
    """
    text = ref.reference
    if not _REFERENCE.fullmatch(text):
        scope.fail(f'a simulator is named "module.path:attribute" (Python names), not "{text}"', ref.span,
                   'for example: system car from "mypkg.models:car"')
    return text


def input_item(scope: Scope, u: A.InputItem, kind: str = "input") -> C.InputDecl:
    """An input's (or, ``kind`` "disturbance", a disturbance's) declaration: its domain and bounds."""
    name = u.name.id
    nature = kind == "disturbance"
    if u.domain == "law":
        return _law(scope, u)
    if u.domain == "set":
        vals = sorted({const(scope, v, f"a value of {kind} '{name}'") for v in u.values})
        return C.InputDecl(name, vals[0], vals[-1], "set", tuple(vals), disturbance=nature)
    assert u.interval is not None  # the parser gives a real or an integer input its interval
    lo, hi = interval(scope, u.interval, f"{kind} '{name}'")
    if u.domain == "int":
        if math.ceil(lo) > math.floor(hi):
            scope.fail(f"integer {kind} '{name}' has no integer value in [{lo:g}, {hi:g}]", u.interval.span)
        return C.InputDecl(name, float(math.ceil(lo)), float(math.floor(hi)), "int", disturbance=nature)
    return C.InputDecl(name, lo, hi, "real", disturbance=nature)


LAWS = {"normal": ("mean", "standard deviation"), "uniform": ("lower bound", "upper bound")}


def _law(scope: Scope, u: A.InputItem) -> C.InputDecl:
    """A random disturbance ``w ~ normal(mean, sd)`` or ``w ~ uniform(lo, hi)``."""
    name, law = u.name.id, u.law
    assert law is not None  # the parser gives a law its name
    if law.id not in LAWS:
        scope.fail(f"unknown distribution '{law.id}' for disturbance '{name}'", law.span,
                   _suggest(law.id, list(LAWS)) or "write normal(mean, sd) or uniform(lo, hi)")
    args = LAWS[law.id]
    if len(u.values) != len(args):
        scope.fail(f"{law.id}(...) takes {len(args)} arguments ({', '.join(args)}), not {len(u.values)}",
                   u.span)
    a, b = (const(scope, v, f"the {what} of disturbance '{name}'") for v, what in zip(u.values, args))
    if law.id == "normal":
        if not b > 0:
            scope.fail(f"the standard deviation of disturbance '{name}' must be positive, not {b:g}", u.values[1].span)
        return C.InputDecl(name, -math.inf, math.inf, "real", disturbance=True, law=("normal", a, b))
    if not a < b:
        scope.fail(f"uniform({a:g}, {b:g}) for disturbance '{name}' is empty or a point: the lower bound must be"
                   " below the upper", u.span)
    return C.InputDecl(name, a, b, "real", disturbance=True, law=("uniform", a, b))


def param_decl(scope: Scope, pd: A.ParamDecl) -> None:
    for p in pd.items:
        if scope.declare(p.name, "parameter"):
            v = scope.attempt(const, scope, p.value, f"parameter '{p.name.id}'")
            scope.params[p.name.id] = v if v is not None else 0.0


def init_set(scope: Scope, items, sd: A.SystemDecl, states: list[C.StateDecl]) -> C.InitSet:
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
                    if name.id not in scope.states:
                        scope.fail(f"'{name.id}' is not a state", name.span, _suggest(name.id, scope.states))
                    i = scope.states[name.id]
                    if pinned[i]:
                        scope.fail(f"the initial value of '{name.id}' is given twice", it.span)
                    # it.value, it.interval: value itself, with the type of its own case
                    if isinstance(it, A.InitPoint):
                        a = b = const(scope, it.value, f"the initial value of '{name.id}'")
                    else:
                        a, b = interval(scope, it.interval, f"the initial value of '{name.id}'")
                    s = states[i]
                    if a < s.lo or b > s.hi:
                        shown = f"{a:g}" if a == b else f"[{a:g}, {b:g}]"
                        scope.fail(f"initial value {shown} of '{name.id}' is outside its bounds"
                                   f" [{s.lo:g}, {s.hi:g}]", value.span)
                    lo[i], hi[i], given[i], pinned[i] = a, b, True, True
                case A.InitConstraint(l, op, r):
                    if op in ("==", "!="):
                        scope.fail("an initial-set constraint must be an inequality (<= or >=)", it.span,
                                   "pin a state with 'init x = value'")
                    el = scalar(scope, l, {}, frozenset({"x"}))
                    er = scalar(scope, r, {}, frozenset({"x"}))
                    diff = C.Binary("-", el, er) if op in ("<=", "<") else C.Binary("-", er, el)
                    lf = linear_form(diff)  # diff <= 0
                    if lf is None:
                        scope.fail("an initial-set constraint must be affine in the states", it.span)
                    coefs, c0 = lf
                    if not coefs:
                        scope.fail("this initial-set constraint does not involve any state", it.span)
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
            scope.attempt(scope.fail, f"no initial value for state '{s.name}'", sd.name.span,
                          f"add e.g. 'init {s.name} = ...' or 'init {s.name} in [lo, hi]'")
            ok = False
    if not ok:
        raise _Abort
    if rows and scope.is_empty(np.array(rows), np.array(rhs), np.array(lo), np.array(hi)):
        span = next((it.span for it in items if isinstance(it, A.InitConstraint)), sd.name.span)
        scope.fail("the initial set is empty: no state satisfies all the init constraints within the bounds", span)
    return C.InitSet(tuple(lo), tuple(hi), tuple(rows), tuple(rhs))
