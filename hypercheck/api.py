"""The Python API: load a spec, then synth, verify, monitor or simulate.

    import hypercheck
    spec = hypercheck.load("specs/stlpy/reach_avoid.hstl")
    out = hypercheck.synth(spec)
    out.status, out.robustness, out.inputs      # "plan", 0.5, array (1, N, nu)
    out.report(); out.plot("plan.png"); out.to_dict()

The command line is a thin layer over these functions (docs/api.md).  Every error is a
:class:`hypercheck.errors.HypercheckError` carrying a span; render it with
``err.render(path, source)``.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import core as C
from .lang.check import check
from .errors import HypercheckError, InputDataError, SpecError
from .lang.parse import parse
from .traceio import SignalSet


class SpecFileError(HypercheckError):
    """The spec file itself cannot be read."""


# Parsing, checking and printing recurse over the syntax tree; deeply nested
# expressions (a sum of hundreds of terms) need more than Python's default.
_RECURSION_LIMIT = 20_000


def _lp_is_empty(A: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Whether ``{x : A x <= b, lo <= x <= hi}`` is empty, as the checker asks of init sets and polytopes."""
    # Imported on use: a spec without init constraints or polytopes never needs scipy.optimize.
    from .solve.backends.scipy_highs import lp_feasible_point

    return lp_feasible_point(A, b, lo, hi) is None


def loads(text: str, path: str = "<spec>") -> C.Spec:
    """The checked core spec of ``text``."""
    text = text.removeprefix("\ufeff")  # a byte-order mark is not part of the spec
    old = sys.getrecursionlimit()
    sys.setrecursionlimit(max(old, _RECURSION_LIMIT))
    try:
        t0 = time.perf_counter()
        tree = parse(text, path)
        t1 = time.perf_counter()
        spec = check(tree, path, is_empty=_lp_is_empty)
        spec.front_seconds.update(parse=t1 - t0, check=time.perf_counter() - t1)
        return spec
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


class _Presentable:
    """What every outcome can do besides hold data: a JSON document, a report, a picture."""

    _command = ""

    def to_dict(self) -> dict:
        """The outcome as the JSON document ``--json`` prints (schema in docs/json.md)."""
        from .present import results

        return getattr(results, f"{self._command}_document")(self)

    def report(self, console=None, verbose: bool = False) -> None:
        """Print the terminal report (to stdout, or to the given rich console)."""
        from .present import report as R

        console = console if console is not None else R.make_console()
        fn = getattr(R, f"{self._command}_report")
        fn(self, console, verbose=verbose)

    def plot(self, path: str | Path) -> Path:
        """Draw the traces and the spec's regions to ``path`` (.png, .svg or .pdf); needs matplotlib."""
        from .present.plot import plot_outcome

        return plot_outcome(self, self._command, path)


@dataclass(frozen=True)
class MonitorOutcome(_Presentable):
    """Verdict of a HyperSTL formula over a finite trace set."""

    _command = "monitor"

    spec: C.Spec
    traces: SignalSet
    robustness: float
    satisfied: bool
    choices: tuple  # monitor.Choice, one per quantifier along the critical path
    warnings: tuple[str, ...] = ()
    seconds: dict = field(default_factory=dict)

    @property
    def verdict(self) -> str:
        return "holds" if self.satisfied else "violated"


def monitor(spec: C.Spec, traces: SignalSet | np.ndarray) -> MonitorOutcome:
    """Evaluate the spec's formula over ``traces`` (each quantifier ranges over all of them).

    ``traces`` is a :class:`SignalSet` (as read from CSV or .npz) or an array of states of shape
    (traces, samples, states), whose traces are then named 0, 1, ...
    """
    from .semantics.monitor import evaluate_trace_set
    from .semantics.simulate import state_bound_violations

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
    need = C.depth(spec.body) + 1
    if T < need:
        raise _data_error(traces, f"the traces have {T} samples but the formula looks {need - 1} steps ahead:"
                                  f" it needs at least {need}")
    if not np.isfinite(traces.values).all():
        raise _data_error(traces, "the traces contain values that are not finite (nan or inf)")
    t0 = time.perf_counter()
    res = evaluate_trace_set(spec.prefix, spec.body, traces.values)
    t_mon = time.perf_counter() - t0
    warnings = tuple(state_bound_violations(spec.system, traces.values, labels=traces.ids))
    seconds = {"parse": spec.front_seconds.get("parse", 0.0), "check": spec.front_seconds.get("check", 0.0),
               "monitor": t_mon}
    seconds["other"] = time.perf_counter() - t0 - t_mon
    seconds["total"] = seconds["parse"] + seconds["check"] + time.perf_counter() - t0
    return MonitorOutcome(spec, traces, float(res.robustness), bool(res.satisfied), tuple(res.choices), warnings,
                          seconds)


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
    from .semantics import simulate as sim

    problems = sim.check_inputs(spec.system, inputs.values, labels=inputs.ids)
    if problems:
        raise _data_error(inputs, "inputs outside their declared domains: " + "; ".join(problems))
    states = sim.simulate(spec.system, initial_states(spec, inputs.ids, x0), inputs.values)
    warnings = list(sim.state_bound_violations(spec.system, states, labels=inputs.ids))
    traces = SignalSet(inputs.ids, spec.system.state_names, states)
    return SimulationOutcome(spec, traces, inputs, tuple(warnings))


class UnsupportedSpec(HypercheckError):
    """A valid spec that this command cannot decide."""


@dataclass(frozen=True)
class SynthOutcome(_Presentable):
    """A plan (validated on the true dynamics), a proof of infeasibility, or an honest 'unknown'.

    ``names``/``inputs``/``traces`` hold the plan (index 0, the first quantified trace) and the
    companion traces found with it: the other existential witnesses and, for alternating
    prefixes, the counterexamples of the last round.
    """

    _command = "synth"

    spec: C.Spec
    status: str  # "plan" | "infeasible" | "unknown"
    how: str  # "witness", "proved", "no counterexample found", "linearisation", ...
    message: str
    names: tuple[str, ...]
    inputs: np.ndarray | None  # (k, N, nu)
    traces: np.ndarray | None  # (k, N+1, nx), simulated on the true dynamics
    robustness: float | None  # the monitor's value of the body on the traces (all positions known)
    cost: float | None
    solves: tuple
    linearised: bool
    big_m: tuple[float, float]
    seconds: dict
    iterations: tuple = ()  # cegis.Iteration
    reasons: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()

    @property
    def milp_size(self) -> dict:
        return self.solves[-1].size if self.solves else {}


@dataclass(frozen=True)
class VerifyOutcome(_Presentable):
    """Does the system satisfy the formula: holds, violated, or unknown, and how that is known."""

    _command = "verify"

    spec: C.Spec
    verdict: str  # "holds" | "violated" | "unknown"
    certainty: str  # "proved" | "witness" | "no counterexample found" | "unknown"
    message: str
    names: tuple[str, ...]
    inputs: np.ndarray | None  # the witness (holds, exists first) or counterexample (violated, forall first)
    traces: np.ndarray | None
    solves: tuple
    linearised: bool
    seconds: dict
    iterations: tuple = ()
    reasons: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()


def _arrays(spec, witness):
    positions = sorted(witness)
    names = tuple(spec.prefix[q].name for q in positions)
    if not positions:
        return names, None, None
    return (names, np.array([witness[q].inputs for q in positions]), np.array([witness[q].states for q in positions]))


def _timings(spec, engine, total):
    """Seconds per phase; 'total' is all of them, reading the spec included."""
    enc = sum(r.encode_seconds for r in engine.solves)
    sol = sum(r.seconds for r in engine.solves)
    val = sum(r.validate_seconds for r in engine.solves)
    de = engine.falsify_seconds
    front = spec.front_seconds
    return {"parse": front.get("parse", 0.0), "check": front.get("check", 0.0),
            "encode": enc, "solve": sol, "validate": val, "falsify": de,
            "other": max(0.0, total - enc - sol - val - de),
            "total": front.get("parse", 0.0) + front.get("check", 0.0) + total}


def _body_robustness(spec, witness) -> float | None:
    """The body's robustness on the witness traces, when every position is known."""
    from .semantics.monitor import robustness

    if set(witness) != set(range(len(spec.prefix))):
        return None
    sig = [witness[q].states[None] for q in range(len(spec.prefix))]
    return float(robustness(spec.body, sig)[0, 0])


def _engine(spec, objective, time_limit, mip_gap, iterations, max_iterations):
    from .solve.cegis import Cegis

    return Cegis(spec, objective=objective, time_limit=time_limit, mip_gap=mip_gap, lin_iterations=iterations,
                 max_iterations=max_iterations)


def synth(spec: C.Spec, *, time_limit: float | None = None, mip_gap: float | None = None,
          iterations: int | None = None, max_iterations: int | None = None) -> SynthOutcome:
    """A control plan for an exists-prefixed formula (Algorithm 2 of the seed paper)."""
    import time

    from .solve.cegis import blocks_of
    from .solve.plan import is_nonlinear

    if spec.body is None:
        raise UnsupportedSpec("the spec has no formula to plan for")
    if spec.prefix[0].kind != "exists":
        raise UnsupportedSpec(
            "synth plans for exists-prefixed formulas; this one starts with 'forall'", None,
            "use 'hypercheck verify' to check whether the system satisfies it")
    t0 = time.perf_counter()
    eng = _engine(spec, spec.objective, time_limit, mip_gap, iterations, max_iterations)
    d = eng.exists(blocks_of(spec.prefix), {}, spec.body, objective=spec.objective)
    total = time.perf_counter() - t0
    linearised = is_nonlinear(spec, spec.body)
    alternating = len(blocks_of(spec.prefix)) > 1
    names, inputs, traces = _arrays(spec, d.witness)
    rob = _body_robustness(spec, d.witness) if d.witness else None
    warnings: tuple[str, ...] = ()
    if d.value is True:
        warnings = _vacuity(spec, blocks_of(spec.prefix), d.witness)
        if d.exact:
            status, how = "plan", ("proved" if alternating else "witness")
            message = "plan found" + (": no counterexample exists" if alternating else "")
        else:
            status, how = "unknown", "no counterexample found"
            message = "candidate plan: no counterexample found, but that is not a proof"
    elif d.value is False:
        if d.exact:
            status, how, message = "infeasible", "proved", "infeasible: no plan satisfies the formula"
        else:
            status, how, message = "unknown", "linearisation", "no plan found; " + "; ".join(d.reasons)
    else:
        status, how = "unknown", "linearisation" if linearised else "unknown"
        message = "no verdict: " + "; ".join(d.reasons)
    if status == "plan" and rob is not None and rob <= 0:
        how = "boundary"
        message += " (robustness 0: it holds only on a boundary, not robustly)"
    cost = None
    if inputs is not None and spec.objective is not None:
        cost = _cost(spec, d.witness)
    return SynthOutcome(spec, status, how, message, names, inputs, traces, rob, cost, tuple(eng.solves), linearised,
                        _last_big_m(eng), _timings(spec, eng, total), tuple(eng.iterations), tuple(d.reasons), warnings)


def _vacuity(spec, blocks, witness) -> tuple[str, ...]:
    """Vacuity warnings judged on the first block's traces (the others depend on choices made later)."""
    from .semantics.vacuity import vacuous_implications

    first = set(blocks[0].positions) if len(blocks) > 1 else set(witness)
    return tuple(vacuous_implications(spec.body, {q: t.states for q, t in witness.items() if q in first}))


def _last_big_m(eng):
    return eng.solves[-1].big_m if eng.solves else (0.0, 0.0)


def _cost(spec, witness) -> float | None:
    from .solve.encode import Instance
    from .solve.plan import Candidate, objective_value

    positions = sorted(witness)
    cand = Candidate(np.array([witness[q].inputs for q in positions]), np.array([witness[q].x0 for q in positions]),
                     np.array([witness[q].states for q in positions]), _body_robustness(spec, witness) or 0.0, True)
    src = tuple(positions.index(q) if q in witness else np.zeros(0) for q in range(len(spec.prefix)))
    return objective_value(spec.objective, cand, Instance(src))


def verify(spec: C.Spec, *, time_limit: float | None = None, mip_gap: float | None = None,
           iterations: int | None = None, max_iterations: int | None = None) -> VerifyOutcome:
    """Model checking: does every behaviour of the system satisfy the formula (any prefix)?"""
    import time

    from .solve.cegis import blocks_of
    from .solve.plan import is_nonlinear

    if spec.body is None:
        raise UnsupportedSpec("the spec has no formula to verify")
    t0 = time.perf_counter()
    eng = _engine(spec, None, time_limit, mip_gap, iterations, max_iterations)
    blocks = blocks_of(spec.prefix)
    starts_exists = blocks[0].kind == "exists"
    d = eng.exists(blocks, {}, spec.body) if starts_exists else eng.forall(blocks, {}, spec.body, 0)
    total = time.perf_counter() - t0
    linearised = is_nonlinear(spec, spec.body)
    names, inputs, traces = _arrays(spec, d.witness)
    warnings: tuple[str, ...] = ()
    if d.value is None:
        verdict, certainty, message = "unknown", "unknown", "no verdict: " + "; ".join(d.reasons)
    elif not d.exact:
        verdict, certainty = "unknown", "no counterexample found"
        message = ("no counterexample found (not proved): " if d.value else "no witness found: ") + "; ".join(d.reasons)
    else:
        verdict = "holds" if d.value else "violated"
        # A verdict shown by concrete traces alone (a witness of an exists-only formula, a
        # counterexample of a forall-only one) is a 'witness'; one that needed a proof that no
        # trace exists is 'proved'.
        by_traces = len(blocks) == 1 and (d.value == starts_exists)
        certainty = "witness" if by_traces else "proved"
        message = {("holds", True): "the system satisfies the formula: a witness",
                   ("violated", False): "the system violates the formula: a counterexample"}.get(
            (verdict, starts_exists), f"the system {'satisfies' if d.value else 'violates'} the formula")
    if d.value is not None and d.witness and d.value == starts_exists:
        warnings = _vacuity(spec, blocks, d.witness)
    return VerifyOutcome(spec, verdict, certainty, message, names, inputs, traces, tuple(eng.solves), linearised,
                         _timings(spec, eng, total), tuple(eng.iterations), tuple(d.reasons), warnings)
