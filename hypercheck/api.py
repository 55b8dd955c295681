"""The Python API: load a spec, then synth, verify, monitor or simulate; render what comes back.

    import hypercheck
    spec = hypercheck.load("specs/stlpy/reach_avoid.hstl")
    out = hypercheck.synth(spec)
    out.status, out.robustness, out.inputs      # "plan", 0.5, array (1, N, nu)
    print(hypercheck.report(out))               # the terminal report, as text
    hypercheck.plot(out, "plan.png"); hypercheck.to_dict(out)

The command line is a thin layer over these functions (docs/api.md).  Outcomes are
plain frozen dataclasses; nothing here prints.  Every error is a
:class:`hypercheck.errors.HypercheckError` carrying a span; render it with
``err.render(path, source)``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import io
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import core as C
from . import options as O
from .errors import HypercheckError, InputDataError, Span, SpecError, UnsupportedSpec, UsageError
from .lang.check import check
from .lang.parse import parse
from .solve.outcome import FalsifyOutcome, MonitorOutcome, SimulationOutcome, SynthOutcome, VerifyOutcome
from .lang.limits import MAX_SPEC_BYTES
from .traceio import DataFileError, SignalSet, UnreadableFile, read_bounded

if TYPE_CHECKING:
    from .solve.limits import Limits

# The monitor, the simulator and the solver side are imported by the functions that use them:
# loading and checking a spec (`hypercheck check`) needs none of them.

__all__ = [
    "load", "loads", "read_spec_text", "synth", "verify", "falsify", "monitor", "simulate", "initial_states",
    "to_dict", "report", "plot",
    "SynthOutcome", "VerifyOutcome", "FalsifyOutcome", "MonitorOutcome", "SimulationOutcome",
    "SpecFileError", "UnsupportedSpec", "InputDataError",
]

Outcome = SynthOutcome | VerifyOutcome | FalsifyOutcome | MonitorOutcome | SimulationOutcome


class SpecFileError(HypercheckError):
    """The spec file itself cannot be read.

    ``text``: what was read, shown with undecodable bytes replaced, when the error has a
    place in it (a byte that is not UTF-8): its line is quoted under the message.
    """

    text: str | None = None

    def render(self, path: str = "<spec>", source: str | None = None) -> str:
        return super().render(path, source if source is not None else self.text)


# Parsing, checking, printing, encoding and monitoring recurse over the formula;
# a formula as deep as the language allows (lang/limits.py: 1,000 levels of syntax,
# 4,000 with definitions expanded) needs more than Python's default.
_RECURSION_LIMIT = 20_000


@contextlib.contextmanager
def deep_stack(what: str):
    """Run with room for the deepest formula the checker lets through; a stack overflow is bad input, not a crash.

    The API's functions run in it; the command line runs a whole command in it
    (its reports print the formula, recursively too).
    """
    old = sys.getrecursionlimit()
    sys.setrecursionlimit(max(old, _RECURSION_LIMIT))
    try:
        yield
    except RecursionError:
        raise SpecError(f"the spec nests expressions too deeply to be {what}", None,
                        "split long sums or deep nestings into parameters or definitions") from None
    finally:
        sys.setrecursionlimit(old)


def loads(text: str, path: str = "<spec>", *, allow_python: bool = False, folder: str | Path | None = None,
          isolate: bool = False) -> C.Spec:
    """The checked core spec of ``text``.

    ``allow_python=True`` imports the Python simulator that a black-box system names
    (``system car from "module:attribute"``), searching ``folder`` first (for :func:`load`,
    the spec's own folder), then ``sys.path``; importing a module runs its code. Without it
    nothing the spec names is imported, and simulating such a system raises a
    :class:`~hypercheck.errors.SimulatorError` that says how to allow it. ``isolate=True``
    (with ``allow_python``) imports and runs it in a worker process of its own instead: a
    crash, an exit or a hang there is a failed simulation, not the end of this process.
    """
    if isolate and not allow_python:
        raise UsageError("isolate=True runs the spec's Python simulator in a worker process; running it at all"
                         " needs allow_python=True too")
    text = text.removeprefix("\ufeff")  # a byte-order mark is not part of the spec
    with deep_stack("processed"), _no_cycle_collection():
        t0 = time.perf_counter()
        tree = parse(text, path)
        t1 = time.perf_counter()
        spec = check(tree, path, is_empty=_is_empty)
        spec = dataclasses.replace(spec, front_seconds={"parse": t1 - t0, "check": time.perf_counter() - t1})
    if allow_python and spec.system.simulator is not None:
        from .semantics import blackbox  # the one module that imports code a spec names

        spec = dataclasses.replace(spec, system=blackbox.bind(spec.system, folder, isolate=isolate))
    return spec


@contextlib.contextmanager
def _no_cycle_collection():
    """Pause the cyclic garbage collector: parsing allocates an object per token and node, none of them in
    cycles, and the collector's repeated passes over them made a 1 MiB spec's parse grow faster than its size."""
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def _is_empty(A: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    # The solver is imported only when a spec has a polytope or an initial-set constraint to test.
    from .solve import backends

    return backends.get().is_empty(A, b, lo, hi)


def read_spec_text(path: str | Path) -> str:
    """The text of a spec file; raises :class:`SpecFileError` if it cannot be read.

    A path that is not a regular file (a FIFO, a device such as /dev/zero) or a file
    over ``lang.limits.MAX_SPEC_BYTES`` (1 MiB) is refused without reading it.
    """
    try:
        data = read_bounded(path, MAX_SPEC_BYTES)
    except UnreadableFile as e:
        raise SpecFileError(f"cannot read spec file: {e.reason}") from None
    except OSError as e:
        raise SpecFileError(f"cannot read spec file: {e.strerror or e}") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as e:  # located at the first bad byte, as a data file's is
        shown = data.decode("utf-8", "replace")  # lines counted as below: by "\n" alone
        line = data.count(b"\n", 0, e.start) + 1
        start = data.rfind(b"\n", 0, e.start) + 1
        column = len(data[start:e.start].decode("utf-8", "replace")) + 1
        err = SpecFileError(f"cannot read spec file: it is not UTF-8 text (byte 0x{data[e.start]:02x}: {e.reason})",
                            Span(line, column, line, column + 1), "save it as UTF-8: specs are UTF-8 text")
        err.text = shown
        raise err from None
    return text.replace("\r\n", "\n").replace("\r", "\n")  # as text mode reads it


def load(path: str | Path, *, allow_python: bool = False, isolate: bool = False) -> C.Spec:
    """The checked core spec in the file at ``path``.

    ``allow_python=True`` imports the Python simulator a black-box system names, the spec's
    folder searched before ``sys.path``; ``isolate=True`` runs it in a worker process of its
    own (see :func:`loads`).
    """
    return loads(read_spec_text(path), str(path), allow_python=allow_python, isolate=isolate,
                 folder=Path(path).resolve().parent if allow_python else None)


def _data_error(sig: SignalSet, message: str) -> InputDataError:
    """An error about a data file, located at the file when it is known."""
    if sig.source:
        return DataFileError(sig.source, message)
    return InputDataError(message)


def _limits(spec: C.Spec, time_limit, mip_gap, iterations, max_iterations, solver=None, witness=None,
            min_robustness=None, confirm=None, solve_time_limit=None, node_limit=None, max_size=None) -> Limits:
    from .solve.limits import Limits

    if confirm is True:
        confirm = "scip"
    elif confirm is False:
        confirm = "off"
    return Limits.of(spec.options, time_limit=time_limit, mip_gap=mip_gap, lin_iterations=iterations,
                     max_iterations=max_iterations, solver=solver, witness=witness, min_robustness=min_robustness,
                     confirm=confirm, solve_time_limit=solve_time_limit, node_limit=node_limit, max_size=max_size)


# ---------------------------------------------------------------------------- the commands


def synth(spec: C.Spec, *, time_limit: float | None = None, mip_gap: float | None = None,
          iterations: int | None = None, max_iterations: int | None = None, solver: str | None = None,
          non_vacuous: bool | None = None, min_robustness: float | None = None,
          confirm: bool | str | None = None, solve_time_limit: float | None = None,
          node_limit: int | None = None, max_size: int | None = None, chance: float | None = None,
          confidence: float = 0.999) -> SynthOutcome:
    """A control plan for an exists-prefixed formula (Algorithm 2 of the seed paper).

    With disturbances the plan holds for every disturbance sequence in their bounds (robust);
    ``chance=p`` asks instead for a plan that holds with probability at least ``p`` over the
    plan's random disturbances, certified by sampling at ``confidence`` (``docs/language.md``).

    The keyword arguments override the spec's options (``time_limit``: seconds for the whole
    run, after which the answer is ``unknown`` with the best candidate reached;
    ``solve_time_limit``: seconds per MILP solve; ``node_limit``: branch-and-bound nodes per
    MILP solve, a limit that gives the same answer under any load;
    ``iterations`` of a linearisation, ``max_iterations`` of a CEGIS loop, ``solver``: "highs"
    or "scipy"); ``non_vacuous=True`` asks for a plan in which the premise of every top-level
    implication over the first block's traces holds at least once (option ``witness = nonvacuous``);
    ``min_robustness`` is the least robustness the plan must have (option ``min_robustness``);
    ``confirm=True`` has SCIP confirm every infeasibility that becomes a proof (option ``confirm``);
    ``max_size``: the variables plus rows the MILP may have, estimated before it is built
    (option ``max_size``; a larger spec is refused with a :class:`SpecError` at its horizon).
    """
    from .solve import engine

    witness = None if non_vacuous is None else ("nonvacuous" if non_vacuous else "any")
    with deep_stack("solved"):
        return engine.synthesise(spec, _limits(spec, time_limit, mip_gap, iterations, max_iterations, solver,
                                               witness, min_robustness, confirm, solve_time_limit, node_limit,
                                               max_size), chance=chance, confidence=confidence)


def verify(spec: C.Spec, *, time_limit: float | None = None, mip_gap: float | None = None,
           iterations: int | None = None, max_iterations: int | None = None,
           solver: str | None = None, confirm: bool | str | None = None,
           solve_time_limit: float | None = None, node_limit: int | None = None,
           max_size: int | None = None, chance: bool = False, confidence: float = 0.99,
           prob_at_least: float | None = None, indifference: float = 0.01, samples: int | None = None,
           width: float = 0.01) -> VerifyOutcome:
    """Model checking: does every behaviour of the system satisfy the formula (any prefix)?

    ``chance=True``: statistical model checking instead (a forall-prefixed formula over a system
    whose inputs are all random disturbances): the probability that the body holds of
    independently sampled traces, estimated from ``samples`` samples (default: enough for a
    half-width ``width`` at ``confidence``) with its exact Clopper-Pearson interval, or, with
    ``prob_at_least=p``, decided by Wald's sequential test of ``P >= p + indifference`` against
    ``P <= p - indifference`` with both errors at most ``1 - confidence`` (``docs/language.md``).

    The keyword arguments override the spec's options, as for :func:`synth` (``time_limit``
    is the whole run's budget, ``solve_time_limit`` that of one MILP solve, ``node_limit`` its
    branch-and-bound nodes, ``max_size`` the MILP's estimated size).
    ``confirm=True`` has SCIP confirm every infeasibility that becomes a proof (option ``confirm``).
    """
    from .solve import engine

    if chance:
        return engine.statistical_check(spec, _limits(spec, time_limit, None, None, None, None),
                                        confidence=confidence, prob_at_least=prob_at_least,
                                        indifference=indifference, samples=samples, width=width)
    with deep_stack("solved"):
        return engine.model_check(spec, _limits(spec, time_limit, mip_gap, iterations, max_iterations, solver,
                                                confirm=confirm, solve_time_limit=solve_time_limit,
                                                node_limit=node_limit, max_size=max_size))


def falsify(spec: C.Spec, *, budget: int = O.FALSIFY_BUDGET, time_limit: float | None = None, seed: int | None = None,
            optimizer: str = O.FALSIFY_OPTIMIZER, control_points: int = O.FALSIFY_CONTROL_POINTS,
            interpolation: str = O.FALSIFY_INTERPOLATION, jobs: int = 1) -> FalsifyOutcome:
    """Search for traces that violate a forall-prefixed formula, within ``budget`` simulations (docs/falsify.md).

    A simulation is one trace rolled out over the horizon (a candidate of a prefix of m
    universal traces costs m); the budget includes re-simulating the counterexample and is
    never exceeded. ``optimizer``: "de" (differential evolution), "dual_annealing", "random" or
    "cma" (CMA-ES, ``pip install 'hypercheck[cma]'``); each input is ``control_points`` values
    over the horizon, held ("constant") or interpolated ("linear"). ``seed`` (default: option
    ``seed``) makes the search reproducible; ``time_limit`` ends it after that many seconds;
    ``jobs`` > 1 evaluates each population in that many processes. The verdict is ``violated``
    (a counterexample re-simulated and re-checked by the monitor) or ``unknown``, never ``holds``.
    """
    from .solve import engine
    from .solve.limits import Limits

    limits = Limits.of(spec.options, time_limit=time_limit, seed=seed)
    with deep_stack("falsified"):
        return engine.falsification(spec, limits, budget=budget, optimizer=optimizer, control_points=control_points,
                                    interpolation=interpolation, jobs=jobs)


def monitor(spec: C.Spec, traces: SignalSet | np.ndarray, *, evaluate=None, signal: bool = False,
            signal_of: bool | str = False) -> MonitorOutcome:
    """Evaluate the spec's formula over ``traces`` (each quantifier ranges over all of them).

    ``traces`` is a :class:`SignalSet` (as read from CSV or .npz) or an array of states of shape
    (traces, samples, states), whose traces are then named 0, 1, ...

    ``evaluate`` replaces :func:`~hypercheck.semantics.monitor.evaluate_trace_set` (same
    arguments, same result), e.g. by one that runs on a Dask cluster
    (``hypercheck.cli.distributed.trace_set_evaluator``).

    ``signal=True`` also gives the robustness signal (``outcome.signal``): the quantified
    formula's robustness and truth at every ``t = 0 .. T-1-depth`` (docs/language.md §9);
    ``signal_of=True`` (or ``"all"``) adds that of each top-level conjunct of the body, under the
    same quantifiers, and ``signal_of="NAME"`` that of the conjuncts that call the definition
    NAME (or are written NAME). Its value at 0 is checked against the outcome's.
    """
    if not isinstance(traces, SignalSet):
        arr = np.asarray(traces, dtype=float)
        nx = len(spec.system.states)
        if arr.ndim == 2:
            arr = arr[None]
        if arr.ndim != 3 or arr.shape[2] != nx:
            raise InputDataError(f"the traces must have shape (traces, samples, {nx}), not {arr.shape}")
        traces = SignalSet(tuple(str(i) for i in range(len(arr))), spec.system.state_names, arr)

    if spec.body is None:
        raise InputDataError("the spec has no formula to monitor")
    T = traces.values.shape[1]
    with deep_stack("monitored"):
        need = C.depth(spec.body) + 1
    if T < need:
        raise _data_error(traces, f"the traces have {T} samples but the formula looks {need - 1} steps ahead:"
                                  f" it needs at least {need}")
    from .semantics import simulate as _sim
    from .semantics.monitor import evaluate_trace_set
    from .semantics.traces import range_within_state_bounds, value_range

    # One pass for each state's least and greatest value answers both "all finite?" and, in the
    # common case, "all within the state bounds?" (the per-entry scan then never runs).
    seen = value_range(traces.values) if traces.values.size else None
    if seen is not None and not (np.isfinite(seen[0]).all() and np.isfinite(seen[1]).all()):
        raise _data_error(traces, "the traces contain values that are not finite (nan or inf)")

    t0 = time.perf_counter()
    with deep_stack("monitored"):
        res = (evaluate or evaluate_trace_set)(spec.prefix, spec.body, traces.values)
    t_mon = time.perf_counter() - t0
    if seen is not None and range_within_state_bounds(spec.system, *seen):
        warnings = ()
    else:
        warnings = tuple(_sim.state_bound_violations(spec.system, traces.values, labels=traces.ids))
    seconds = {"parse": spec.front_seconds.get("parse", 0.0), "check": spec.front_seconds.get("check", 0.0),
               "monitor": t_mon}
    robustness, satisfied = float(res.robustness), bool(res.satisfied)
    sig = None
    if signal or signal_of:
        t1 = time.perf_counter()
        with deep_stack("monitored"):
            sig = _signal(spec, traces, robustness, satisfied, signal_of)
        seconds["signal"] = time.perf_counter() - t1
    seconds["other"] = time.perf_counter() - t0 - t_mon - seconds.get("signal", 0.0)
    seconds["total"] = seconds["parse"] + seconds["check"] + time.perf_counter() - t0
    return MonitorOutcome(spec=spec, traces=traces, robustness=robustness, satisfied=satisfied,
                          choices=tuple(res.choices), warnings=warnings, seconds=seconds, signal=sig)


def signal_parts(spec: C.Spec, which: bool | str) -> tuple[tuple[str, C.Formula], ...]:
    """``(text, formula)`` of the body's top-level conjuncts that ``which`` asks for: all of them
    (True, ``"all"``), those that call the definition NAME or are written NAME (``"NAME"``), or none.
    A name that picks none is a :class:`UsageError` that lists the conjuncts."""
    from .present.summary import formula_text

    if not which or spec.body is None:
        return ()
    body = spec.body
    formulas = body.args if isinstance(body, C.And) else (body,)
    texts = spec.conjuncts if len(spec.conjuncts) == len(formulas) else tuple(formula_text(g) for g in formulas)
    pairs = tuple(zip(texts, formulas))
    if which is True or which == "all":
        return pairs
    chosen = tuple((t, g) for t, g in pairs if t == which or t.startswith(f"{which}("))
    if not chosen:
        raise UsageError(f"no top-level conjunct of the formula is {which!r} or a call of it; they are: "
                         + "; ".join(texts), None, "give --signal-of all, or the name of a definition the"
                                                        " formula's top level calls")
    return chosen


def _signal(spec: C.Spec, traces: SignalSet, robustness: float, satisfied: bool, parts: bool | str):
    """The robustness signal of ``spec``'s formula over ``traces``, checked at 0 against the monitor's value."""
    from .semantics.monitor import SignalTooLarge, trace_set_signal
    from .solve.outcome import MonitorSignal, SignalPart

    assert spec.body is not None
    chosen = signal_parts(spec, parts)
    try:
        R, B = trace_set_signal(spec.prefix, spec.body, traces.values)
        pieces = tuple(SignalPart(text, *trace_set_signal(spec.prefix, g, traces.values)) for text, g in chosen)
    except SignalTooLarge as e:
        raise _data_error(traces, f"{e}: monitor without the signal, or over fewer traces") from None
    same = (R[0] == robustness or (math.isnan(R[0]) and math.isnan(robustness))) and bool(B[0]) == satisfied
    if not same:  # two evaluations of one value disagree: a bug, never an answer
        raise AssertionError(f"the signal at t = 0 ({R[0]!r}, {bool(B[0])}) is not the monitor's value"
                             f" ({robustness!r}, {satisfied})")
    return MonitorSignal(R, B, pieces)


def initial_states(spec: C.Spec, ids: tuple[str, ...], x0: SignalSet | None) -> np.ndarray:
    """The (n, nx) initial states: the spec's point, or ``x0`` checked against the initial set."""
    init = spec.system.init
    n = len(ids)
    if x0 is None:
        if not init.is_point:
            raise InputDataError(
                "the system's initial set is not a single point: give the initial states with --x0 FILE"
            )
        return np.tile(np.array(init.lo, dtype=float), (n, 1))
    if len(x0.ids) != n:
        raise _data_error(x0, f"the initial-states file has {len(x0.ids)} traces but the inputs file has {n}")
    if set(x0.ids) != set(ids):
        missing = sorted(set(ids) - set(x0.ids))
        raise _data_error(x0, f"the initial-states file has no row for trace(s) {', '.join(missing[:5])}")
    # Matched by label, not by position.
    where = {tid: i for i, tid in enumerate(x0.ids)}
    vals = x0.values[[where[t] for t in ids], 0, :]
    from .semantics.traces import outside_initial_set

    bad = np.nonzero(outside_initial_set(spec.system, vals))[0]
    if len(bad):
        raise _data_error(x0, f"initial state of trace {ids[bad[0]]} is outside the system's initial set")
    return vals


def _as_signals(values, names: tuple[str, ...], what: str, samples: int | None = None) -> SignalSet:
    """An array of shape (traces, samples, len(names)), or (samples, len(names)) for one trace, as a SignalSet."""
    arr = np.asarray(values, dtype=float)
    if arr.ndim == 2:
        arr = arr[None]
    k = len(names)
    if arr.ndim != 3 or arr.shape[2] != k or (samples is not None and arr.shape[1] != samples):
        want = f"(traces, {samples if samples is not None else 'samples'}, {k})"
        raise InputDataError(f"the {what} must have shape {want}, not {np.shape(values)}")
    return SignalSet(tuple(str(i) for i in range(len(arr))), names, arr)


def simulate(spec: C.Spec, inputs: SignalSet | np.ndarray, x0: SignalSet | np.ndarray | None = None
             ) -> SimulationOutcome:
    """Roll the input sequences out on the spec's system (inputs must respect their domains).

    ``inputs`` is a :class:`SignalSet` or an array of shape (traces, horizon, inputs) (or
    (horizon, inputs) for one trace); ``x0`` likewise, or an array of shape (traces, states)
    (or (states,)), checked against the initial set.

    A black-box system is run by its Python simulator, which must have been allowed
    (``load(..., allow_python=True)``); a trace it gets wrong raises a
    :class:`~hypercheck.errors.SimulatorError` naming the simulator and the trace.
    """
    if not isinstance(inputs, SignalSet):
        inputs = _as_signals(inputs, spec.system.input_names, "inputs", spec.horizon)
    if x0 is not None and not isinstance(x0, SignalSet):
        arr = np.asarray(x0, dtype=float)
        arr = np.broadcast_to(arr, (len(inputs.ids),) + arr.shape[-1:]) if arr.ndim == 1 else arr
        x0 = _as_signals(arr[:, None, :] if arr.ndim == 2 else arr, spec.system.state_names, "initial states", 1)
        x0 = SignalSet(inputs.ids, x0.columns, x0.values) if len(x0.ids) == len(inputs.ids) else x0
    from .semantics import simulate as _sim

    problems = _sim.check_inputs(spec.system, inputs.values, labels=inputs.ids)
    if problems:
        raise _data_error(inputs, "inputs outside their declared domains: " + "; ".join(problems))
    t0 = time.perf_counter()
    with deep_stack("simulated"):
        states = _sim.simulate(spec.system, initial_states(spec, inputs.ids, x0), inputs.values, labels=inputs.ids)
    t_sim = time.perf_counter() - t0
    warnings = list(_sim.state_bound_violations(spec.system, states, labels=inputs.ids))
    traces = SignalSet(inputs.ids, spec.system.state_names, states)
    seconds = {"parse": spec.front_seconds.get("parse", 0.0), "check": spec.front_seconds.get("check", 0.0),
               "simulate": t_sim, "other": time.perf_counter() - t0 - t_sim}
    seconds["total"] = seconds["parse"] + seconds["check"] + seconds["simulate"] + seconds["other"]
    return SimulationOutcome(spec=spec, traces=traces, inputs=inputs, warnings=tuple(warnings), seconds=seconds)


# ---------------------------------------------------------------------------- rendering


def to_dict(out: Outcome) -> dict:
    """The outcome as the JSON document ``--json`` prints (schema in docs/json.md)."""
    from .present import results

    return results.document(out)


def report(out: Outcome, console=None, *, verbose: bool = False, width: int | None = None) -> str | None:
    """The terminal report: rendered into ``console`` (a rich Console) if given, else returned as plain text."""
    from .present import report as R  # rich is imported only when a report is asked for

    if console is not None:
        R.report(out, console, verbose=verbose)
        return None
    buf = io.StringIO()
    R.report(out, R.make_console(width=width, file=buf, color=False), verbose=verbose)
    return buf.getvalue()


def plot(out: Outcome, path: str | Path) -> Path:
    """Draw the traces and the spec's regions to ``path`` (.png, .svg or .pdf); needs matplotlib."""
    from .present import plot

    return plot.plot_outcome(out, path)
