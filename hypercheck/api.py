"""The Python API: load a spec, monitor recorded traces, simulate input sequences.

The command line is a thin layer over these functions.  Every error is a
:class:`hypercheck.errors.HypercheckError` carrying a span; render it with
``err.render(path, source)``.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import core as C
from .check import check
from .errors import HypercheckError, InputDataError, SpecError
from .parse import parse
from .traceio import SignalSet


class SpecFileError(HypercheckError):
    """The spec file itself cannot be read."""


@dataclass(frozen=True)
class Loaded:
    """A checked spec with the text it came from (for error rendering)."""

    spec: C.Spec
    source: str
    path: str


# Parsing, checking and printing recurse over the syntax tree; deeply nested
# expressions (a sum of hundreds of terms) need more than Python's default.
_RECURSION_LIMIT = 20_000


def loads(text: str, path: str = "<spec>") -> C.Spec:
    """The checked core spec of ``text``."""
    text = text.removeprefix("\ufeff")  # a byte-order mark is not part of the spec
    old = sys.getrecursionlimit()
    sys.setrecursionlimit(max(old, _RECURSION_LIMIT))
    try:
        return check(parse(text, path), path)
    except RecursionError:
        raise SpecError("the spec nests expressions too deeply to be processed", None,
                        "split long sums or deep nestings into parameters or definitions") from None
    finally:
        sys.setrecursionlimit(old)


def read_spec_text(path: str | Path) -> str:
    """The text of a spec file; raises :class:`SpecFileError` if it cannot be read."""
    try:
        return Path(path).read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as e:
        reason = getattr(e, "strerror", None) or str(e)
        raise SpecFileError(f"cannot read spec file: {reason}") from None


def load(path: str | Path) -> C.Spec:
    """The checked core spec in the file at ``path``."""
    return loads(read_spec_text(path), str(path))


def _data_error(sig: SignalSet, message: str) -> InputDataError:
    """An error about a data file, located at the file when it is known."""
    from .traceio import DataFileError

    if sig.source:
        return DataFileError(sig.source, message)
    return InputDataError(message)


@dataclass(frozen=True)
class MonitorOutcome:
    """Verdict of a HyperSTL formula over a finite trace set."""

    spec: C.Spec
    traces: SignalSet
    robustness: float
    satisfied: bool
    choices: tuple  # monitor.Choice, one per quantifier along the critical path
    warnings: tuple[str, ...] = ()

    @property
    def verdict(self) -> str:
        return "holds" if self.satisfied else "violated"


def monitor(spec: C.Spec, traces: SignalSet) -> MonitorOutcome:
    """Evaluate the spec's formula over ``traces`` (each quantifier ranges over all of them)."""
    from .monitor import evaluate_trace_set
    from .simulate import state_bound_violations

    if spec.body is None:
        raise InputDataError("the spec has no formula to monitor")
    T = traces.values.shape[1]
    need = C.depth(spec.body) + 1
    if T < need:
        raise _data_error(traces, f"the traces have {T} samples but the formula looks {need - 1} steps ahead:"
                                  f" it needs at least {need}")
    if not np.isfinite(traces.values).all():
        raise _data_error(traces, "the traces contain values that are not finite (nan or inf)")
    res = evaluate_trace_set(spec.prefix, spec.body, traces.values)
    warnings = tuple(state_bound_violations(spec.system, traces.values, labels=traces.ids))
    return MonitorOutcome(spec, traces, float(res.robustness), bool(res.satisfied), tuple(res.choices), warnings)


@dataclass(frozen=True)
class SimulationOutcome:
    spec: C.Spec
    traces: SignalSet  # states, (n, N+1, nx)
    inputs: SignalSet  # (n, N, nu)
    warnings: tuple[str, ...] = ()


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
    lo, hi = np.array(init.lo), np.array(init.hi)
    bad = np.nonzero(((vals < lo - 1e-9) | (vals > hi + 1e-9)).any(axis=1))[0]
    if init.A:
        A, b = np.array(init.A), np.array(init.b)
        bad = np.union1d(bad, np.nonzero((vals @ A.T > b + 1e-9).any(axis=1))[0])
    if len(bad):
        raise _data_error(x0, f"initial state of trace {ids[bad[0]]} is outside the system's initial set")
    return vals


def simulate(spec: C.Spec, inputs: SignalSet, x0: SignalSet | None = None) -> SimulationOutcome:
    """Roll the input sequences out on the spec's system (inputs must respect their domains)."""
    from . import simulate as sim

    problems = sim.check_inputs(spec.system, inputs.values, labels=inputs.ids)
    if problems:
        raise _data_error(inputs, "inputs outside their declared domains: " + "; ".join(problems))
    n = inputs.values.shape[0]
    states = sim.simulate(spec.system, initial_states(spec, inputs.ids, x0), inputs.values)
    warnings = list(sim.state_bound_violations(spec.system, states, labels=inputs.ids))
    traces = SignalSet(inputs.ids, spec.system.state_names, states)
    return SimulationOutcome(spec, traces, inputs, tuple(warnings))


class UnsupportedSpec(HypercheckError):
    """A valid spec that this command cannot decide."""


@dataclass(frozen=True)
class SynthOutcome:
    """A plan (validated on the true dynamics), a proof of infeasibility, or an honest 'unknown'."""

    spec: C.Spec
    status: str  # "plan" | "infeasible" | "unknown"
    how: str
    message: str
    inputs: np.ndarray | None  # (n_traces, N, nu): index 0 is the plan, the others its witnesses
    traces: np.ndarray | None  # (n_traces, N+1, nx), simulated on the true dynamics
    robustness: float | None  # the monitor's value on the true traces
    cost: float | None
    solves: tuple
    linearised: bool
    big_m: tuple[float, float]
    seconds: dict

    @property
    def milp_size(self) -> dict:
        return self.solves[-1].size if self.solves else {}


def synth(spec: C.Spec, *, time_limit: float | None = None, mip_gap: float | None = None,
          iterations: int | None = None) -> SynthOutcome:
    """A control plan for an exists-only formula (SolvePlan of the seed paper)."""
    import time

    from .plan import solve_plan

    if spec.body is None:
        raise UnsupportedSpec("the spec has no formula to plan for")
    if any(q.kind != "exists" for q in spec.prefix):
        raise UnsupportedSpec(
            "synth plans for exists-only prefixes; this formula alternates quantifiers",
            None, "quantifier alternation (counterexample-guided synthesis) is not available yet")
    t0 = time.perf_counter()
    out = solve_plan(spec, time_limit=time_limit, mip_gap=mip_gap, iterations=iterations)
    total = time.perf_counter() - t0
    cand = out.candidate if out.status == "plan" else None
    seconds = {
        "encode": sum(r.encode_seconds for r in out.solves),
        "solve": sum(r.seconds for r in out.solves),
        "total": total,
    }
    seconds["validate"] = max(0.0, total - seconds["encode"] - seconds["solve"])
    return SynthOutcome(
        spec, out.status, out.how, out.message,
        None if cand is None else cand.inputs, None if cand is None else cand.traces,
        None if cand is None else cand.robustness, None if cand is None else cand.cost,
        tuple(out.solves), out.linearised, out.big_m, seconds,
    )
