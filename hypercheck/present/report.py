"""Terminal reports (the only module that imports rich); each takes an injected console."""

from __future__ import annotations

import contextlib
import time

from rich.console import Console
from rich.markup import escape
from rich.panel import Panel
from rich.table import Table

from .. import core as C
from ..solve.outcome import FalsifyOutcome, MonitorOutcome, SimulationOutcome, SynthOutcome, VerifyOutcome
from ..solve.progress import listening
from ..solve.verdict import Certainty, How, RunStatus, SynthStatus, Verdict
from .summary import alternation_depth, count_nodes, prefix_text


class _Console(Console):
    """rich's console, except that a closed stdout raises :class:`BrokenPipeError` to the caller.

    rich's own handling exits with status 1, which hypercheck's exit codes read as a
    verdict ("violated"); the command line turns the error into the Unix status 141.
    """

    def on_broken_pipe(self) -> None:
        raise BrokenPipeError

    def print(self, *objects, **kwargs) -> None:
        # rich renders a quiet console's output and then drops it; -q skips the rendering
        # (a report of a long trace set costs milliseconds that nobody sees).
        if not self.quiet:
            super().print(*objects, **kwargs)


def make_console(quiet: bool = False, width: int | None = None, file=None, color: bool = True) -> Console:
    """The console reports print to (colour follows the terminal and NO_COLOR; ``color=False``: never)."""
    return _Console(quiet=quiet, highlight=False, soft_wrap=False, width=width, file=file,
                    **({} if color else {"color_system": None}))


INPUT_NOISE = 1e-7  # relative to an input's range: below this a plan's input value is shown as 0


def _fmt(v: float) -> str:
    return f"{v + 0.0:.6g}"  # + 0.0 turns -0.0 into 0.0


def _verdict_text(verdict: str, style: str, message: str) -> str:
    """The verdict in its colour, then the message, the verdict's word not said twice: 'plan found',
    not 'plan: plan found'; 'infeasible: proved ...', not 'infeasible: infeasible: proved ...'."""
    if message.startswith(verdict) and message[len(verdict):len(verdict) + 1] in ("", " ", ":", ","):
        return f"[{style}]{verdict}[/]{escape(message[len(verdict):])}"
    return f"[{style}]{verdict}[/]: {escape(message)}"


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
    time = "discrete" if s.time == "discrete" else f"continuous, step {s.step:g}, {s.method or 'simulator'}"
    rows = [
        ("spec", escape(spec.path)),
        ("system", f"{s.name} ({time})"),
        *([("simulator", f"{s.simulator} (Python, runs only with --allow-python)"
                         + ("" if s.update else "; no equations: synth and verify refuse it"))]
          if s.simulator is not None else []),
        ("states", ", ".join(f"{x.name} in [{_fmt(x.lo)}, {_fmt(x.hi)}]" for x in s.states)),
        ("inputs", ", ".join(_input_text(u) for u in s.inputs if not u.disturbance) or "none"),
        *([("disturbances", ", ".join(_input_text(u) for u in s.inputs if u.disturbance)
            + " (nature picks them: docs/language.md, Section 9)")] if s.disturbances else []),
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
    if u.law is not None:
        return f"{u.name} ~ {u.law[0]}({_fmt(u.law[1])}, {_fmt(u.law[2])})"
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


_NORM_NAMES = {"1": "L1", "2": "L2", "inf": "Linf", "squared": "L2 squared"}


def _objective_text(spec: C.Spec) -> str:
    obj = spec.objective
    parts = []
    sign = -1.0 if obj.sense_was_max else 1.0
    for t in obj.terms:
        what = t.kind.value
        if t.trace is not None:
            what += f"({spec.trace_names[t.trace]}, {_NORM_NAMES[t.norm]})"
        elif t.formula is not None:
            what += "(subformula)"
        c = sign * t.coef
        if parts:
            parts.append(f"{'-' if c < 0 else '+'} {_fmt(abs(c))} * {what}")
        else:
            parts.append(f"{_fmt(c)} * {what}")
    return ("maximize " if obj.sense_was_max else "minimize ") + " ".join(parts)


def monitor_report(outcome, console: Console, verbose: bool = False) -> None:
    """Print the verdict over the trace set, its robustness and the traces behind each quantifier."""
    spec = outcome.spec
    sig = outcome.traces
    verdict = f"[{_VERIFY_STYLE[outcome.verdict]}]{outcome.verdict}[/]"
    rows = [
        ("spec", escape(spec.path)),
        ("formula", prefix_text(spec.prefix) + " ..."),
        ("traces", f"{len(sig.ids)} traces of {sig.values.shape[1]} samples"),
        ("verdict", verdict + " (exact: Boolean semantics over the given traces)"),
        ("robustness", _fmt(outcome.robustness)),
    ]
    console.print(Panel(_kv_table(rows), title="hypercheck monitor", expand=False))
    note = boundary_note(outcome)
    if note:
        console.print(f"[yellow]note:[/] {escape(note)}")
    if outcome.choices:
        t = Table(title="critical path of the quantifiers")
        t.add_column("quantifier")
        t.add_column("trace")
        t.add_column("role")
        for c in outcome.choices:
            t.add_row(f"{c.quantifier.kind.value} {c.quantifier.name}", escape(sig.ids[c.trace]), c.role)
        console.print(t)
    for w in outcome.warnings:
        console.print(f"[yellow]warning:[/] {escape(w)}")
    if verbose:
        console.print(timings_table(outcome.seconds))


def floor_note(outcome: SynthOutcome) -> str | None:
    """A plan whose robustness sits at the floor the planner holds plans to (no margin was asked for)."""
    from ..tolerances import MARGIN

    if (outcome.status is not SynthStatus.PLAN or outcome.robustness is None or outcome.min_robustness
            or not 0 < outcome.robustness <= 10 * MARGIN):
        return None
    return (f"the plan's robustness is {_fmt(outcome.robustness)}, at the floor plans are held to: the formula"
            " holds at every sample, barely, and between samples (the semantics is discrete-time) the path"
            " may touch or cut across a region's edge; --min-robustness R asks for a margin of R")


def boundary_note(outcome: MonitorOutcome) -> str | None:
    """A warning when the verdict does not have a robust margin (robustness 0 or of the other sign)."""
    if outcome.robust:
        return None
    return (f"robustness is {_fmt(outcome.robustness)}: the verdict rests on a boundary case (a predicate holds"
            " with equality), so an arbitrarily small change of the traces can flip it")


def simulate_report(outcome, out_path: str | None, console: Console, verbose: bool = False) -> None:
    """Print what was simulated and where it went (verbose: also the phase timings)."""
    n, T, _ = outcome.traces.values.shape
    console.print(f"simulated {n} trace(s) of {T - 1} steps" + (f"; wrote {escape(out_path)}" if out_path else ""))
    for w in outcome.warnings:
        console.print(f"[yellow]warning:[/] {escape(w)}")
    if verbose and outcome.seconds:
        console.print(timings_table(outcome.seconds))


_VERDICT_STYLE = {SynthStatus.PLAN: "green", SynthStatus.INFEASIBLE: "red", SynthStatus.UNKNOWN: "yellow"}
_HOW = {
    How.WITNESS: "a plan validated on the true dynamics by the monitor",
    How.BOUNDARY: "validated, but with robustness 0 (not robust)",
    How.PROVED: "proved: exact MILP decisions (linear dynamics and affine predicates, or a sound relaxation of"
                " nonlinear dynamics)",
    How.LINEARISATION: "sequential linearisation found no plan: not a proof",
    How.NOT_PROVED: "NOT proved: falsification/linearisation found no counterexample to the plan",
    How.CERTIFIED: "certified by sampling (the chance row): not a proof",
    How.UNKNOWN: "unknown",
}

_SHARED_HOW = ("proved: shared drift (the nominal runs, validated on the true dynamics, keep every predicate's margin"
               " against what the disturbances can move it, each companion taking the plan's disturbance)")


def _run_rows(outcome: SynthOutcome | VerifyOutcome) -> list[tuple[str, str]]:
    """The summary rows a synth and a verify report share: what was run, on what."""
    spec = outcome.spec
    return [
        ("spec", escape(spec.path)),
        ("system", f"{spec.system.name}, " + ("sampled (statistical model checking)"
                                               if getattr(outcome, "probability", None) is not None
                                               else f"{'linearised' if outcome.linearised else 'exact linear'} encoding")),
        *((("linearised by", _linearised_by(outcome)),) if outcome.linearised_by else ()),
        ("prefix", prefix_text(spec.prefix)),
        *((("disturbances", _disturbed(outcome)),) if outcome.disturbed is not None else ()),
        ("horizon", str(spec.horizon)),
    ]


def _disturbed(outcome: SynthOutcome | VerifyOutcome) -> str:
    """Whose disturbances nature picks, what the plan's shown run has, and the scenarios it was re-solved against."""
    d = outcome.disturbed
    assert d is not None  # only asked of outcomes with disturbances
    name = outcome.spec.prefix[0].name
    nominal = ", ".join(f"{n} = {v:g}" for n, v in zip(d.disturbances, d.nominal))
    text = (f"{', '.join(d.disturbances)} of {name}: nature picks them after {name}'s inputs; {name} is shown"
            f" with {nominal}")
    c = getattr(outcome, "chance", None)
    if c is not None:
        text += (f"; planned against {c.scenarios} sampled disturbance sequence(s) (the scenario approach),"
                 f" in {c.rounds} round(s)")
    elif d.shared:
        text += ("; proved by shared drift: each companion takes the plan's disturbance, and every predicate"
                 " keeps the margin the disturbances can use up by the step it is read at")
    elif d.scenarios:
        text += f"; re-solved against {d.scenarios} disturbance sequence(s)"
    return escape(text)


def _chance_row(outcome: SynthOutcome) -> str:
    """A chance plan's certificate: the bound on its violation probability and what it rests on."""
    c = outcome.chance
    assert c is not None  # only asked of chance outcomes
    return (f"violation probability at most {c.epsilon:.4g} with confidence {c.confidence:g} (asked: at least"
            f" {c.chance:g} to hold): {c.violations} violation(s) in {c.samples} fresh samples, exact"
            " Clopper-Pearson bound")


LINEARISED_BY_SHOWN = 3  # the updates and predicates named in the report; the JSON lists them all


def _linearised_by(outcome: SynthOutcome | VerifyOutcome) -> str:
    """``path:line:col what`` of each (the first few) update or predicate that is not affine."""
    parts = outcome.linearised_by
    path = outcome.spec.path
    shown = [escape(f"{path}:{p.span.line}:{p.span.column} {p.what}" if p.span else f"{path} {p.what}")
             for p in parts[:LINEARISED_BY_SHOWN]]
    more = len(parts) - LINEARISED_BY_SHOWN
    return "; ".join(shown) + (f"; and {more} more (--json lists them)" if more > 0 else "")


def _notes_and_rounds(outcome: SynthOutcome | VerifyOutcome, console: Console) -> None:
    """Why the answer is not exact, the warnings, and the CEGIS rounds, below the summary."""
    for r in outcome.reasons:
        console.print(f"[yellow]note:[/] {escape(r)}")
    for w in outcome.warnings:
        console.print(f"[yellow]warning:[/] {escape(w)}")
    if outcome.rounds:
        console.print(_rounds_table(outcome.rounds))


def _robustness_row(outcome: SynthOutcome) -> str:
    """The plan's robustness, labelled for what it is."""
    text = f"{_fmt(outcome.robustness)} (true dynamics, monitor"
    if outcome.disturbed is not None:
        text += ", in the nominal run shown" + (" with the universal traces shown" if len(outcome.spec.prefix) > 1
                                                 else "")
        if outcome.robustness_floor is not None:
            text += f"; at least {_fmt(outcome.robustness_floor)} under every disturbance (proved)"
    elif outcome.robustness_of == "samples":
        text += ", against the universal traces shown only"
        if outcome.robustness_floor is not None:
            text += f"; at least {_fmt(outcome.robustness_floor)} against every one (proved)"
    return text + ")"


def _optimality(outcome: SynthOutcome) -> str:
    """How optimal a plan's objective is known to be."""
    if outcome.status is not SynthStatus.PLAN or outcome.optimal is None:
        return ""
    oa = ""
    if outcome.cuts or outcome.gap is not None:
        rel = outcome.relative_gap
        proved = "" if outcome.gap is None else (
            f"proved gap {outcome.gap:.2g}" + ("" if rel is None else f", {rel:.2g} relative") + "; ")
        oa = f" ({proved}outer approximation of the convex cost: {outcome.cuts} tangent cut(s))"
    if not outcome.optimal:
        return ", not proved optimal" + oa
    # The claim's exact set: plans at or above the floor the MILP held them to (a plan that holds
    # only on a boundary, robustness 0, is not in it and may cost less).
    return f", optimal within the MIP gap among plans of robustness >= {outcome.optimal_floor:.3g}" + oa


def synth_report(outcome: SynthOutcome, console: Console, verbose: bool = False) -> None:
    """Print the synthesis verdict, the MILP size, the solves and the plan's inputs."""
    spec = outcome.spec
    style = _VERDICT_STYLE.get(outcome.status, "white")
    size = outcome.milp_size
    rows = _run_rows(outcome) + [
        ("verdict", _verdict_text(str(outcome.status), style, outcome.message)),
        ("how", _SHARED_HOW if outcome.disturbed is not None and outcome.disturbed.shared
         and outcome.how is How.PROVED else _HOW.get(outcome.how, outcome.how)),
    ]
    if outcome.robustness is not None:
        rows.append(("robustness", _robustness_row(outcome)))
    if outcome.chance is not None:
        rows.append(("chance", _chance_row(outcome)))
    if outcome.objective is not None:
        rows.append(("objective", f"{_fmt(outcome.objective)}"
                                  f" ({'maximised' if spec.objective.sense_was_max else 'minimised'}"
                                  + _optimality(outcome) + ")"
                                  + ("" if outcome.status is SynthStatus.PLAN else ", of the candidate")))
    if size:
        rows.append(("MILP", f"{size['variables']} variables, {size['binaries']} binaries, {size['rows']} rows"
                             + (f", big-M max {_fmt(outcome.big_m[0])}" if outcome.big_m[0] else "")))
    rows.append(("solves", f"{len(outcome.solves)} MILP solve(s)" + ("" if verbose or len(outcome.solves) < 2
                                                                  else " (-v lists them)")
                           + (f", {len(outcome.rounds)} CEGIS round(s)" if outcome.rounds else "")))
    rows.append(("time", f"{outcome.seconds['total']:.3f} s"))
    console.print(Panel(_kv_table(rows), title="hypercheck synth", expand=False))
    note = floor_note(outcome)
    if note:
        console.print(f"[yellow]note:[/] {escape(note)}")
    _notes_and_rounds(outcome, console)
    if verbose:
        t = Table(title="solves")
        for col in ("phase", "status", "binaries", "nodes", "solver value", "true robustness", "accepted",
                    "time (s)"):
            t.add_column(col, no_wrap=col == "phase")
        for r in outcome.solves:
            t.add_row(r.phase, r.status.value, str(r.size.get("binaries", "")), "" if r.nodes is None else str(r.nodes),
                      "" if r.value is None else _fmt(r.value),
                      "" if r.true_robustness is None else _fmt(r.true_robustness),
                      "" if r.accepted is None else ("yes" if r.accepted else "no"), f"{r.seconds:.3f}")
        console.print(t)
    console.print(timings_table(outcome.seconds))
    if outcome.inputs is not None:
        what = ("plan" if outcome.status is SynthStatus.PLAN else "candidate plan, not proved"
                if outcome.how is How.NOT_PROVED else "best candidate, does NOT satisfy the formula")
        console.print(_plan_table(spec, outcome.names[0], outcome.inputs[0], verbose, what))


def _plan_table(spec, name, inputs, verbose: bool, what: str) -> Table:
    """The plan's inputs per step; long plans show their first and last steps unless verbose."""
    names = spec.system.input_names
    N = len(inputs)
    shown = list(range(N)) if verbose or N <= 12 else list(range(5)) + [None] + list(range(N - 5, N))
    notes = ([] if len(what) <= 14 else [what]) + ([] if len(shown) == N else [f"{N - 10} steps elided"
                                                                              " (--verbose shows all)"])
    title = f"inputs of {name} ({what})" if len(what) <= 14 else f"inputs of {name}"
    t = Table(title=title, caption="; ".join(notes) or None, min_width=len(title) + 2)
    t.add_column("t", justify="right")
    for n, u in zip(names, spec.system.inputs):
        t.add_column(f"{n} (nominal)" if u.disturbance else n, justify="right")
    # The solver's values carry its tolerance (1e-9 relative to the model); a value that small
    # against the input's range is noise, shown as 0 (the true rollout used the value itself).
    noise = [INPUT_NOISE * max(1.0, abs(u.hi - u.lo)) for u in spec.system.inputs]
    for k in shown:
        if k is None:
            t.add_row("...", *("..." for _ in names))
        else:
            t.add_row(str(k), *(_fmt(0.0 if abs(v) < e else v) for v, e in zip(inputs[k], noise)))
    return t


def _rounds_table(rounds) -> Table:
    t = Table(title="CEGIS iterations")
    for col in ("level", "round", "candidate robustness", "counterexample robustness", "source", "time (s)", "note"):
        t.add_column(col)
    for it in rounds:
        t.add_row(str(it.level), str(it.round),
                  "" if it.candidate_robustness is None else _fmt(it.candidate_robustness),
                  "" if it.counterexample_robustness is None else _fmt(it.counterexample_robustness),
                  it.source.value, f"{it.seconds:.3f}", it.note)
    return t


_VERIFY_STYLE = {Verdict.HOLDS: "green", Verdict.VIOLATED: "red", Verdict.UNKNOWN: "yellow"}
_CERTAINTY = {
    Certainty.PROVED: "proved: exact MILP decisions throughout (linear dynamics and affine predicates, or a sound"
                      " relaxation of nonlinear dynamics)",
    Certainty.WITNESS: "shown by traces re-simulated on the true dynamics and checked by the monitor",
    Certainty.NOT_PROVED: "NOT proved: falsification or linearisation found no counterexample",
    Certainty.CERTIFIED: "certified by sampling, at a confidence: not a proof",
    Certainty.UNKNOWN: "undecided",
}


def verify_report(outcome: VerifyOutcome, console: Console, verbose: bool = False, wrote: str | None = None) -> None:
    """Print the model-checking verdict, how certain it is, and the witness or counterexample."""
    style = _VERIFY_STYLE.get(outcome.verdict, "white")
    rows = _run_rows(outcome) + [
        ("verdict", _verdict_text(str(outcome.verdict), style, outcome.message)),
        ("certainty", _CERTAINTY.get(outcome.certainty, outcome.certainty)),
        *([("robustness", f"{_fmt(outcome.counterexample_robustness)} (the counterexample's, true dynamics,"
                          " monitor)")] if outcome.counterexample_robustness is not None else []),
        *([("probability", _probability_row(outcome))] if outcome.probability is not None else
          [("solves", f"{len(outcome.solves)} MILP solve(s), {len(outcome.rounds)} CEGIS round(s)")]),
        ("time", f"{outcome.seconds['total']:.3f} s"),
    ]
    size = outcome.milp_size
    if size:
        rows.insert(-2, ("MILP", f"{size['variables']} variables, {size['binaries']} binaries, {size['rows']} rows"
                                 " (the last one solved)"))
    console.print(Panel(_kv_table(rows), title="hypercheck verify", expand=False))
    _notes_and_rounds(outcome, console)
    console.print(timings_table(outcome.seconds))
    if outcome.traces is not None:
        roles = outcome.roles
        hint = "" if wrote else " (write them with --out FILE, draw them with --plot FILE)"
        console.print("traces: " + ", ".join(f"{n} ({r})" for n, r in zip(outcome.names, roles)) + hint)
        if verbose and outcome.inputs is not None:
            for n, u, r in zip(outcome.names, outcome.inputs, roles):
                console.print(_plan_table(outcome.spec, n, u, True, r))


def _probability_row(outcome: VerifyOutcome) -> str:
    """verify --chance: what was sampled, and the interval or the test."""
    p = outcome.probability
    assert p is not None  # only asked of statistical outcomes
    text = (f"{p.holds} of {p.samples} sampled trace tuple(s) satisfy the body (every trace of the prefix drawn"
            f" apart, seed {p.seed})")
    if p.asked is None:
        text += (f"; estimate {p.estimate:.4g}, exact Clopper-Pearson interval [{p.lower:.4g}, {p.upper:.4g}]"
                 f" at confidence {p.confidence:g}")
    else:
        text += (f"; Wald's sequential test of P >= {p.asked + p.indifference:g} against P <= "
                 f"{p.asked - p.indifference:g}, each error at most {1 - p.confidence:.3g}: "
                 + {"at least": "the first accepted", "below": "the second accepted"}.get(p.decision or "", "undecided"))
    if p.out_of_bounds:
        text += f"; {p.out_of_bounds} left the state bounds (counted as failures)"
    return escape(text)


_FALSIFY_CERTAINTY = {
    Certainty.WITNESS: "shown by a counterexample re-simulated on the system and checked by the monitor",
    Certainty.NOT_PROVED: "NOT proved: no counterexample found within the budget; 'hypercheck verify' can prove it",
}
def _falsify_certainty(outcome: FalsifyOutcome) -> str:
    if outcome.certainty is Certainty.NOT_PROVED and outcome.spec.system.simulator is not None and \
            not outcome.spec.system.update:
        # verify refuses a black box: it has no equations to encode
        return "NOT proved: no counterexample found within the budget (a black box cannot be verified)"
    return _FALSIFY_CERTAINTY.get(outcome.certainty, str(outcome.certainty))


_OPTIMIZER_NAMES = {"de": "differential evolution", "dual_annealing": "dual annealing",
                    "random": "uniform random search", "cma": "CMA-ES"}


def falsify_report(outcome: FalsifyOutcome, console: Console, verbose: bool = False, wrote: str | None = None) -> None:
    """Print the falsification's answer, the lowest robustness and simulations, and the counterexample."""
    spec = outcome.spec
    style = _VERIFY_STYLE.get(outcome.verdict, "white")
    low = ("none (no rollout was a trace of the system: see the warning)" if outcome.robustness is None
           else _fmt(outcome.robustness))
    search = (f"{_OPTIMIZER_NAMES.get(outcome.optimizer, outcome.optimizer)}, seed {outcome.seed},"
              f" {outcome.control_points} control point(s) per input, {outcome.interpolation}")
    rows = [("spec", escape(spec.path)), ("system", spec.system.name), ("prefix", prefix_text(spec.prefix)),
            ("horizon", str(spec.horizon)),
            ("verdict", _verdict_text(str(outcome.verdict), style, outcome.message)),
            ("certainty", _falsify_certainty(outcome)),
            ("robustness", f"{low} ({'of the counterexample' if outcome.falsified else 'the lowest reached'})"),
            ("simulations", f"{outcome.simulations} of {outcome.budget}"
                            + (f" ({outcome.simulations_to_falsify} to the counterexample)"
                               if outcome.simulations_to_falsify is not None else "")),
            ("search", search),
            ("time", f"{outcome.seconds['total']:.3f} s")]
    console.print(Panel(_kv_table(rows), title="hypercheck falsify", expand=False))
    for r in outcome.reasons:
        console.print(f"[yellow]note:[/] {escape(r)}")
    for w in outcome.warnings:
        console.print(f"[yellow]warning:[/] {escape(w)}")
    if verbose:
        t = Table(title="lowest robustness by simulations")
        t.add_column("simulations", justify="right")
        t.add_column("robustness", justify="right")
        for n, r in outcome.progress:
            t.add_row(str(n), _fmt(r))
        console.print(t)
        console.print(timings_table(outcome.seconds))
    if outcome.traces is not None:
        hint = "" if wrote else " (write them with --out FILE, draw them with --plot FILE)"
        console.print("traces: " + ", ".join(f"{n} ({r})" for n, r in zip(outcome.names, outcome.roles)) + hint)
        if verbose and outcome.inputs is not None:
            for n, u, r in zip(outcome.names, outcome.inputs, outcome.roles):
                console.print(_plan_table(spec, n, u, True, r))


def report(outcome: SynthOutcome | VerifyOutcome | FalsifyOutcome | MonitorOutcome | SimulationOutcome,
           console: Console,
           verbose: bool = False, wrote: str | None = None) -> None:
    """Print the report of any outcome; ``wrote``: the file its traces were written to (``--out``)."""
    match outcome:
        case SynthOutcome():
            synth_report(outcome, console, verbose)
        case VerifyOutcome():
            verify_report(outcome, console, verbose, wrote)
        case FalsifyOutcome():
            falsify_report(outcome, console, verbose, wrote)
        case MonitorOutcome():
            monitor_report(outcome, console, verbose)
        case SimulationOutcome():
            simulate_report(outcome, wrote, console, verbose)
        case _:
            raise TypeError(f"not an outcome: {type(outcome).__name__}")


_PHASES = ("parse", "check", "encode", "solve", "validate", "falsify", "sample", "monitor", "simulate", "other")


def timings_table(seconds: dict) -> Table:
    """Seconds per phase, with each phase's share of the total (parse and check included)."""
    total = seconds["total"]
    t = Table(title="phase timings")
    t.add_column("phase")
    t.add_column("seconds", justify="right")
    t.add_column("share", justify="right")
    for k in _PHASES:
        if k in seconds and (seconds[k] > 0 or k in ("parse", "check", "encode", "solve")):
            t.add_row(k, f"{seconds[k]:.3f}", f"{100 * seconds[k] / total:.0f}%" if total > 0 else "")
    t.add_row("[bold]total[/]", f"[bold]{total:.3f}[/]", "")
    return t


@contextlib.contextmanager
def live_progress(console: Console, enabled: bool = True):
    """A status line (the latest solve or CEGIS round, its robustness, counts, elapsed) on terminals only."""
    if not (enabled and console.is_terminal) or console.quiet:
        yield
        return
    t0 = time.perf_counter()
    state = {"solves": 0, "rounds": 0, "last": "solving", "running": "MILP"}
    with console.status("solving ...") as status:
        def show(event):
            # Each event's robustness is of the formula its own solve was for (a counterexample
            # search maximises the negated body's), so it is shown per event, not as a running best.
            state["solves"] += event.kind == "solve"
            state["rounds"] += event.kind == "round"
            if event.kind == "start":
                state["running"] = event.phase
                return
            if event.kind == "falsify":
                low = "no trace of the system yet" if event.best is None else f"lowest robustness {_fmt(event.best)}"
                status.update(f"falsifying ({event.phase}): {low} after {event.simulations}/{event.budget}"
                              f" simulations ({time.perf_counter() - t0:.1f} s)")
                return
            if event.kind == "milp":
                line = f"{state['last']}; running {state['running']}: {milp_progress(event)}"
            else:
                rob = "" if event.best is None else f": true robustness {_fmt(event.best)}"
                state["last"] = line = f"{event.phase}{rob}"
            rounds = f", {state['rounds']} CEGIS round(s)" if state["rounds"] else ""
            status.update(f"{line} ({state['solves']} solve(s){rounds}, {time.perf_counter() - t0:.1f} s)")

        with listening(show):
            yield


def milp_progress(event) -> str:
    """A running MILP's state in words: its incumbent, bound and gap (the objective is minimised)."""
    parts = ["no solution yet" if event.incumbent is None else f"incumbent {_fmt(event.incumbent)}"]
    if event.bound is not None:
        parts.append(f"bound {_fmt(event.bound)}")
    if event.gap is not None:
        parts.append(f"gap {100 * event.gap:.2g}%")
    if event.nodes is not None:
        parts.append(f"{event.nodes} nodes")
    return ", ".join(parts)


@contextlib.contextmanager
def live_regression(console: Console, n: int, enabled: bool = True):
    """A status line counting finished specs; yields the per-result callback."""
    if not (enabled and console.is_terminal) or console.quiet:
        yield None
        return
    done = {"n": 0, "bad": 0}
    with console.status(f"0/{n} specs") as status:
        def tick(r):
            done["n"] += 1
            done["bad"] += not r.passed
            status.update(f"{done['n']}/{n} specs, {done['bad']} not passing (last: {r.path})")

        yield tick


_STATUS_STYLE = {RunStatus.PASS: "green", RunStatus.FAIL: "bold red", RunStatus.ERROR: "bold red",
                 RunStatus.SKIPPED: "dim"}


def regression_report(results, console: Console, quiet: bool = False, wall: float | None = None) -> None:
    """One row per spec (verdict, expected, time, status) and a summary line."""
    t = Table(title="hypercheck test")
    shown = [r for r in results if not (quiet and r.passed)]
    cells = [(r.command or "", r.got or "", r.expected or "", f"{r.seconds:.2f} s", str(r.status)) for r in shown]
    longest = max((len(r.path) for r in shown), default=4)
    # Only the spec column gives way on a narrow console (or a pipe, which rich treats as 80
    # columns): every other column is as wide as its longest word, so 'pass' never reads 'pas'.
    cols = (("cmd", "left"), ("got", "left"), ("expected", "left"), ("time", "right"), ("status", "left"))
    widths = [max([len(col)] + [len(c[k]) for c in cells]) for k, (col, _) in enumerate(cols)]
    room = console.width - sum(widths) - 3 * (len(cols) + 1) - 1  # each column has a border and padding
    # A long path folds onto a second line rather than being cut: the spec column is what a reader
    # looks for (a pipe is 80 columns to rich).
    t.add_column("spec", overflow="fold", max_width=max(room, 12), min_width=min(longest, 12))
    for (col, just), width in zip(cols, widths):
        t.add_column(col, justify=just, no_wrap=True, min_width=width)
    for r, c in zip(shown, cells):
        st = _STATUS_STYLE.get(r.status, "white")
        t.add_row(escape(r.path), *(escape(x) for x in c[:4]), f"[{st}]{c[4]}[/]")
    if t.rows:
        console.print(t)
    for r in results:
        if r.status is RunStatus.ERROR or (r.status is RunStatus.FAIL and r.message):
            console.print(f"[bold red]{r.status}[/] {escape(r.path)}: {escape(r.message)}", markup=True,
                          highlight=False)
        elif r.status is RunStatus.SKIPPED and r.message and not quiet:
            console.print(f"[dim]{r.status}[/] {escape(r.path)}: {escape(r.message)}", markup=True, highlight=False)
    n = {k: sum(r.status is k for r in results) for k in RunStatus}
    ok = n[RunStatus.FAIL] == 0 and n[RunStatus.ERROR] == 0
    verdict = "[green]all as expected[/]" if ok else "[bold red]MISMATCH[/]"
    console.print(f"{verdict}: {n[RunStatus.PASS]} passed, {n[RunStatus.FAIL]} failed, {n[RunStatus.ERROR]} errors,"
                  f" {n[RunStatus.SKIPPED]} skipped"
                  f" ({sum(r.seconds for r in results):.1f} s of spec time"
                  + (f", {wall:.1f} s wall)" if wall is not None else ")"))
