"""Gives back the core of regions: boxes, polytopes and unions, looked up by name, and as formula atoms.

A polytope's emptiness is asked of the scope's emptiness test, so the language
layer needs no LP backend of its own.
"""

from __future__ import annotations

import math

import numpy as np

from ... import core as C
from .. import syntax as A
from .expressions import const, interval
from .scope import RegionVal, Scope, Value, _Abort, _describe, _suggest


def region(scope: Scope, r: A.Region, name: str, env: dict[str, Value] | None = None) -> C.Region:
    match r:
        case A.Box(out, ivs):
            bounds = [interval(scope, iv, f"region {name}", env) for iv in ivs]
            region = C.Region(name, len(ivs), "box", out.id if out else None,
                              tuple(b[0] for b in bounds), tuple(b[1] for b in bounds))
        case A.Polytope(out, rows):
            dims = {len(row.coefs) for row in rows}
            if len(dims) > 1:
                scope.fail(f"the rows of polytope {name} have different lengths ({sorted(dims)})", r.span)
            A_rows, b = [], []
            for row in rows:
                coefs = [const(scope, c, "a polytope coefficient", env) for c in row.coefs]
                bound = const(scope, row.bound, "a polytope bound", env)
                unit = _unit_row(coefs, bound)
                if unit is None:
                    scope.fail("a polytope row needs a non-zero coefficient", row.span)
                if not math.isfinite(unit[1]):
                    scope.fail(f"a row of polytope {name} has a bound too large for its coefficients: "
                               f"{bound:g} over a coefficient norm of at most {max(map(abs, coefs)):g}", row.span,
                               "scale the row: divide its coefficients and its bound by the same number")
                A_rows.append(unit[0])
                b.append(unit[1])
            region = C.Region(name, dims.pop(), "polytope", out.id if out else None, A=tuple(A_rows), b=tuple(b))
            k = region.dim
            if scope.is_empty(np.array(A_rows), np.array(b), np.full(k, -np.inf), np.full(k, np.inf)):
                scope.fail(f"polytope {name} is empty: no point satisfies all its rows", r.span)
        case A.Union_(names):
            members = []
            for m in names:
                members.append(region_by_name(scope, m, env or {}))
            dims = {m.dim for m in members}
            if len(dims) > 1:
                scope.fail(f"union {name} mixes regions of different dimensions ({sorted(dims)})", r.span)
            region = C.Region(name, dims.pop(), "union", members=tuple(members))
        case _:
            raise TypeError(r)
    if region.output is not None:
        oname = region.output  # not out: out is the A.Name of the cases above
        if oname not in scope.outputs and oname not in scope.states:
            assert not isinstance(r, A.Union_) and r.output is not None  # only a box or a polytope names an output
            scope.fail(f"unknown output '{oname}'", r.output.span,
                       _suggest(oname, list(scope.outputs) + list(scope.states)))
        odim = len(scope.outputs[oname]) if oname in scope.outputs else 1
        if odim != region.dim:
            scope.fail(f"region {name} has {region.dim} dimension(s) but output '{oname}' has {odim}", r.span)
    return region


def _unit_row(coefs: list[float], bound: float) -> tuple[tuple[float, ...], float] | None:
    """The row ``coefs . y <= bound`` divided by the Euclidean norm of ``coefs``; None if they are all zero.

    Unit rows make the margin a Euclidean distance, comparable with a box's.
    The coefficients are first scaled by a power of two (exact) so that the
    largest is in [0.5, 1): squaring 1e300 would overflow to inf and turn the
    row into zeros.  The bound can still overflow when the coefficients are
    tiny; it comes back infinite then, for the caller to refuse.
    """
    big = max(abs(c) for c in coefs)
    if big == 0.0:
        return None
    _, e = math.frexp(big)
    scaled = [math.ldexp(c, -e) for c in coefs]
    norm = math.hypot(*scaled)
    try:
        b = math.ldexp(bound / norm, -e)
    except OverflowError:
        b = math.copysign(math.inf, bound)
    return tuple(c / norm for c in scaled), b


def region_by_name(scope: Scope, n: A.Name, env: dict[str, Value]) -> C.Region:
    if n.id in scope.failed and n.id not in env:
        raise _Abort  # its own error is already reported; do not add "unknown region"
    if n.id in env:
        v = env[n.id]
        if isinstance(v, RegionVal):
            return v.region
        scope.fail(f"'{n.id}' is {_describe(v)}, not a region", n.span)
    if n.id in scope.regions:
        return scope.regions[n.id]
    scope.fail(f"unknown region '{n.id}'", n.span, _suggest(n.id, list(scope.regions) + list(env)))


def region_atom(vec: tuple[C.Expr, ...], region: C.Region, subj: str) -> C.Formula:
    label = f"{subj} in {region.name}"
    match region.kind:
        case "box":
            rows = []
            for y, lo, hi in zip(vec, region.lo, region.hi):
                rows += [C.Binary("-", y, C.Const(lo)), C.Binary("-", C.Const(hi), y)]
            return C.Atom(C.AtomKind.REGION, tuple(rows), False, label, region=region.name)
        case "polytope":
            rows = []
            for a, b in zip(region.A, region.b):
                ay: C.Expr | None = None
                for c, y in zip(a, vec):
                    if c == 0.0:
                        continue
                    term = C.Binary("*", C.Const(c), y)
                    ay = term if ay is None else C.Binary("+", ay, term)
                assert ay is not None  # a polytope's row has a non-zero coefficient (_unit_row)
                rows.append(C.Binary("-", C.Const(b), ay))
            return C.Atom(C.AtomKind.REGION, tuple(rows), False, label, region=region.name)
        case "union":
            return C.Or(tuple(region_atom(vec, m, subj) for m in region.members))
    raise TypeError(region.kind)
