"""SolvePlan's shared session: a problem, its budget and backend, and the solve records of one decision.

The strategies that decide a problem live in :mod:`.strategies` (the exact MILP, the sound
relaxation, the sequential linearisation, leader first), and :mod:`.portfolio` says which
runs, in what order. They share one :class:`Planner`: it encodes and solves a MILP in a
typed mode (:meth:`Planner.solve`), decodes, re-simulates and judges its plan on the true
dynamics (:func:`evaluate_plan`, the monitor's judgement from :mod:`..semantics.plans`),
keeps a record of every solve, and wraps a decision as an :class:`~.answer.Answer`.

Every plan is re-simulated on the true dynamics and re-checked by the
monitor before it is returned; a plan that fails that check is never a witness.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from .. import core as C
from .. import tolerances
from ..errors import SolverError
from ..core.expr import linear_form, piecewise_form
from ..core.walk import atoms
from ..semantics.plans import judge
from ..semantics.simulate import discrete_affine_model, rollout
from ..semantics.traces import stack
from .answer import Answer, SolveRecord
from .backends import Confirmed, Hint, MILPResult, SolverBackend, SolveStatus
from .encode import EXACT, Encoding, Mode, convex, encode, formula_is_affine
from .limits import Limits, stop_requested
from .outcome import NonlinearPart
from .problem import Decision, Fixed, Instance, Judged, Problem, project
from .progress import Event, emit
from .verdict import RecordStatus, Truth

EPS = tolerances.MARGIN  # margins closer to zero than this are boundary cases, not verdicts
# Outer approximation of convex cost terms (Planner._outer_approximation): the loop proves half the
# spec's relative MIP gap (at least OA_MIN_GAP), or an absolute gap of OA_ABS_GAP for a cost near 0
# (HiGHS's own absolute MIP gap is 1e-6), adds a tangent where a solution's epigraph lies more than
# OA_CUT_TOL (relative) below the true value, and stops after OA_MAX_ROUNDS solves
# (OA_STEP_ROUNDS for a linearised step).
OA_MIN_GAP = 1e-9
OA_ABS_GAP = 1e-7
OA_CUT_TOL = 1e-10
OA_MAX_ROUNDS = 200
OA_STEP_ROUNDS = 3


@dataclass(frozen=True, eq=False)
class Carry:
    """A solution of a related MILP to start the first exact solve from: its sections ``keys`` (a partial start).

    CEGIS re-solves with one instance more than the last round: the decision traces and
    instances they share keep their keys (:attr:`Encoding.layout`), and the solver completes
    the start or drops it. A start changes the search, never the answer.
    """

    encoding: Encoding
    x: np.ndarray
    keys: tuple[tuple, ...]


@dataclass(frozen=True)
class Pending:
    """A solve whose record is written once what became of its solution is known."""

    phase: str
    enc: Encoding
    res: MILPResult
    encode_seconds: float
    by_bounds: bool  # the encoder found the body false from the bounds alone: nothing was solved
    # Outer approximation of the convex cost terms (encode/convex.py): the tangent cuts added by
    # the re-solves, and the gap proved between the plan's true cost and the MILP's lower bound.
    cuts: int = 0
    gap: float | None = None
    disagreement: str | None = None  # --confirm: why the second solver does not confirm the optimum



def number(v: float) -> str:
    """A robustness for a message: six significant digits, and never '-0'."""
    return f"{v + 0.0:.6g}" if abs(v) >= 5e-324 else "0"


def instances_of(spec: C.Spec, fixed: dict[int, np.ndarray] | None) -> tuple[int, tuple[Instance, ...]]:
    """The decision-trace count and single instance of an exists-only body with some positions ``fixed``."""
    fixed = fixed or {}
    src: list = []
    d = 0
    for q in range(len(spec.prefix)):
        if q in fixed:
            src.append(Fixed(np.asarray(fixed[q], dtype=float)))
        else:
            src.append(Decision(d))
            d += 1
    return d, (Instance(tuple(src)),)


def evaluate_plan(problem: Problem, inputs: np.ndarray, x0: np.ndarray) -> Judged:
    """True rollouts of the decision inputs and the monitor's verdict over every instance (``semantics.plans``)."""
    spec = problem.spec
    inputs, x0 = project(inputs, x0, problem.pins, problem.shares)
    traces = rollout(spec.system, x0, inputs)
    states = stack(traces)[2]
    first = problem.instances[0].sources
    by_position = {q: traces[s.index] for q, s in enumerate(first) if isinstance(s, Decision)}
    known = {q: s.states for q, s in enumerate(first) if isinstance(s, Fixed)}
    j = judge(spec.system, problem.body, problem.objective, traces,
              (inst.signals(states) for inst in problem.instances), by_position, known, problem.unbounded)
    return Judged(traces, j.robustness, j.satisfied, j.cost)


def no_solution_reason(res: MILPResult, what: str) -> str:
    """Why a solve gave no solution: the disagreement, the numerical trouble with its cause, or the status."""
    if res.status is SolveStatus.DISAGREED:
        return res.message
    if res.status is SolveStatus.NUMERICAL and res.message:
        return f"{what} ({res.status.value}: {res.message})"
    return f"{what} ({res.status.value})"


def checked(milp, res: MILPResult, solver: str) -> MILPResult:
    """``res``, or a solver failure (``NUMERICAL``, no solution) when its solution or objective does not check.

    A solver's claimed solution becomes a plan, a bound or a proof (an optimum below 0 proves
    infeasibility): it must satisfy the rows, bounds and integrality of ``milp`` and its
    objective must be ``c . x + c0`` (:meth:`MILP.check_solution`), or nothing is decided from it.
    """
    if not res.has_solution:
        return res
    why = milp.check_solution(res.x, res.objective)
    if why is None:
        return res
    return MILPResult(SolveStatus.NUMERICAL, None, None, None, None, res.seconds,
                      f"the {solver} solver's answer ({res.status.value}) does not check: {why}", res.nodes)


class Planner:
    """SolvePlan's strategies for one problem under one budget, and what they share.

    Which strategy runs, in what order and with what fallback, is the portfolio's
    (:func:`.portfolio.decide`); each method here is one strategy (``linear``, ``relaxed``,
    ``nonlinear``, ``by_leader``), sharing the budget, the backend and the solve records.
    """

    def __init__(self, problem: Problem, limits: Limits, backend: SolverBackend, *, seeding: bool = True,
                 start: np.ndarray | None = None, position_trust: bool = False, frozen: int = 0,
                 carry: Carry | None = None, light_steps: bool = False):
        self.problem = problem
        self.carry = carry  # a partial start of the first exact MILP (linear dynamics)
        self.frozen = frozen  # the first inputs of the start held fixed (a branch's shared prefix)
        self.position_trust = position_trust  # a trust region on every state, not only the curved ones
        self.light_steps = light_steps  # linearised steps ask the solver for less root work (Hint.light)
        self.limits = limits
        self.backend = backend
        self.seeding = seeding
        self.start = start  # first inputs of the decision traces for the linearisation
        self.solves: list[SolveRecord] = []
        self.big_m = (0.0, 0.0)
        self.relax_note: str | None = ""  # why the sound relaxation decided nothing
        self.relaxed_inputs: np.ndarray | None = None  # the inputs of its last solution

    # ------------------------------------------------------------ solving and recording
    def solve(self, phase: str, hint: Hint | None = None, carry: Carry | None = None, *, mode: Mode = EXACT,
              nodes: int | None = None, **kw) -> Pending:
        t0 = time.perf_counter()
        enc = encode(self.problem, mode=mode, **kw)
        if carry is not None:
            start = enc.start_from(carry.encoding, carry.x, carry.keys)
            if np.isfinite(start).any():
                hint = Hint(start=start)
        t_enc = time.perf_counter() - t0
        self.big_m = enc.milp.big_m
        defect = enc.milp.defect()
        if defect is not None:
            # Nothing non-finite reaches a solver, and no verdict is drawn from such a form
            # (not even the encoder's 'infeasible by bounds': its bounds overflowed too).
            res = MILPResult(SolveStatus.NUMERICAL, None, None, None, None, 0.0, f"not solved: {defect}", None)
            return Pending(phase, enc, res, t_enc, by_bounds=False)
        if enc.infeasible:
            res = MILPResult(SolveStatus.INFEASIBLE, None, None, None, None, 0.0, enc.infeasible, 0)
            return Pending(phase, enc, res, t_enc, by_bounds=True)
        stop = self.limits.stop_reason()
        if stop is not None:  # the run's budget is spent or a stop was asked for: no more solving
            status = SolveStatus.INTERRUPTED if stop_requested() else SolveStatus.TIME_LIMIT
            return Pending(phase, enc, MILPResult(status, None, None, None, None, 0.0, stop, None), t_enc,
                           by_bounds=False)
        emit(Event("start", phase))
        # A linearised step's MILP proves nothing (its 'infeasible' only shrinks the trust region):
        # it goes to the solver as it is, which drops its tiny coefficients itself. An exact MILP's
        # infeasibility is a proof, so it gets the solver form that drops them soundly. (Widening
        # the linearised steps' rows by ~1e-15 sent pre_opacity_visit down another path: 74 MILPs, not 12.)
        limits = self.limits
        if nodes is not None and (limits.node_limit is None or nodes < limits.node_limit):
            limits = dataclasses.replace(limits, node_limit=nodes)
        if enc.convex:
            return self._outer_approximation(phase, enc, hint, limits, t_enc, exact=mode.proves)
        return Pending(phase, enc, self.backend_solve(enc, hint, exact=mode.proves, limits=limits), t_enc,
                       by_bounds=False)

    def _outer_approximation(self, phase: str, enc: Encoding, hint: Hint | None, limits: Limits, t_enc: float, *,
                             exact: bool) -> Pending:
        """Solve a MILP with convex cost terms: re-solve with the tangents at each solution until the gap is proved.

        Every MILP of the loop relaxes the true problem (its cuts are tangents of convex
        functions), so each bound is a lower bound of the true optimum; each solution, its
        epigraph columns raised to the true values (``convex.lift``), is a true solution at its
        true cost. The loop ends when the best true cost is within half the MIP gap of the best
        bound (each MILP solved to a quarter of it): only then is the result ``optimal``. A
        linearised step (``exact`` False) needs a good step, not an optimum: it stops after
        ``OA_STEP_ROUNDS`` rounds.
        """
        terms = enc.convex
        rel = max(limits.mip_gap, OA_MIN_GAP)
        inner = dataclasses.replace(limits, mip_gap=rel / 4)
        milp = enc.milp
        best_x, best, bound = None, np.inf, -np.inf
        cuts, rounds, seconds, nodes = 0, 0, 0.0, 0
        last: MILPResult | None = None
        proved = False
        while True:
            current = dataclasses.replace(enc, milp=milp)
            res = self.backend_solve(current, hint, exact=exact, limits=inner)
            rounds += 1
            seconds += res.seconds
            nodes += res.nodes or 0
            last = res
            if not res.has_solution:
                break
            assert res.x is not None
            x = convex.lift(terms, res.x)
            cost = float(milp.c @ x + milp.c0)
            if cost < best:
                best, best_x = cost, x
            if res.bound is not None and res.status is SolveStatus.OPTIMAL:
                bound = max(bound, float(res.bound))  # optimal within its gap: the bound is the solver's dual bound
            elif res.status is SolveStatus.OPTIMAL and res.objective is not None:
                bound = max(bound, float(res.objective))  # an LP (no bound given): its optimum
            if res.status is SolveStatus.OPTIMAL and best - bound <= max(rel / 2 * abs(best), OA_ABS_GAP):
                proved = True
                break
            new = convex.cuts(terms, res.x, milp.n_vars, OA_CUT_TOL * max(abs(best), 1.0))
            if new is None or (not exact and rounds >= OA_STEP_ROUNDS) or rounds >= OA_MAX_ROUNDS:
                break
            if self.limits.stop_reason() is not None:
                break
            milp = convex.with_rows(milp, *new)
            cuts += new[1].shape[0]
            hint = Hint(start=x) if hint is None else dataclasses.replace(hint, start=x)
        final = dataclasses.replace(enc, milp=milp)
        assert last is not None
        if best_x is None:  # no solution in any round: the first round's answer is the answer
            return Pending(phase, final, last, t_enc, by_bounds=False, cuts=cuts)
        if proved:
            status = SolveStatus.OPTIMAL
        elif last.status in (SolveStatus.TIME_LIMIT, SolveStatus.INTERRUPTED, SolveStatus.TARGET):
            status = last.status
        else:
            status = SolveStatus.FEASIBLE
        # A linearised step's bound is its first-order model's, in its trust region: it proves nothing.
        gap = best - bound if np.isfinite(bound) and exact else None
        res = MILPResult(status, best_x, best, bound if np.isfinite(bound) else None,
                         None if gap is None or best == 0 else gap / abs(best), seconds,
                         f"outer approximation: {rounds} solve(s), {cuts} tangent cut(s)", nodes)
        return Pending(phase, final, checked(milp, res, self.backend.name), t_enc, by_bounds=False, cuts=cuts,
                       gap=gap)

    def confirmed_optimum(self, pending: Pending) -> Pending:
        """``pending``, or under ``--confirm`` its optimum as the second solver sees it.

        An optimal solve of an objective is solved again by the second solver (SCIP), with the
        convex cost terms stated exactly. If it disagrees, the plan stands (it is validated on
        the true dynamics either way) but not its optimality, nor its gap: the status becomes
        ``feasible`` and ``disagreement`` says why.
        """
        res = pending.res
        if not isinstance(self.backend, Confirmed) or res.status is not SolveStatus.OPTIMAL or res.objective is None:
            return pending
        bound = res.bound if res.bound is not None else res.objective
        try:
            milp, terms = pending.enc.milp, pending.enc.convex
            why = self.backend.confirm_optimum(milp, terms, res.objective, bound, self.limits,
                                               lambda x: convex.true_objective(milp, terms, x))
        except SolverError:
            raise
        except Exception as exc:  # noqa: BLE001 - the second solver's own failure is reported, never a verdict
            raise SolverError(f"the {self.backend.second.name} solver failed: {type(exc).__name__}: {exc}") from exc
        if why is None:
            return pending
        return dataclasses.replace(pending, res=dataclasses.replace(res, status=SolveStatus.FEASIBLE),
                                   disagreement=why, gap=None)

    def backend_solve(self, enc: Encoding, hint: Hint | None, *, exact: bool = True,
                      limits: Limits | None = None) -> MILPResult:
        """The backend's answer; anything it raises leaves as the one :class:`SolverError` (not a verdict).

        ``exact``: the MILP is handed over in its solver form (:meth:`MILP.solver_form`), whose
        infeasibility is this MILP's; a linearised step's is handed over as it is. Either way the
        solution is checked against the MILP itself.
        """
        try:
            res = self.backend.solve(enc.milp.solver_form() if exact else enc.milp, limits or self.limits, hint=hint)
        except SolverError:
            raise
        except Exception as exc:  # noqa: BLE001 - a solver's own failure is reported, never a verdict
            raise SolverError(f"the {self.backend.name} solver failed: {type(exc).__name__}: {exc}") from exc
        return checked(enc.milp, res, self.backend.name)

    def evaluate(self, pending: Pending) -> tuple[Judged, float]:
        """The candidate of a solution, and the seconds its decoding, re-simulation and check took."""
        t0 = time.perf_counter()
        assert pending.res.x is not None  # only solves with a solution are evaluated
        cand = evaluate_plan(self.problem, *pending.enc.decode(pending.res.x))
        return cand, time.perf_counter() - t0

    def record(self, pending: Pending, cand: Judged | None = None, validate_seconds: float = 0.0, *,
               accepted: bool | None = None, note: str | None = None) -> None:
        enc, res = pending.enc, pending.res
        if pending.by_bounds:
            assert enc.infeasible is not None  # by_bounds: the encoder said why (Planner.solve)
            rec = SolveRecord(phase=pending.phase, status=RecordStatus.INFEASIBLE_BY_BOUNDS, seconds=0.0,
                              encode_seconds=pending.encode_seconds, size=enc.milp.size(), accepted=accepted,
                              note=enc.infeasible if note is None else note)
        else:
            rec = SolveRecord(phase=pending.phase, status=RecordStatus.of(res.status), seconds=res.seconds,
                              encode_seconds=pending.encode_seconds, size=enc.milp.size(), value=res.objective,
                              true_robustness=None if cand is None else cand.robustness, accepted=accepted,
                              note=note or "", big_m=enc.milp.big_m, validate_seconds=validate_seconds,
                              nodes=res.nodes, cuts=pending.cuts, gap=pending.gap if res.has_solution else None)
        self.solves.append(rec)
        if cand is not None:
            emit(Event("solve", rec.phase, cand.robustness, rec.seconds))

    def answer(self, truth: Truth, exact: bool, message: str, cand: Judged | None = None,
               linearised: bool = False, optimal: bool = False, boundary: bool = False,
               refinements: int | None = None, solution: Pending | None = None, not_optimal: str = "",
               gap: float | None = None) -> Answer:
        """The answer; ``solution``: the exact solve ``cand`` was read from (for a related problem's start)."""
        sol = None if solution is None or solution.res.x is None else (solution.enc, solution.res.x)
        return Answer(truth=truth, exact=exact, reasons=(message,), judged=cand, solves=tuple(self.solves),
                      linearised=linearised, big_m=self.big_m, optimal=optimal, boundary=boundary,
                      refinements=refinements, solution=sol, not_optimal=not_optimal, gap=gap)

    def good(self, cand: Judged) -> bool:
        """A plan: it satisfies the body with positive robustness, at least ``min_robustness``."""
        return cand.satisfied and cand.robustness > 0 and cand.robustness >= self.problem.min_robustness
















    def needs_second_phase(self) -> bool:
        """Whether phase 1 (max of one shared margin, the body's robustness) leaves something to optimise.

        'maximize robustness' is exactly phase 1.
        """
        obj = self.problem.objective
        if obj is None:
            return False
        return not all(t.kind is C.ObjectiveTermKind.ROBUSTNESS and t.formula is None and t.coef < 0
                       for t in obj.terms)


def relabelled(rec: SolveRecord, prefix: str) -> SolveRecord:
    return dataclasses.replace(rec, phase=f"{prefix.rstrip(': ')}: {rec.phase}")


def nonlinear_parts(spec: C.Spec, body: C.Formula, objective: C.Objective | None = None) -> tuple[NonlinearPart, ...]:
    """The updates and predicates that make planning linearise (:func:`is_nonlinear`), in the
    order they are written, each once: the reason a report gives for a linearised encoding."""
    parts: list[NonlinearPart] = []
    system = spec.system
    if discrete_affine_model(system) is None:
        word = "der" if system.time == "continuous" else "next"
        for i, e in enumerate(system.update):
            if linear_form(e) is None:
                span = system.update_spans[i] if i < len(system.update_spans) else None
                parts.append(NonlinearPart(span, f"{word} {system.states[i].name}"))
        if not parts:  # not reached: affine updates give an affine model
            parts.append(NonlinearPart(None, "the dynamics"))
    subs = [t.formula for t in objective.terms if t.formula is not None] if objective is not None else []
    seen: set = set()
    for f in (body, *subs):
        for a in atoms(f):
            key = (a.span, a.label)
            if key not in seen and any(piecewise_form(r) is None for r in a.rows):
                seen.add(key)
                parts.append(NonlinearPart(a.span, f"predicate '{a.label}'"))
    order = {id(p): k for k, p in enumerate(parts)}
    return tuple(sorted(parts, key=lambda p: ((p.span.line, p.span.column) if p.span else (1 << 30, 0), order[id(p)])))


def is_nonlinear(spec: C.Spec, body: C.Formula, objective: C.Objective | None = None) -> bool:
    """True when the dynamics or a predicate row of ``body`` is not affine (planning linearises).

    So is a predicate of an objective's ``robustness(phi)``: its rows are linearised with the body's.
    """
    subs = [t.formula for t in objective.terms if t.formula is not None] if objective is not None else []
    return (discrete_affine_model(spec.system) is None or not formula_is_affine(body)
            or not all(formula_is_affine(f) for f in subs))
