"""Plain-data descriptions of checked specs, used by reports and JSON output."""

from __future__ import annotations

from .. import core as C


def alternation_depth(prefix: tuple[C.Quantifier, ...]) -> int:
    """How many times the quantifier kind changes along the prefix."""
    return sum(1 for a, b in zip(prefix, prefix[1:]) if a.kind != b.kind)


def prefix_text(prefix: tuple[C.Quantifier, ...]) -> str:
    return " ".join(f"{q.kind} {q.name}." for q in prefix)


def count_nodes(f: C.Formula) -> dict[str, int]:
    """How many atoms and operators the core formula has (a measure of its size)."""
    counts = {"atoms": 0, "temporal": 0, "boolean": 0}

    def go(g):
        match g:
            case C.Atom():
                counts["atoms"] += 1
            case C.Not(a):
                counts["boolean"] += 1
                go(a)
            case C.And(args) | C.Or(args):
                counts["boolean"] += 1
                for a in args:
                    go(a)
            case C.Eventually(_, _, a) | C.Always(_, _, a):
                counts["temporal"] += 1
                go(a)
            case C.Until(_, _, a, b):
                counts["temporal"] += 1
                go(a)
                go(b)

    go(f)
    return counts


def spec_summary(spec: C.Spec) -> dict:
    """A JSON-friendly summary of a checked spec."""
    s = spec.system
    out = {
        "path": spec.path,
        "system": {
            "name": s.name,
            "time": s.time if s.time == "discrete" else f"continuous (step {s.step:g}, {s.method})",
            "states": [{"name": x.name, "bounds": [x.lo, x.hi]} for x in s.states],
            "inputs": [
                {"name": u.name, "domain": u.domain, "bounds": [u.lo, u.hi], **({"values": list(u.values)}
                                                                                 if u.domain == "set" else {})}
                for u in s.inputs
            ],
            "outputs": {o.name: len(o.exprs) for o in s.outputs},
            "init": "point" if s.init.is_point else "set",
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
