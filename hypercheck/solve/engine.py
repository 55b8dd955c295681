"""The deciding commands end to end: ``synthesise`` (a plan), ``model_check`` (a verdict), ``falsification``.

Each runs Algorithm 2 (``solve.cegis``) once and turns its answer into an
outcome with the rules of ``solve.verdict``; the outcome carries everything
presentation needs, so nothing downstream recomputes what the engine knew.
"""

from __future__ import annotations

import dataclasses
import functools
import time

import numpy as np

from .. import core as C
from .. import options as O
from ..errors import UnsupportedSpec, UsageError
from ..semantics.monitor import robustness as monitor_robustness
from ..semantics.traces import Trace, stack
from ..semantics.vacuity import vacuous_implications
from .backends import Confirmed, SolverBackend
from .answer import Answer
from .cegis import Block, Cegis, blocks_of
from .limits import Limits, stop_requested
from .outcome import FalsifyOutcome, RobustNote, SynthOutcome, VerifyOutcome
from ..semantics.plans import objective_value
from .restrict import nonvacuous
from .size import check_model_size
from .progress import Event, emit
from .verdict import (Certainty, How, RecordStatus, SynthStatus, TraceRole, Verdict, Truth, chance_words,
                      probability_words,
                      check_words, falsify_words, synth_words, trace_roles)


def _quiet_overflow(run):
    """``run`` with numpy's overflow and invalid-value warnings off.

    Legal magnitudes near the float range (bounds of 1e308, sums of them) overflow to inf
    or NaN in rollouts, the falsifier's search box and interval bounds. Such values decide
    nothing by themselves: the MILP form is refused when it holds one (``MILP.defect``), a
    solver's answer is checked against the form, and every plan is re-simulated and checked
    by the monitor. The warnings would only reach the user's stderr.
    """
    @functools.wraps(run)
    def quiet(*args, **kwargs):
        with np.errstate(over="ignore", invalid="ignore"):
            return run(*args, **kwargs)
    return quiet


@_quiet_overflow
def synthesise(spec: C.Spec, limits: Limits, backend: SolverBackend | None = None, *,
               chance: float | None = None, confidence: float = 0.999) -> SynthOutcome:
    """A control plan for an exists-prefixed formula (Algorithm 2 of the seed paper).

    ``chance``: a plan whose body holds with at least this probability over the plan's random
    disturbances, certified at ``confidence`` (``solve.chance``); None: a plan for every
    disturbance in its bounds (robust), or for the nominal system when there are none.
    """
    spec = _with_equations(spec, "synth")
    if spec.body is None:
        raise UnsupportedSpec("the spec has no formula to plan for")
    if spec.prefix[0].kind is not C.QuantifierKind.EXISTS:
        raise UnsupportedSpec(
            "synth plans for exists-prefixed formulas; this one starts with 'forall'", None,
            "use 'hypercheck verify' to check whether the system satisfies it")
    if chance is not None:
        from .chance import refuse_unless_certifiable

        _probability("--chance", chance)
        _probability("--confidence", confidence)
        refuse_unless_certifiable(spec)
    else:
        _bounded_disturbances(spec, "synth")
    check_model_size(spec, limits)
    t0 = time.perf_counter()
    limits = limits.started()
    eng = Cegis(spec, limits, backend)
    blocks = blocks_of(spec.prefix)
    notes: tuple[str, ...]
    body, notes = spec.body, ()
    certificate = None
    d: Answer | None = None
    if chance is not None:
        from .chance import plan as chance_plan

        d, certificate = chance_plan(eng, chance, confidence, spec.objective, limits.min_robustness)
    elif limits.witness == "nonvacuous":
        body, added = nonvacuous(spec.body, frozenset(blocks[0].positions))
        notes = (_NONVACUOUS_NONE,) if not added else ()
    if body is not spec.body and eng.linearised and not eng.nature:
        # A linearised solve settles in the first local solution it meets; asking for the
        # premise at its last time first gives it one that leaves the companions room (the
        # seed paper's pre-opacity picture, and cheaper plans). It is a restriction, so only
        # its plans count; anything else falls back to the premise at any time. Not for a
        # robust plan: the margins its predicates keep grow with the step (solve/tube.py), so
        # the last time is where the premise is hardest to ask for.
        latest, _ = nonvacuous(spec.body, frozenset(blocks[0].positions), latest=True)
        d = eng.exists(blocks, {}, latest, objective=spec.objective, min_robustness=limits.min_robustness,
                       restriction=True)
    if chance is None and (d is None or (d.truth is not Truth.SAT and limits.stop_reason() is None)):
        d = eng.exists(blocks, {}, body, objective=spec.objective, min_robustness=limits.min_robustness)
    assert d is not None  # the chance plan, or the exists decision
    cut = _cut(d, limits)
    wall = _wall_clock_limited(eng, cut is not d and not stop_requested())  # a signal is not a limit
    d = cut
    total = time.perf_counter() - t0
    names, inputs, traces = _arrays(spec, d.traces)
    rob = _body_robustness(spec, d.traces) if d.traces else None
    alternating = (len(blocks) > 1 or bool(eng.nature)) and chance is None  # nature's is a universal block
    if chance is not None:
        words = chance_words(d, certificate)
    else:
        words = synth_words(d, alternating=alternating, linearised=eng.linearised, robustness=rob,
                            nonvacuous=body is not spec.body, min_robustness=limits.min_robustness,
                            disturbances=tuple(spec.system.inputs[k].name for k in eng.nature))
    if words.certainty is Certainty.PROVED:
        words = dataclasses.replace(words, message=words.message + _relaxed(eng))
    warnings = notes + (_vacuity(spec, blocks, d.traces) if d.truth is Truth.SAT else ()) + _wall_warning(wall)
    if words.undecided and traces is not None:
        from ..semantics.traces import first_bound_violation

        where = first_bound_violation(spec.system, traces, names)
        if where:  # a linearised step's candidate: the MILP's model of the dynamics, not the true one
            warnings += (f"the candidate leaves the state bounds ({where}): it is not a trace of the system",)
    roles = trace_roles(_kinds(spec, names), synth=True, undecided=words.undecided)
    # The objective of the traces shown (with alternation the planner's own figure is over its
    # instance copies of the later traces, which are not the ones reported).
    cost = None
    if inputs is not None and spec.objective is not None:
        cost = objective_value(spec.objective, d.traces, rob if rob is not None else 0.0)
    big_m = eng.solves[-1].big_m if eng.solves else (0.0, 0.0)
    plan = words.status is SynthStatus.PLAN
    optimal = (plan and d.optimal and chance is None) if spec.objective is not None else None
    # With alternation the body's robustness is against the universal traces shown; over all of
    # them it is at least 0 when no counterexample exists (proved), and otherwise not known.
    floor = 0.0 if alternating and plan and words.how is How.PROVED else None
    return SynthOutcome(spec=spec, status=words.status, how=words.how, certainty=words.certainty,
                        message=words.message, names=names, roles=roles, inputs=inputs, traces=traces,
                        robustness=rob, cost=cost, solves=tuple(eng.solves), linearised=eng.linearised,
                        big_m=big_m, seconds=_timings(spec, eng, total), rounds=tuple(eng.rounds),
                        reasons=tuple(d.reasons) + ((d.not_optimal,) if plan and d.not_optimal else ()),
                        warnings=warnings, optimal=optimal, gap=d.gap if plan else None,
                        robustness_of="samples" if alternating else "plan", robustness_floor=floor,
                        min_robustness=limits.min_robustness, wall_clock_limited=wall,
                        linearised_by=eng.linearised_by, disturbed=_robust_note(eng, d, certificate),
                        chance=certificate, drifted=_drifted(eng, d, plan, chance is not None))


def _probability(flag: str, p: float) -> None:
    if isinstance(p, bool) or not isinstance(p, (int, float)) or not 0.0 < p < 1.0:
        raise UsageError(f"{flag} is a probability strictly between 0 and 1, not {p!r}")


def _bounded_disturbances(spec: C.Spec, command: str) -> None:
    """A disturbance without bounds (a normal law) is refused where every value must be ranged over."""
    for u in spec.system.inputs:
        if u.disturbance and not (np.isfinite(u.lo) and np.isfinite(u.hi)):
            raise UnsupportedSpec(
                f"disturbance '{u.name}' is normal, with no bounds: {command} would range over every real value",
                None, "plan for a probability with 'hypercheck synth --chance P', or give it bounds"
                      f" ('{u.name} in [lo, hi]' or '{u.name} ~ uniform(lo, hi)')")


DRIFTED_SHOWN = 24  # sampled disturbed runs a picture of a plan with disturbances draws


def _drifted(eng: Cegis, d: Answer, plan: bool, chance: bool) -> np.ndarray | None:
    """For pictures: the plan's runs under sampled disturbances (from the laws for a chance plan, else
    half corners and half uniform in the bounds), its companions drifting alike when shared drift proved it."""
    from .chance import sample_disturbances
    from .tube import box_draws, drifted_runs

    if not (plan and eng.nature and d.traces):
        return None
    spec = eng.spec
    rng = np.random.default_rng(eng.limits.seed)
    W = (sample_disturbances(spec.system, eng.nature, (DRIFTED_SHOWN, spec.horizon), rng) if chance
         else box_draws(spec.system, eng.nature, DRIFTED_SHOWN, spec.horizon, rng))
    positions = sorted(d.traces) if eng.shared_drift else [0]
    return drifted_runs(spec, d.traces, positions, eng.nature, eng.nominal, W)


def _robust_note(eng: Cegis, d: Answer, certificate=None) -> RobustNote | None:
    """What a plan's robustness to disturbances rests on (None: its spec has none for the plan)."""
    if not eng.nature:
        return None
    sysm = eng.spec.system
    scenarios = certificate.scenarios if certificate is not None else eng.scenarios
    return RobustNote(disturbances=tuple(sysm.inputs[k].name for k in eng.nature),
                      scenarios=scenarios if d.truth is Truth.SAT else None,
                      shared=d.truth is Truth.SAT and eng.shared_drift,
                      nominal=tuple(float(v) for v in eng.nominal))


@_quiet_overflow
def statistical_check(spec: C.Spec, limits: Limits, *, confidence: float, prob_at_least: float | None = None,
                      indifference: float = 0.01, samples: int | None = None, width: float = 0.01) -> VerifyOutcome:
    """verify --chance: the probability of a forall-prefixed formula over sampled traces (solve/statistical.py)."""
    from . import statistical as S

    spec = _with_equations(spec, "verify --chance")
    if spec.body is None:
        raise UnsupportedSpec("the spec has no formula to verify")
    _probability("--confidence", confidence)
    if prob_at_least is not None:
        _probability("--prob-at-least", prob_at_least)
        _probability("--indifference", indifference)
    else:
        _probability("--width", width)
    S.refuse_unless_sampleable(spec)
    t0 = time.perf_counter()
    limits = limits.started()
    n = samples if samples is not None else S.okamoto_samples(width, confidence)
    if n < 1:
        raise UsageError(f"--samples is a positive number of samples, not {n}")
    if prob_at_least is None:
        p = S.estimate(spec, n, confidence, limits.seed, limits.stop_reason)
    else:
        p = S.sprt(spec, prob_at_least, indifference, confidence, limits.seed, limits.stop_reason)
    total = time.perf_counter() - t0
    words = probability_words(p)
    reasons: tuple[str, ...] = ()
    stop = limits.stop_reason()
    if stop is not None and (p.samples < n if p.asked is None else p.decision is None):
        # A stop that does not look at the samples leaves the interval of those drawn valid.
        reasons = (f"sampling stopped after {p.samples} of {n if p.asked is None else S.SAMPLES_MAX} samples:"
                   f" {stop}",)
    front = spec.front_seconds
    seconds = {"parse": front.get("parse", 0.0), "check": front.get("check", 0.0), "encode": 0.0, "solve": 0.0,
               "validate": 0.0, "falsify": 0.0, "sample": total,
               "other": 0.0, "total": front.get("parse", 0.0) + front.get("check", 0.0) + total}
    return VerifyOutcome(spec=spec, verdict=words.verdict, certainty=words.certainty, message=words.message,
                         names=(), roles=(), inputs=None, traces=None, solves=(), linearised=False, seconds=seconds,
                         reasons=reasons, probability=p)


@_quiet_overflow
def model_check(spec: C.Spec, limits: Limits, backend: SolverBackend | None = None) -> VerifyOutcome:
    """Model checking: does every behaviour of the system satisfy the formula (any prefix)?"""
    spec = _with_equations(spec, "verify")
    if spec.body is None:
        raise UnsupportedSpec("the spec has no formula to verify")
    _bounded_disturbances(spec, "verify")
    check_model_size(spec, limits)
    t0 = time.perf_counter()
    limits = limits.started()
    eng = Cegis(spec, limits, backend)
    blocks = blocks_of(spec.prefix)
    starts_exists = blocks[0].kind is C.QuantifierKind.EXISTS
    d = eng.exists(blocks, {}, spec.body) if starts_exists else eng.forall(blocks, {}, spec.body)
    cut = _cut(d, limits)
    wall = _wall_clock_limited(eng, cut is not d and not stop_requested())  # a signal is not a limit
    d = cut
    total = time.perf_counter() - t0
    names, inputs, traces = _arrays(spec, d.traces)
    words = check_words(d, starts_exists=starts_exists, alternating=len(blocks) > 1 or bool(eng.nature))
    if words.certainty is Certainty.PROVED:
        words = dataclasses.replace(words, message=words.message + _relaxed(eng))
    warnings: tuple[str, ...] = ()
    if d.truth is not Truth.UNKNOWN and d.traces and (d.truth is Truth.SAT) == starts_exists:
        warnings = _vacuity(spec, blocks, d.traces)
    warnings += _wall_warning(wall)
    roles = trace_roles(_kinds(spec, names), synth=False, undecided=words.undecided,
                        violated=words.verdict is Verdict.VIOLATED)
    return VerifyOutcome(spec=spec, verdict=words.verdict, certainty=words.certainty, message=words.message,
                         names=names, roles=roles, inputs=inputs, traces=traces, solves=tuple(eng.solves),
                         linearised=eng.linearised, seconds=_timings(spec, eng, total),
                         rounds=tuple(eng.rounds), reasons=tuple(d.reasons), warnings=warnings,
                         wall_clock_limited=wall, linearised_by=eng.linearised_by, disturbed=_robust_note(eng, d))


@_quiet_overflow
def falsification(spec: C.Spec, limits: Limits, *, budget: int = O.FALSIFY_BUDGET,
                  optimizer: str = O.FALSIFY_OPTIMIZER, control_points: int = O.FALSIFY_CONTROL_POINTS,
                  interpolation: str = O.FALSIFY_INTERPOLATION, jobs: int = 1) -> FalsifyOutcome:
    """A search for a counterexample of a forall-prefixed formula within ``budget`` simulations (never a proof)."""
    from .backends.optimizers import OPTIMIZERS
    from .falsify import INTERPOLATIONS, search

    if spec.body is None:
        raise UnsupportedSpec("the spec has no formula to falsify")
    _bounded_disturbances(spec, "falsify")
    kinds = [q.kind for q in spec.prefix]
    if C.QuantifierKind.EXISTS in kinds:
        first = "starts with 'exists'" if kinds[0] is C.QuantifierKind.EXISTS else "has 'exists' after its 'forall's"
        raise UnsupportedSpec(
            f"falsify searches for universal traces that violate the formula; this prefix {first}, so a"
            " counterexample would need the existential traces decided for every choice", None,
            "use 'hypercheck verify' to check it")
    m = len(spec.prefix)
    _whole("budget", budget, 2 * m, f" (one candidate of {m} trace(s) and its confirmation)")
    _whole("control points", control_points, 1)
    _whole("jobs", jobs, 1)
    if optimizer not in OPTIMIZERS:
        raise UsageError(f"unknown optimizer {optimizer!r}: use one of {', '.join(OPTIMIZERS)}")
    if interpolation not in INTERPOLATIONS:
        raise UsageError(f"unknown interpolation {interpolation!r}: use one of {', '.join(INTERPOLATIONS)}")
    t0 = time.perf_counter()
    limits = limits.started()

    def progress(n, lowest):
        emit(Event("falsify", optimizer, best=lowest, simulations=n, budget=budget))

    from ..semantics.blackbox import time_bound

    # A simulator call is bounded by the run's time too (a black box that hangs ends with the run).
    with time_bound(limits.deadline, limits.timeout_reason() if limits.deadline is not None else ""):
        found = search(spec, budget=budget, optimizer=optimizer, control_points=control_points,
                       interpolation=interpolation, seed=limits.seed, stop=limits.stop_reason, jobs=jobs,
                       on_progress=progress)
    seconds_search = time.perf_counter() - t0
    words = falsify_words(found.counterexample is not None, budget=budget, simulations=found.simulations,
                          reasons=found.reasons)
    shown = found.counterexample.traces if found.counterexample is not None else found.closest
    names = tuple(q.name for q in spec.prefix) if shown else ()
    role = TraceRole.COUNTEREXAMPLE if found.counterexample is not None else TraceRole.CLOSEST
    inputs = states = None
    if shown:
        inputs, _, states = stack(shown)
    # A wall-clock limit (not a signal) ended a search that found nothing: that answer depends on the machine.
    wall = (found.counterexample is None and limits.time_limit is not None and not stop_requested()
            and any("time limit" in r for r in found.reasons))
    front = spec.front_seconds
    total = time.perf_counter() - t0
    seconds = {"parse": front.get("parse", 0.0), "check": front.get("check", 0.0), "falsify": seconds_search,
               "other": total - seconds_search}
    seconds["total"] = seconds["parse"] + seconds["check"] + total
    return FalsifyOutcome(spec=spec, verdict=words.verdict, certainty=words.certainty, message=words.message,
                          names=names, roles=tuple(role for _ in names), inputs=inputs, traces=states,
                          robustness=found.lowest, simulations=found.simulations,
                          simulations_to_falsify=found.simulations_to_falsify, budget=budget, optimizer=optimizer,
                          control_points=min(control_points, max(spec.horizon, 1)), interpolation=interpolation,
                          seed=limits.seed, progress=found.progress, seconds=seconds, reasons=found.reasons,
                          warnings=found.warnings + _FALSIFY_WALL * wall, wall_clock_limited=wall)


_FALSIFY_WALL = ("a wall-clock time limit ended this search: its answer depends on the machine's speed and load;"
                 " the budget of simulations limits it reproducibly",)


def _whole(what: str, value, least: int, why: str = "") -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < least:
        raise UsageError(f"the {what} must be a whole number of at least {least}{why}, not {value!r}")


def _with_equations(spec: C.Spec, command: str) -> C.Spec:
    """``spec`` decided on its system's equations alone: a black box without equations is refused.

    synth and verify encode the equations as a MILP and re-simulate plans and
    counterexamples on them; a Python simulator the spec also names is not run.
    """
    system = spec.system
    if system.simulator is None:
        return spec
    if system.is_black_box:
        raise UnsupportedSpec(
            f"{command} needs the system's equations to build its MILP, and system '{system.name}' is a black box"
            f" (simulated by \"{system.simulator}\", no 'next' or 'der' equations)", system.simulator_span,
            "add the equations to the system, or search for counterexamples with 'hypercheck falsify'")
    plain = dataclasses.replace(system, simulator=None, simulator_span=None, bound_simulator=None)
    return dataclasses.replace(spec, system=plain)


def _cut(d: Answer, limits: Limits) -> Answer:
    """The answer of a run whose budget ran out or that was stopped: what was not decided exactly is unknown.

    An exact answer (a validated plan or counterexample, a proof) stands whenever it came;
    anything less (a candidate no counterexample was found against yet) is unknown, with
    the reason, and its traces are kept as the best candidate reached.
    """
    stop = limits.stop_reason()
    if stop is None or d.exact:
        return d
    reasons = d.reasons if any(stop in r for r in d.reasons) else d.reasons + (stop,)
    return dataclasses.replace(d, truth=Truth.UNKNOWN, reasons=reasons)


def _wall_clock_limited(eng: Cegis, cut: bool) -> bool:
    """Whether a wall-clock limit shaped the answer: a solve stopped by time, or the run's budget cut it."""
    return cut or any(r.status is RecordStatus.TIME_LIMIT for r in eng.solves)


def _wall_warning(wall: bool) -> tuple[str, ...]:
    if not wall:
        return ()
    return ("a wall-clock time limit (time_limit or solve_time_limit) cut this run short: its answer depends on"
            " the machine's speed and load; option node_limit limits the solver reproducibly",)


_NONVACUOUS_NONE = ("witness = nonvacuous changed nothing: no top-level implication has a premise over the"
                    " first block's traces only")


def _relaxed(eng: Cegis) -> str:
    """What a proof owes to the sound relaxation of nonlinear dynamics, and to a second solver ('' when nothing)."""
    out = ""
    n = len(eng.relaxation_proofs)
    if n:
        most = max(eng.relaxation_proofs)
        out += (f" (proved on a sound relaxation of the nonlinear dynamics: {n} MILP decision{'s' if n > 1 else ''},"
                f" at most {most} refinement{'' if most == 1 else 's'})")
    if isinstance(eng.backend, Confirmed) and eng.backend.confirmed:
        k = eng.backend.confirmed
        out += f" (each infeasibility confirmed by {eng.backend.second.name}: {k} MILP{'s' if k > 1 else ''})"
    if isinstance(eng.backend, Confirmed):
        m = sum(r.status is RecordStatus.INFEASIBLE_BY_BOUNDS for r in eng.solves)
        if m:
            # No solver ran on these: the encoder's interval bounds alone made the body false.
            out += (f" ({m} infeasibilit{'ies' if m > 1 else 'y'} found from the variables' bounds by the"
                    f" encoder, with no solver to confirm {'them' if m > 1 else 'it'})")
    return out


def _kinds(spec: C.Spec, names: tuple[str, ...]) -> list[C.QuantifierKind]:
    return [spec.prefix[spec.trace_names.index(n)].kind for n in names]


def _arrays(spec: C.Spec, witness: dict[int, Trace]):
    """``(names, inputs, states)`` of the witness traces in prefix order (arrays None when there are none)."""
    positions = sorted(witness)
    names = tuple(spec.prefix[q].name for q in positions)
    if not positions:
        return names, None, None
    inputs, _, states = stack(witness[q] for q in positions)
    return names, inputs, states


def _timings(spec: C.Spec, engine: Cegis, total: float) -> dict:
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


def _body_robustness(spec: C.Spec, witness: dict[int, Trace]) -> float | None:
    """The body's robustness on the witness traces, when every position is known."""
    if set(witness) != set(range(len(spec.prefix))):
        return None
    sig = [witness[q].states[None] for q in range(len(spec.prefix))]
    assert spec.body is not None  # synthesise and verify refuse a spec without a formula first
    return float(monitor_robustness(spec.body, sig)[0, 0])


def _vacuity(spec: C.Spec, blocks: list[Block], witness: dict[int, Trace]) -> tuple[str, ...]:
    """Vacuity warnings judged on the first block's traces (the others depend on choices made later)."""
    first = set(blocks[0].positions) if len(blocks) > 1 else set(witness)
    assert spec.body is not None  # synthesise and verify refuse a spec without a formula first
    return tuple(vacuous_implications(spec.body, {q: t.states for q, t in witness.items() if q in first}))
