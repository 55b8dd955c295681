"""Terminal reports (the only module that imports rich); each takes an injected console."""

from __future__ import annotations

from rich.console import Console
from rich.panel import Panel
from rich.table import Table

from . import core as C
from .summary import alternation_depth, count_nodes, prefix_text


def _fmt(v: float) -> str:
    return f"{v:.6g}"


def _kv_table(rows: list[tuple[str, str]]) -> Table:
    t = Table.grid(padding=(0, 2))
    t.add_column(style="bold")
    t.add_column()
    for k, v in rows:
        t.add_row(k, v)
    return t


def check_report(spec: C.Spec, console: Console) -> None:
    """Print what the spec declares: system, formula shape, horizon, objective."""
    s = spec.system
    time = "discrete" if s.time == "discrete" else f"continuous, step {s.step:g}, {s.method}"
    rows = [
        ("spec", spec.path),
        ("system", f"{s.name} ({time})"),
        ("states", ", ".join(f"{x.name} in [{_fmt(x.lo)}, {_fmt(x.hi)}]" for x in s.states)),
        ("inputs", ", ".join(_input_text(u) for u in s.inputs) or "none"),
        ("init", _init_text(spec)),
    ]
    if s.outputs:
        rows.append(("outputs", ", ".join(f"{o.name} ({len(o.exprs)}-d)" for o in s.outputs)))
    if spec.regions:
        rows.append(("regions", ", ".join(r.name for r in spec.regions)))
    rows.append(("horizon", f"{spec.horizon} steps (x[0..{spec.horizon}])"))
    if spec.tolerance is not None:
        rows.append(("tolerance", _fmt(spec.tolerance)))
    if spec.body is not None:
        n = count_nodes(spec.body)
        rows += [
            ("prefix", f"{prefix_text(spec.prefix)}  ({len(spec.prefix)} quantifier(s),"
                       f" {alternation_depth(spec.prefix)} alternation(s))"),
            ("formula depth", f"{C.depth(spec.body)} steps"),
            ("formula size", f"{n['atoms']} atoms, {n['temporal']} temporal and {n['boolean']} Boolean operators"),
        ]
    else:
        rows.append(("formula", "none"))
    if spec.objective is not None:
        rows.append(("objective", _objective_text(spec)))
    if spec.expect is not None:
        rows.append(("expect", spec.expect))
    console.print(Panel(_kv_table(rows), title="hypercheck check: ok", expand=False))


def _input_text(u: C.InputDecl) -> str:
    if u.domain == "set":
        return f"{u.name} in {{{', '.join(_fmt(v) for v in u.values)}}}"
    kind = "int " if u.domain == "int" else ""
    return f"{u.name} in {kind}[{_fmt(u.lo)}, {_fmt(u.hi)}]"


def _init_text(spec: C.Spec) -> str:
    init = spec.system.init
    parts = []
    for name, lo, hi in zip(spec.system.state_names, init.lo, init.hi):
        parts.append(f"{name} = {_fmt(lo)}" if lo == hi else f"{name} in [{_fmt(lo)}, {_fmt(hi)}]")
    if init.A:
        parts.append(f"{len(init.A)} linear constraint(s)")
    return ", ".join(parts)


def _objective_text(spec: C.Spec) -> str:
    obj = spec.objective
    parts = []
    sign = -1.0 if obj.sense_was_max else 1.0
    for t in obj.terms:
        what = t.kind.value
        if t.trace is not None:
            what += f"({spec.trace_names[t.trace]}, {'L1' if t.norm == '1' else 'Linf'})"
        elif t.formula is not None:
            what += "(subformula)"
        c = sign * t.coef
        if parts:
            parts.append(f"{'-' if c < 0 else '+'} {_fmt(abs(c))} * {what}")
        else:
            parts.append(f"{_fmt(c)} * {what}")
    return ("maximize " if obj.sense_was_max else "minimize ") + " ".join(parts)


def monitor_report(outcome, console: Console) -> None:
    """Print the verdict over the trace set, its robustness and the traces behind each quantifier."""
    spec = outcome.spec
    sig = outcome.traces
    verdict = "[green]holds[/]" if outcome.satisfied else "[red]violated[/]"
    rows = [
        ("spec", spec.path),
        ("formula", prefix_text(spec.prefix) + " ..."),
        ("traces", f"{len(sig.ids)} traces of {sig.values.shape[1]} samples"),
        ("verdict", verdict + " (exact: Boolean semantics over the given traces)"),
        ("robustness", _fmt(outcome.robustness)),
    ]
    console.print(Panel(_kv_table(rows), title="hypercheck monitor", expand=False))
    note = boundary_note(outcome)
    if note:
        console.print(f"[yellow]note:[/] {note}")
    if outcome.choices:
        t = Table(title="critical path of the quantifiers")
        t.add_column("quantifier")
        t.add_column("trace")
        t.add_column("role")
        for c in outcome.choices:
            t.add_row(f"{c.quantifier.kind} {c.quantifier.name}", sig.ids[c.trace], c.role)
        console.print(t)
    for w in outcome.warnings:
        console.print(f"[yellow]warning:[/] {w}")


def boundary_note(outcome) -> str | None:
    """A warning when the verdict does not have a robust margin (robustness 0 or of the other sign)."""
    r = outcome.robustness
    if r == 0 or (r > 0) != outcome.satisfied:
        return (f"robustness is {_fmt(r)}: the verdict rests on a boundary case (a predicate holds with"
                " equality), so an arbitrarily small change of the traces can flip it")
    return None


def simulate_report(outcome, out_path: str | None, console: Console) -> None:
    """Print what was simulated and where it went."""
    n, T, _ = outcome.traces.values.shape
    console.print(f"simulated {n} trace(s) of {T - 1} steps" + (f"; wrote {out_path}" if out_path else ""))
    for w in outcome.warnings:
        console.print(f"[yellow]warning:[/] {w}")
