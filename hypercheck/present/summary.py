"""Plain-data descriptions of checked specs, used by reports and JSON output."""

from __future__ import annotations

import math

from .. import core as C
from ..core.walk import fold


def alternation_depth(prefix: tuple[C.Quantifier, ...]) -> int:
    """How many times the quantifier kind changes along the prefix."""
    return sum(1 for a, b in zip(prefix, prefix[1:]) if a.kind != b.kind)


def prefix_text(prefix: tuple[C.Quantifier, ...]) -> str:
    return " ".join(f"{q.kind.value} {q.name}." for q in prefix)


def formula_text(f: C.Formula) -> str:
    """A core formula as text: its atoms as written in the spec (definitions already applied),
    every operand that is not a single atom in parentheses."""

    def operand(g: C.Formula, atoms_bare: bool) -> str:
        text = formula_text(g)
        bare = isinstance(g, C.BoolConst) or (atoms_bare and isinstance(g, C.Atom))
        return text if bare else f"({text})"

    match f:
        case C.BoolConst(value):
            return "true" if value else "false"
        case C.Atom(label=label):
            return label or "<atom>"
        case C.Not(arg):
            return f"!{operand(arg, False)}"
        case C.And(args):
            return " & ".join(operand(g, True) for g in args) if args else "true"
        case C.Or(args):
            return " | ".join(operand(g, True) for g in args) if args else "false"
        case C.Eventually(lo, hi, arg):
            return f"F[{lo}, {hi}] {operand(arg, False)}"
        case C.Always(lo, hi, arg):
            return f"G[{lo}, {hi}] {operand(arg, False)}"
        case C.Until(lo, hi, left, right):
            return f"{operand(left, False)} U[{lo}, {hi}] {operand(right, False)}"
    raise TypeError(f"not a core formula: {f!r}")


def count_nodes(f: C.Formula) -> dict[str, int]:
    """How many atoms and operators the core formula has (a measure of its size)."""

    def per_kind(node: C.Formula, kids: tuple[dict, ...]) -> dict:
        # Summed per parent: a subformula shared by two parents counts twice, as a tree walk would.
        total = {k: sum(d[k] for d in kids) for k in ("atoms", "temporal", "boolean")}
        match node:
            case C.Atom():
                total["atoms"] += 1
            case C.Not() | C.And() | C.Or():
                total["boolean"] += 1
            case C.Eventually() | C.Always() | C.Until():
                total["temporal"] += 1
        return total

    return fold(f, per_kind)


def spec_summary(spec: C.Spec) -> dict:
    """A JSON-friendly summary of a checked spec."""
    s = spec.system
    out = {
        "path": spec.path,
        "system": {
            "name": s.name,
            "time": s.time if s.time == "discrete" else f"continuous (step {s.step:g}, {s.method or 'simulator'})",
            "states": [{"name": x.name, "bounds": [x.lo, x.hi]} for x in s.states],
            "inputs": [
                {"name": u.name, "domain": u.domain,
                 "bounds": [u.lo, u.hi] if math.isfinite(u.lo) and math.isfinite(u.hi) else None,
                 "disturbance": u.disturbance, **({"values": list(u.values)} if u.domain == "set" else {}),
                 **({"law": {"name": u.law[0], "args": [u.law[1], u.law[2]]}} if u.law is not None else {})}
                for u in s.inputs
            ],
            "outputs": {o.name: len(o.exprs) for o in s.outputs},
            "init": "point" if s.init.is_point else "set",
            **({"simulator": s.simulator, "equations": bool(s.update)} if s.simulator is not None else {}),
        },
        "horizon": spec.horizon,
        "tolerance": spec.tolerance,
        "regions": [r.name for r in spec.regions],
        "expect": spec.expect,
    }
    if spec.body is not None:
        out["formula"] = {
            "prefix": prefix_text(spec.prefix),
            "quantifiers": len(spec.prefix),
            "alternations": alternation_depth(spec.prefix),
            "depth": C.depth(spec.body),
            **count_nodes(spec.body),
        }
    if spec.objective is not None:
        out["objective"] = [
            {"coef": t.coef, "term": t.kind.value, "norm": t.norm,
             **({"trace": spec.trace_names[t.trace]} if t.trace is not None else {})}
            for t in spec.objective.terms
        ]
    return out
