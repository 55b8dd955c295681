"""SolvePlan: input sequences for the decision traces that jointly satisfy the body.

Linear dynamics and affine predicates are solved exactly in two phases:

1. maximise one margin shared by every atom row.  Its optimum is the best
   achievable robustness, so ``max < 0`` proves the formula infeasible and
   ``max > 0`` gives a plan;
2. if the spec has an objective (or equality atoms, whose tolerance caps the
   shared margin), solve again for the objective with the shared margin held
   at ``min(margin_floor(min_robustness), rho)``, ``rho`` the phase-1 optimum:
   the objective over every plan that holds (by at least ``min_robustness``).

Nonlinear dynamics or predicates go through sequential linearisation around
the true rollout of the current inputs, with a trust region on the inputs,
accepting a step only when the true robustness (or, once feasible, the true
cost) improves; once a plan is known, its objective steps hold the margins at
``max(rho / 2, margin_floor(min_robustness))``, ``rho`` the current plan's true
robustness, a reserve against the linearisation error.

Several decision traces with a guard ``G[lo, hi](P -> Q)`` on the first one
(the seed's case studies) are planned *leader first* (:meth:`Planner.by_leader`):
the first trace alone, then the others tied to its columns up to the branch or on
the body restricted to its premise times (:mod:`.restrict`).

Every plan is re-simulated on the true dynamics and re-checked by the
monitor before it is returned; a plan that fails that check is never a witness.
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from dataclasses import dataclass
from fractions import Fraction
from typing import cast

import numpy as np

from .. import core as C
from .. import tolerances
from ..tolerances import margin_floor
from ..core.expr import derivative, linear_form, variables
from ..core.walk import atoms, rename_trace
from ..errors import SolverError
from ..semantics.monitor import robustness as monitor_robustness
from ..semantics.plans import judge
from ..semantics.simulate import discrete_affine_model, rollout
from ..semantics.traces import outside_state_bounds, snap_inputs, stack
from .backends import Hint, MILPResult, SolverBackend, SolveStatus
from .encode import EXACT, Encoding, Linearised, Margins, Mode, Reference, Relaxed, RelaxationError, encode, formula_is_affine
from .encode.relax import refine
from .limits import Limits, stop_requested
from .problem import Decision, Fixed, Instance, Judged, Problem, Tie
from .restrict import Guard, conjuncts, equal_to, guards, premise_times, restrict
from .symmetry import symmetric
from .progress import Event, emit
from .answer import Answer, SolveRecord
from .verdict import RecordStatus, Truth

EPS = tolerances.MARGIN  # margins closer to zero than this are boundary cases, not verdicts
INITIAL_TRUST = 0.25  # initial trust-region half-width, as a fraction of each input's (and state's) range
# The trust region's ratio test (actual over predicted improvement, on the true dynamics): below
# SHRINK_BELOW the region halves, above GROW_ABOVE it doubles (up to the whole range); the
# linearisation gives up when it is below SMALLEST_TRUST of every range.
SHRINK_BELOW = 0.25
GROW_ABOVE = 0.75
SMALLEST_TRUST = 1e-4
# A step is accepted only for a true improvement above MIN_GAIN (below, it is rounding); a
# predicted improvement below MIN_PREDICTED makes the ratio a sign test.
MIN_GAIN = 1e-9
MIN_PREDICTED = 1e-12
# How much each linearised step asks before it stops early (it needs a good step, not the
# optimum of its model): the objective predicted STEP_COST_CUT lower (relative), within an
# absolute gap of STEP_COST_GAP, or a robustness gap of STEP_ROBUSTNESS_GAP (relative).
STEP_COST_CUT = 1e-2
STEP_COST_GAP = 1e-3
STEP_ROBUSTNESS_GAP = 1e-2
# While no plan is known, a linearised step's MILP explores at most STEP_NODES branch-and-bound
# nodes (fewer than the spec's node_limit): it needs a step that the ratio test accepts, and
# its incumbent after a few nodes is one as often as its optimum is. Measured on 4-anonymity
# (docs/performance.md): where a step cannot reach a plan in its trust region, the full node
# limit spent 1,000 nodes and 4-9 s per step improving an incumbent the next step replaces.
STEP_NODES = 30
# Converged once two accepted steps running improve by less than CONVERGED (relative).
CONVERGED = 1e-3
# A linearisation without a plan stops when, STALL_STEPS steps running, its MILP's own bound on
# the margin is less than STALL_FRACTION of the way from the current robustness to a plan: at that
# rate the iteration budget is not going to reach one (a local optimum below a plan's robustness).
STALL_FRACTION = 0.01
STALL_STEPS = 3
RELAX_REFINEMENTS = 10  # splits of a relaxation before it gives up
RELAX_CAP = tolerances.ANY_SOLUTION_CAP  # a relaxation asks for any solution (feasibility), not the most robust one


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
class _Pending:
    """A solve whose record is written once what became of its solution is known."""

    phase: str
    enc: Encoding
    res: MILPResult
    encode_seconds: float
    by_bounds: bool  # the encoder found the body false from the bounds alone: nothing was solved


def _nonlinear_states(system: C.System) -> np.ndarray:
    """Which states the one-step map depends on nonlinearly (their linearisation needs a trust region)."""
    nx = len(system.states)
    out = np.zeros(nx, dtype=bool)
    for f in system.update:
        for j in range(nx):
            for v in variables(derivative(f, C.Var("x", j))):
                if v.kind == "x":
                    out[v.index] = True
        for k in range(len(system.inputs)):
            for v in variables(derivative(f, C.Var("u", k))):
                if v.kind == "x":
                    out[v.index] = True
    return out


LATTICE_DENOMINATOR = 2 ** 16  # data on k / 2^16: a positive row value is above EPS and exact in floats
LATTICE_MAGNITUDE = 2.0 ** 30  # integer states within this: sums of such rows stay exact in floats


def _dyadic(v: float) -> bool:
    return bool(np.isfinite(v)) and Fraction(float(v)).denominator <= LATTICE_DENOMINATOR


def on_lattice(problem: Problem) -> bool:
    """Every trace of the problem has integer states and every atom row is ``c . x + d`` with dyadic data.

    Then every row value is a multiple of ``2^-16`` computed exactly in floating point, so
    the monitor's Boolean semantics is the rational one, and a strict row that holds holds
    by at least ``2^-16``, far above the solver's tolerance: a margin of 0 over the strict
    rows (within the tolerance) proves that none of the plans makes them all hold.
    Discrete affine dynamics with integer coefficients, integer inputs (``int`` or a set of
    integers) and an integer initial point keep the states integer.
    """
    sysm = problem.spec.system
    model = discrete_affine_model(sysm)
    if model is None or sysm.time != "discrete":
        return False
    A, B, c = model
    if not all(np.array_equal(m, np.round(m)) for m in (A, B, c)):
        return False
    if not sysm.init.is_point or not all(float(v).is_integer() for v in sysm.init.lo):
        return False
    for u in sysm.inputs:
        if u.domain == "real" or (u.domain == "set" and not all(float(v).is_integer() for v in u.values)):
            return False
    if not all(abs(x.lo) <= LATTICE_MAGNITUDE and abs(x.hi) <= LATTICE_MAGNITUDE for x in sysm.states):
        return False
    for inst in problem.instances:
        for src in inst.sources:
            if isinstance(src, Fixed) and not np.array_equal(src.states, np.round(src.states)):
                return False
    for a in atoms(problem.body):
        for r in a.rows:
            lf = linear_form(r)
            if lf is None or not _dyadic(lf[1]) or not all(_dyadic(v) for v in lf[0].values()):
                return False
    return True


def _num(v: float) -> str:
    """A robustness for a message: six significant digits, and never '-0'."""
    return f"{v + 0.0:.6g}" if abs(v) >= 5e-324 else "0"


def _has_equality(f: C.Formula) -> bool:
    return any(a.kind is C.AtomKind.EQUAL for a in atoms(f))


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
    traces = rollout(spec.system, x0, inputs)
    states = stack(traces)[2]
    first = problem.instances[0].sources
    by_position = {q: traces[s.index] for q, s in enumerate(first) if isinstance(s, Decision)}
    known = {q: s.states for q, s in enumerate(first) if isinstance(s, Fixed)}
    j = judge(spec.system, problem.body, problem.objective, traces,
              (inst.signals(states) for inst in problem.instances), by_position, known)
    return Judged(traces, j.robustness, j.satisfied, j.cost)


def _stopped(res: MILPResult, what: str) -> str:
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

    # ------------------------------------------------------------ sound relaxation
    def relaxed(self) -> Answer | None:
        """Decide a nonlinear problem on a sound relaxation of its dynamics; None when that decides nothing.

        Infeasible there means that no plan exists (a proof, confirmed like any exact
        infeasibility). A relaxed solution whose inputs satisfy the body on the true dynamics
        is a plan. Otherwise the loosest node is split at the solution (:func:`relax.refine`)
        and the MILP solved again, up to ``RELAX_REFINEMENTS`` times.
        """
        problem = self.problem
        if problem.ties or not formula_is_affine(problem.body):
            self.relax_note = "the sound relaxation needs affine predicates"
            return None
        splits: dict = {}
        for r in range(RELAX_REFINEMENTS + 1):
            if r and self.limits.stop_reason() is not None:
                self.relax_note = self.limits.stop_reason()
                return None
            try:
                step = self._solve(f"relaxation {r}", mode=Relaxed(splits), cuts=True,
                                   margins=Margins("shared", 0.0, cap=RELAX_CAP), phase_one=True)
            except RelaxationError as exc:
                self.solves.append(SolveRecord(phase="relaxation", status=RecordStatus.NOT_BUILT, seconds=0.0,
                                               encode_seconds=0.0, size={}, note=str(exc)))
                self.relax_note = str(exc)
                return None
            res = step.res
            if res.status is SolveStatus.INFEASIBLE:
                self._record(step)
                why = "after 1 refinement" if r == 1 else f"after {r} refinements"
                return self._out(Truth.UNSAT, True,
                                 f"infeasible: proved on a sound relaxation of the nonlinear dynamics ({why})",
                                 refinements=r)
            if not res.has_solution:
                self._record(step)
                self.relax_note = _stopped(res, "the sound relaxation's MILP stopped")
                return None
            cand, t_val = self._evaluate(step)
            self._record(step, cand, t_val)
            self.relaxed_inputs = cand.inputs
            if self._good(cand):
                return self._out(Truth.SAT, True, "plan found (the relaxation's solution, validated on the"
                                                         " true dynamics)", cand, refinements=r)
            assert res.x is not None  # has_solution, checked above
            nxt = refine(step.enc.nodes, res.x, splits)
            if nxt is None:
                # Every node is tight at the solution: it is a true trajectory up to the rows'
                # tolerance, which satisfies the body only at margin 0 (a boundary case).
                self.relax_note = (f"the sound relaxation's solution is a true trajectory up to its tolerance, with"
                                   f" robustness {_num(cand.robustness)}: a boundary case, not decided")
                return None
            splits = nxt
        self.relax_note = (f"the sound relaxation stayed feasible after {RELAX_REFINEMENTS} refinements, with no"
                           " true solution found")
        return None

    # ------------------------------------------------------------ solving and recording
    def _solve(self, phase: str, hint: Hint | None = None, carry: Carry | None = None, *, mode: Mode = EXACT,
               nodes: int | None = None, **kw) -> _Pending:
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
            return _Pending(phase, enc, res, t_enc, by_bounds=False)
        if enc.infeasible:
            res = MILPResult(SolveStatus.INFEASIBLE, None, None, None, None, 0.0, enc.infeasible, 0)
            return _Pending(phase, enc, res, t_enc, by_bounds=True)
        stop = self.limits.stop_reason()
        if stop is not None:  # the run's budget is spent or a stop was asked for: no more solving
            status = SolveStatus.INTERRUPTED if stop_requested() else SolveStatus.TIME_LIMIT
            return _Pending(phase, enc, MILPResult(status, None, None, None, None, 0.0, stop, None), t_enc,
                            by_bounds=False)
        emit(Event("start", phase))
        # A linearised step's MILP proves nothing (its 'infeasible' only shrinks the trust region):
        # it goes to the solver as it is, which drops its tiny coefficients itself. An exact MILP's
        # infeasibility is a proof, so it gets the solver form that drops them soundly. (Widening
        # the linearised steps' rows by ~1e-15 sent pre_opacity_visit down another path: 74 MILPs, not 12.)
        limits = self.limits
        if nodes is not None and (limits.node_limit is None or nodes < limits.node_limit):
            limits = dataclasses.replace(limits, node_limit=nodes)
        return _Pending(phase, enc, self._backend_solve(enc, hint, exact=mode.proves, limits=limits), t_enc,
                        by_bounds=False)

    def _backend_solve(self, enc: Encoding, hint: Hint | None, *, exact: bool = True,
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

    def _evaluate(self, pending: _Pending) -> tuple[Judged, float]:
        """The candidate of a solution, and the seconds its decoding, re-simulation and check took."""
        t0 = time.perf_counter()
        assert pending.res.x is not None  # only solves with a solution are evaluated
        cand = evaluate_plan(self.problem, *pending.enc.decode(pending.res.x))
        return cand, time.perf_counter() - t0

    def _record(self, pending: _Pending, cand: Judged | None = None, validate_seconds: float = 0.0, *,
                accepted: bool | None = None, note: str | None = None) -> None:
        enc, res = pending.enc, pending.res
        if pending.by_bounds:
            assert enc.infeasible is not None  # by_bounds: the encoder said why (Planner._solve)
            rec = SolveRecord(phase=pending.phase, status=RecordStatus.INFEASIBLE_BY_BOUNDS, seconds=0.0,
                              encode_seconds=pending.encode_seconds, size=enc.milp.size(), accepted=accepted,
                              note=enc.infeasible if note is None else note)
        else:
            rec = SolveRecord(phase=pending.phase, status=RecordStatus.of(res.status), seconds=res.seconds,
                              encode_seconds=pending.encode_seconds, size=enc.milp.size(), value=res.objective,
                              true_robustness=None if cand is None else cand.robustness, accepted=accepted,
                              note=note or "", big_m=enc.milp.big_m, validate_seconds=validate_seconds,
                              nodes=res.nodes)
        self.solves.append(rec)
        if cand is not None:
            emit(Event("solve", rec.phase, cand.robustness, rec.seconds))

    def _out(self, truth: Truth, exact: bool, message: str, cand: Judged | None = None,
             linearised: bool = False, optimal: bool = False, boundary: bool = False,
             refinements: int | None = None, solution: _Pending | None = None) -> Answer:
        """The answer; ``solution``: the exact solve ``cand`` was read from (for a related problem's start)."""
        sol = None if solution is None or solution.res.x is None else (solution.enc, solution.res.x)
        return Answer(truth=truth, exact=exact, reasons=(message,), judged=cand, solves=tuple(self.solves),
                      linearised=linearised, big_m=self.big_m, optimal=optimal, boundary=boundary,
                      refinements=refinements, solution=sol)

    def _good(self, cand: Judged) -> bool:
        """A plan: it satisfies the body with positive robustness, at least ``min_robustness``."""
        return cand.satisfied and cand.robustness > 0 and cand.robustness >= self.problem.min_robustness

    # ------------------------------------------------------------ linear
    def linear(self) -> Answer:
        T = Truth
        want = self.problem.min_robustness
        cap = self.problem.margin_cap
        if cap is not None:
            cap = max(cap, margin_floor(want))  # a plan reaching the cap must still reach the floor
        # A margin of at least 0: rows that cannot reach 0 within the bounds are pruned at
        # encoding time, and an infeasible MILP proves that no plan has robustness >= 0.
        first = self._solve("max robustness", carry=self.carry, margins=Margins("shared", 0.0, cap=cap),
                            phase_one=True)
        res = first.res
        if res.status is SolveStatus.INFEASIBLE:
            self._record(first)
            why = first.enc.infeasible or "no plan reaches robustness 0 (the MILP is infeasible)"
            return self._out(T.UNSAT, True, f"infeasible: {why}")
        if not res.has_solution:
            self._record(first)
            why = _stopped(res, "the solver stopped")
            return self._out(T.UNKNOWN, False, why)
        assert res.objective is not None  # a solution comes with its objective
        rho = -res.objective
        bound = -res.bound if res.bound is not None else None
        optimal = res.status is SolveStatus.OPTIMAL
        if optimal and rho < -EPS and (bound is None or bound < -EPS):
            self._record(first)
            return self._out(T.UNSAT, True, f"infeasible: the best achievable robustness is {rho:.6g} < 0")
        if want > 0 and rho < want:
            # The solver's optimum is below the floor; a proof needs it below by more than its
            # tolerance (a floor at the optimum may come back a rounding below it).
            cand, t_val = self._evaluate(first)
            self._record(first, cand, t_val)
            if self._good(cand):
                return self._out(T.SAT, True, "plan found", cand,
                                 optimal=optimal and self.problem.objective is not None
                                 and not self._needs_second_phase(), solution=first)
            if optimal and (bound is None or bound < want - EPS * max(1.0, want)):
                return self._out(T.UNSAT, True,
                                 f"infeasible: no plan has robustness {_num(want)} (option min_robustness);"
                                 f" the best achievable is {_num(rho)}")
            return self._out(T.UNKNOWN, False,
                             f"no plan with robustness {_num(want)} (option min_robustness) found: the best"
                             f" the solver reached is {_num(rho)} ({res.status.value})")
        if rho <= EPS:
            if optimal:
                # Robustness 0 at best: a plan may still satisfy the Boolean semantics (non-strict
                # predicates holding with equality); the monitor decides for this candidate, and
                # otherwise the Boolean semantics is solved for (:meth:`boundary`).
                cand, t_val = self._evaluate(first)
                self._record(first, cand, t_val)
                if cand.satisfied:
                    return self._boundary_plan(cand, first)
                return self.boundary(cand, rho, first)
            self._record(first)
            return self._out(T.UNKNOWN, False,
                             f"no plan with positive robustness found before the solver stopped ({res.status.value})")
        best, t_val = self._evaluate(first)
        self._record(first, best, t_val)
        best_solve = first
        # Phase 1 is the whole answer for 'maximize robustness': its margin is the body's robustness.
        optimum = optimal and self.problem.objective is not None
        if self._needs_second_phase():
            # Phase 2: the objective, over the plans whose robustness (one margin shared by every
            # row, equalities included: the body's robustness) is at least the floor.
            floor = min(margin_floor(want), rho)
            second = self._solve("objective", margins=Margins("shared", floor), phase_one=False)
            optimum = False
            if second.res.has_solution:
                cand2, t_val = self._evaluate(second)
                kept = self._good(cand2)
                self._record(second, cand2, t_val, note="" if kept else "plan failed validation; kept the phase-1 plan")
                if kept:
                    best, best_solve = cand2, second
                    optimum = second.res.status is SolveStatus.OPTIMAL
            else:
                self._record(second)
        if not self._good(best):
            return self._out(T.UNKNOWN, False,
                             f"the solver's plan does not satisfy the formula on the true dynamics"
                             f" (true robustness {best.robustness:.3g})")
        return self._out(T.SAT, True, "plan found", best, optimal=optimum, solution=best_solve)

    def _boundary_plan(self, cand: Judged, solution: _Pending) -> Answer:
        return self._out(Truth.SAT, True,
                         "plan found, but with robustness 0: it satisfies the formula only on a boundary"
                         " (an arbitrarily small perturbation can break it)", cand,
                         optimal=self.problem.objective is not None and not self._needs_second_phase(),
                         solution=solution)

    def boundary(self, cand: Judged, rho: float, first: _Pending) -> Answer:
        """Decide a body whose best robustness is 0 with its Boolean semantics.

        Non-strict rows must be ``>= 0`` and strict ones ``> 0``: the MILP holds the non-strict
        rows at margin 0 and maximises one margin over the strict rows (``Margins("boolean")``).
        A positive maximum gives a plan. A maximum of 0 proves that none exists only where
        every row value lies on a lattice whose positive points are above the solver's
        tolerance (:func:`on_lattice`); elsewhere the answer is unknown (boundary).
        ``cand`` is the phase-1 plan (of the solve ``first``), kept as the best candidate.
        """
        T = Truth
        lattice = on_lattice(self.problem)
        step = self._solve("boolean semantics (strict predicates > 0)", margins=Margins("boolean", 0.0),
                           phase_one=True)
        res = step.res
        if res.has_solution and -cast(float, res.objective) > EPS:  # has_solution: the objective is set
            plan, t_val = self._evaluate(step)
            self._record(step, plan, t_val)
            if plan.satisfied and self.problem.min_robustness == 0:
                return self._boundary_plan(plan, step)
            return self._out(T.UNKNOWN, False, "the best achievable robustness is 0, and the plan of the Boolean"
                                               " semantics failed validation on the true dynamics", cand,
                             boundary=True, solution=first)
        self._record(step)
        if res.status is SolveStatus.INFEASIBLE:
            # Not even a margin of 0 on the strict rows (those over known traces only taken at
            # their value): no plan makes every predicate hold as written.
            return self._out(T.UNSAT, True, "infeasible: the best achievable robustness is 0, and no plan"
                                                 " makes every strict predicate hold")
        if lattice and res.status is SolveStatus.OPTIMAL:
            return self._out(T.UNSAT, True, "infeasible: the best achievable robustness is 0, and no plan"
                                                 " makes every strict predicate hold (decided exactly on the"
                                                 " lattice of this integer system)")
        return self._out(T.UNKNOWN, False,
                         f"the best achievable robustness is {_num(rho)}: a boundary case, and the Boolean semantics"
                         " cannot be decided exactly here (real-valued states or data)", cand, boundary=True,
                         solution=first)

    # ------------------------------------------------------------ nonlinear
    def nonlinear(self, iterations: int) -> Answer:
        """Sequential linearisation with a trust region on the inputs (ratio test on true values)."""
        T = Truth
        problem = self.problem
        spec, n_dec = problem.spec, problem.n_decision
        sysm = spec.system
        N, nu = spec.horizon, len(sysm.inputs)
        lo = np.array([u.lo for u in sysm.inputs])
        hi = np.array([u.hi for u in sysm.inputs])
        x0 = self._start_state()
        # The middle of each input's range, moved into its domain (an integer, a set's value).
        u = snap_inputs(sysm, np.broadcast_to((lo + hi) / 2, (n_dec, N, nu)))
        if self.start is not None:
            u = np.array(self.start, dtype=float)
        seed = self._seed(iterations, x0) if self.seeding else None
        if seed is not None:
            u = seed
        cur = evaluate_plan(problem, u, np.tile(x0, (n_dec, 1)))
        width = np.where(hi > lo, hi - lo, 1.0)
        s_lo = np.array([x.lo for x in sysm.states])
        s_hi = np.array([x.hi for x in sysm.states])
        s_width = np.where(np.isfinite(s_hi - s_lo) & (s_hi > s_lo), s_hi - s_lo, 1.0)
        curved = _nonlinear_states(sysm)
        radius = INITIAL_TRUST * width
        feasible = self._good(cur)
        best = cur if feasible else None
        # Phase "robustness" until the true rollout satisfies the formula; then, if the
        # spec has an objective, phase "objective" keeps it satisfied and lowers the cost.
        optimise_cost = self._needs_second_phase()
        # Equalities cap a shared margin at the tolerance, which leaves the MILP with a flat
        # objective; hold them at half the tolerance and let the other rows' margin move.
        tol = spec.tolerance
        sqp_margins = Margins("split", None, tol / 2) if _has_equality(problem.body) and tol else Margins("shared")
        # 'maximize robustness' keeps improving robustness after the first feasible plan.
        more_robust = problem.objective is not None and not optimise_cost
        small_steps = rejected = stalled = 0
        restarted = False  # once: a reference inside the state bounds replaced one outside them
        last_x = None
        if feasible and not (optimise_cost or more_robust):
            iterations = 0  # the start is already a plan, and any plan will do
        for it in range(iterations):
            if self.limits.stop_reason() is not None:
                break  # the run's budget is spent: keep what is in hand
            factor = radius / width
            s_rad = np.where(curved | self.position_trust, factor.max(initial=INITIAL_TRUST) * s_width, np.inf)
            u_rad = radius
            if self.frozen:
                u_rad = np.broadcast_to(radius, cur.inputs.shape).copy()
                u_rad[:, :self.frozen] = 0.0
            ref = Reference(cur.states, cur.inputs, u_rad, s_rad)
            cost_phase = feasible and optimise_cost
            # A linearised step needs a good step, not the optimum of its model: it starts from the
            # last accepted solution, stops at an absolute gap relative to where it stands, and at
            # the first solution the model predicts to satisfy the body (while no plan is known) or
            # to lower the cost by 1% (once one is).
            if cost_phase:
                assert cur.cost is not None  # the cost phase has an objective, which gives every candidate a cost
                floor = max(cur.robustness / 2, margin_floor(problem.min_robustness))
                scale = max(abs(cur.cost), EPS)
                hint = Hint(last_x, cur.cost - STEP_COST_CUT * scale, STEP_COST_GAP * scale, light=self.light_steps)
                step = self._solve(f"linearised {it + 1} (objective)", hint, mode=Linearised(ref),
                                   margins=Margins("split", floor, floor), phase_one=False)
            else:
                # While no plan is known, the step may stop at the first solution predicted to reach
                # the margin floor (the objective is the margin negated). Asking it to clear the floor
                # by the last step's linearisation error as well was measured: 3-anonymity took 2.7x
                # the CPU, and no failing pre-opacity start was rescued.
                target = None if feasible else -margin_floor(problem.min_robustness)
                hint = Hint(last_x, target, max(STEP_ROBUSTNESS_GAP * abs(cur.robustness), EPS), light=self.light_steps)
                step = self._solve(f"linearised {it + 1}", hint, mode=Linearised(ref), margins=sqp_margins, phase_one=True,
                                   nodes=None if feasible else STEP_NODES)
            res = step.res
            if not res.has_solution:
                if not (feasible or restarted) and outside_state_bounds(sysm, cur.states).any():
                    # The reference leaves the state bounds and no step in its trust region gets back
                    # inside them (mid-range inputs over a long horizon drive the unicycle out of its
                    # box): a smaller region cannot help, a reference inside the bounds can.
                    inside = self._inside_start(cur.x0)
                    if inside is not None:
                        restarted = True
                        self._record(step, accepted=False, note="no solution of the linearisation around a"
                                     " reference that leaves the state bounds; restarted from constant inputs"
                                     " that keep them")
                        cur, last_x = inside, None
                        continue
                self._record(step, accepted=False, note="no solution of the linearisation; trust region shrunk")
                radius = radius / 2
                if np.all(radius < SMALLEST_TRUST * width):
                    break
                continue
            assert res.objective is not None  # a solution comes with its objective
            if not feasible:
                # How far the model could go at best (its bound, not its incumbent), against the way to a plan.
                bound = res.bound if res.bound is not None else (
                    res.objective if res.status is SolveStatus.OPTIMAL else None)
                # The way to a plan ends at the margin floor, not at min_robustness: a rollout a hair
                # below 0 whose model cannot rise above it is stuck, not almost there. A model whose
                # best margin is the boundary itself (0, within EPS) for any step in the trust region
                # is held there by the formula (two atoms that cancel, say), not by the region: it
                # is stuck too, however far the true rollout still is from it.
                floor = margin_floor(problem.min_robustness)
                way = floor - cur.robustness
                stuck = bound is not None and way > EPS and (
                    -bound - cur.robustness < STALL_FRACTION * way
                    or problem.min_robustness - EPS <= -bound < floor)
                stalled = stalled + 1 if stuck else 0
            new, t_val = self._evaluate(step)
            if cost_phase:
                ok = self._good(new) and new.cost is not None
                assert cur.cost is not None  # the cost phase has an objective, which gives every candidate a cost
                actual = (cur.cost - cast(float, new.cost)) if ok else -np.inf  # ok: new.cost is not None
                predicted = cur.cost - res.objective
            else:
                actual = new.robustness - cur.robustness
                predicted = -res.objective - cur.robustness
            ratio = actual / predicted if predicted > MIN_PREDICTED else (1.0 if actual > 0 else -1.0)
            # Once a plan is known, a step must keep one: a more robust rollout that is not a
            # trace of the system (it leaves the state bounds) is no progress.
            accepted = actual > MIN_GAIN and (not feasible or self._good(new))
            if not accepted and ratio > SHRINK_BELOW:
                ratio = 0.0  # a rejected step shrinks the trust region
            self._record(step, new, t_val, accepted=accepted)
            rejected = 0 if accepted else rejected + 1
            if accepted:
                cur = new
                last_x = res.x
            # Trust the model more where it predicted well, less where it did not.
            if ratio < SHRINK_BELOW:
                radius = radius / 2
            elif ratio > GROW_ABOVE:
                radius = np.minimum(radius * 2, width)
            if self._good(cur):
                if not feasible:
                    feasible = True
                    best = cur
                    if not (optimise_cost or more_robust):
                        break
                    continue
                assert best is not None  # set when feasible became true
                if cost_phase:
                    assert cur.cost is not None  # the cost phase has an objective, which gives every candidate a cost
                    if best.cost is None or cur.cost < best.cost:
                        best = cur
                    scale = max(abs(cur.cost), MIN_GAIN)
                elif cur.robustness > best.robustness:
                    best = cur
                    scale = max(abs(cur.robustness), MIN_GAIN)
                else:
                    scale = 1.0
                if accepted:
                    small_steps = small_steps + 1 if actual / scale < CONVERGED else 0
                # Converged: improvements have become negligible, or the model failed twice in a row
                # (its trust region is then a quarter of what it was; the plan in hand is kept).
                if small_steps >= 2 or rejected >= 2:
                    break
            elif stalled >= STALL_STEPS:
                break
            if np.all(radius < SMALLEST_TRUST * width):
                break
        if best is not None:
            return self._out(T.SAT, True, "plan found by sequential linearisation", best, linearised=True)
        if stalled >= STALL_STEPS:
            return self._out(T.UNKNOWN, False,
                             f"no plan found: for {STALL_STEPS} linearisation steps running the model could not go"
                             f" {STALL_FRACTION:.0%} of the way to a plan (stalled at true robustness"
                             f" {cur.robustness:.3g}); this is not a proof of infeasibility", cur, linearised=True)
        return self._out(T.UNKNOWN, False,
                         f"no plan found in {iterations} linearisation iterations (best true robustness"
                         f" {cur.robustness:.3g}); this is not a proof of infeasibility", cur, linearised=True)

    # ------------------------------------------------------------ leader first
    def by_leader(self, iterations: int) -> Answer | None:
        """Leader first, then the others; None when the body has no guard on the leader.

        1. plan the first decision trace (the leader) on its own conjuncts;
        2. read off its rollout the premise times ``S`` of each guard ``G[lo, hi](P -> Q)`` whose
           premise mentions the leader only;
        3. linearise the joint problem from the leader's plan, in one of these ways:
           *tied*: each companion that ``Q`` makes equal to the leader and whose own task the
           leader's plan already does shares the leader's columns up to the first premise time
           (:class:`Tie`), on the original body, and starts after it on the first constant input
           (best ranked first) from which its branch alone gives a plan (then on the next such);
           *restricted*: each guard becomes ``Q`` at its premise times and ``not P`` at the
           others (:mod:`.restrict`), and the step-acceptance merit is that restricted body's.
           The last premise time alone is tried first: it leaves one branch time, and the
           leader is re-planned to keep its premise false before it, starting from its first
           plan (which does its task and breaks only those premises; from constant inputs the
           re-plan took up to 5 of 3-anonymity's 8.5 CPU s), from constant inputs only when that
           gives no plan, and once for the symmetric and the plain attempt;
           *joint*: the original body, from the leader's plan;
        4. validate the plan against the *original* body; on failure, try the next way;
        5. when no way plans, steps 2-4 once more from a robust plan of the leader (its task
           alone, ``maximize robustness``): another premise point and heading for the companions.

        Ties and the restriction are restrictions: every plan they give is a plan of the body.
        """
        problem = self.problem
        if problem.n_decision < 2 or len(problem.instances) != 1:
            return None
        src = problem.instances[0].sources
        leader = next(q for q, s in enumerate(src) if s == Decision(0))
        gs = guards(problem.body, leader)
        own = [g for g in conjuncts(problem.body) if C.traces_used(g) == {leader}]
        if not gs or not own:
            return None
        first = self._plan_alone(leader, own, iterations, "leader")
        if first is None or any(premise_times(g, leader, first.states[0]) is None for g in gs):
            return None
        got = self._from_leader(first, gs, leader, iterations, "")
        if isinstance(got, Answer):
            return got
        best = got
        if self.limits.stop_reason() is None:
            # Every way failed from the leader's first plan. A plan of the leader's task alone as
            # robust as the linearisation makes it (deep inside its regions, not on their edges) is
            # a different leader, and the ways are tried once more from it: where the first plan
            # fixed a premise point or a heading that leaves a companion no way out (pre-opacity's
            # companion unable to turn off to A5 in four steps), this one may not (it did not on two
            # pre-opacity starts of the acceptance runs).
            robust = self._plan_alone(leader, own, iterations, "robust leader", robust=True)
            if robust is not None:
                again = self._from_leader(robust, gs, leader, iterations, "robust leader, ")
                if isinstance(again, Answer):
                    return again
                if again is not None and (best is None or again.robustness > best.robustness):
                    best = again
        rob = f" (best true robustness {best.robustness:.3g})" if best is not None else ""
        return self._out(Truth.UNKNOWN, False,
                         f"no plan found with the leader first{rob}; this is not a proof of infeasibility", best,
                         linearised=True)

    def _from_leader(self, first: Judged, gs: tuple[Guard, ...], leader: int, iterations: int,
                     label: str) -> Answer | Judged | None:
        """Steps 2-4 of :meth:`by_leader` from the leader's plan ``first``: a plan, or the most robust candidate reached."""
        problem = self.problem
        src = problem.instances[0].sources
        times = {g.conjunct: premise_times(g, leader, first.states[0]) for g in gs}
        if any(t is None for t in times.values()):
            return None
        ties = self._ties(gs, times, leader)
        last_only = {k: ts[-1:] for k, ts in times.items()}  # type: ignore[index]  # no None: returned above
        # Each restriction is tried first with its interchangeable companions met in one order only
        # (:mod:`.symmetry`), when that removes anything; then as it is.
        restricted_ways = [(w, t) for t in [last_only] + ([times] if last_only != times else [])
                           for w in ("symmetric", "restricted")]
        # (name, premise times of the restriction or None, ties, which branch start of the tied traces)
        attempts: list[tuple[str, dict | None, tuple[Tie, ...], int]]
        untied: tuple[Tie, ...] = ()
        if ties:
            attempts = [("tied", None, ties, 0), ("tied", None, ties, 1), ("joint", None, untied, 0)]
            attempts += [(w, t, untied, 0) for w, t in restricted_ways]
        else:
            attempts = [(w, t, untied, 0) for w, t in restricted_ways] + [("joint", None, untied, 0)]
        best: Judged | None = None
        following: dict[int, int] = {}  # per tied trace, the branch start after the one last used
        replanned: dict[frozenset, Judged | None] = {}  # the leader re-planned, by its conjuncts
        for n, (name, fixed, ties, rank) in enumerate(attempts, 1):
            if self.limits.stop_reason() is not None:
                break
            lead: Judged | None  # first (not None), or None when the leader finds no plan again
            lead = first
            if fixed is not None:
                body = restrict(problem.body, fixed)
                if name == "symmetric":
                    free = frozenset(q for q, s in enumerate(src) if isinstance(s, Decision) and q != leader)
                    reduced = symmetric(body, free, leader, problem.spec.tolerance or 0.0)
                    if reduced is None:
                        continue
                    body = reduced.body
                if fixed != times:
                    # The leader again, now also keeping its premises false at the other times, from
                    # its first plan (which does its task and breaks only those), once per
                    # restriction: its symmetric and plain attempts share it.
                    mine = [g for g in conjuncts(body) if C.traces_used(g) == {leader}]
                    key = frozenset(mine)
                    if key not in replanned:
                        # From constant inputs when the first plan leads nowhere (its linearisation
                        # can stall where that one does not: a 3-anonymity start, seed 4278347895).
                        again = self._plan_alone(leader, mine, iterations, f"{label}leader {n}", start=first.inputs[0])
                        if again is None:
                            again = self._plan_alone(leader, mine, iterations, f"{label}leader {n} again")
                        replanned[key] = again
                    lead = replanned[key]
                    if lead is None:
                        continue
            else:
                body = problem.body
            start = np.repeat(lead.inputs[:1], problem.n_decision, axis=0)
            companions = [self._companion(body, tie, leader) for tie in ties]
            branches = [self._branch_starts(q, mine, tie, lead, leader) for (q, mine), tie in zip(companions, ties)]
            # The first tied attempt takes the first branch start whose branch alone gives a plan;
            # the second one the next such start (none left: every start was tried, skip it).
            at = [0 if rank == 0 else following.get(tie.trace, 1) for tie in ties]
            if any(k >= len(b) for k, b in zip(at, branches)):
                continue  # no other branch start to try
            for (q, mine), tie, b, k in zip(companions, ties, branches, at):
                start[tie.trace], following[tie.trace] = self._branch_alone(q, mine, tie, lead, leader, b, k,
                                                                            iterations, n, label)
            sub = Planner(dataclasses.replace(problem, body=body, ties=ties), self.limits, self.backend,
                          seeding=False, start=start, position_trust=True, light_steps=fixed is not None)
            out = sub.nonlinear(iterations)
            self.solves.extend(_relabel(rec, f"{label}{name} {n}") for rec in sub.solves)
            self.big_m = sub.big_m
            if out.judged is None:
                continue
            cand = evaluate_plan(problem, out.judged.inputs, out.judged.x0)
            if out.truth is Truth.SAT and self._good(cand):
                how = f"leader first, {name}" + (", from a robust leader plan" if label else "")
                return self._out(Truth.SAT, True, f"plan found by sequential linearisation ({how})", cand,
                                 linearised=True)
            best = cand if best is None or cand.robustness > best.robustness else best
        return best

    def _ties(self, gs, times: dict, leader: int) -> tuple[Tie, ...]:
        """Ties of the decision traces each guard's consequent makes equal to the leader, up to the branch.

        A trace is tied up to the first premise time (the earliest over the guards that relate it
        to the leader; its equality at later premise times stays a row), and only when it has a
        task of its own that the leader's plan already does: a copy of the leader that branches
        off later, as pre-opacity's companion.  Traces with no task of their own, which must
        diverge at the premise times (anonymity's companions), are left untied.
        """
        problem = self.problem
        src = problem.instances[0].sources
        body = problem.body
        lead_key = frozenset(rename_trace(g, leader, -1) for g in conjuncts(body) if C.traces_used(g) == {leader})
        until: dict[int, int] = {}
        for g in gs:
            ts = times[g.conjunct]
            if not ts:
                continue
            end = ts[0]
            for q in equal_to(g.consequent, leader):
                if not isinstance(src[q], Decision):
                    continue
                key = frozenset(rename_trace(c, q, -1) for c in conjuncts(body) if C.traces_used(c) == {q})
                if not key or not key <= lead_key:
                    continue  # no task of its own that the leader's plan does: not a copy of the leader
                until[q] = min(until.get(q, end), end)
        return tuple(Tie(src[q].index, 0, t) for q, t in sorted(until.items()))  # type: ignore[union-attr]  # until: decisions only

    def _companion(self, body: C.Formula, tie: Tie, leader: int) -> tuple[int, list[C.Formula]]:
        """The prefix position of a tied trace, and the conjuncts of ``body`` over it (and the leader) only."""
        src = self.problem.instances[0].sources
        q = next(k for k, s in enumerate(src) if s == Decision(tie.trace))
        return q, [g for g in conjuncts(body) if q in C.traces_used(g) and C.traces_used(g) <= {q, leader}]

    def _branch_starts(self, q: int, mine: list[C.Formula], tie: Tie, lead: Judged,
                       leader: int) -> np.ndarray:
        """First inputs of a tied companion, best first: the leader's up to the branch, then a constant input.

        A copy of the leader would follow it into what the companion must avoid (pre-opacity's
        A4), and a linearisation around the copy cannot leave it: the best of the constant tails
        (each input at its bounds or in the middle), judged by the robustness of the companion's
        conjuncts against the leader's plan, is a start on the right side.
        """
        sysm = self.problem.spec.system
        src = self.problem.instances[0].sources
        u0 = lead.inputs[0]
        if not mine:
            return u0[None]
        levels = [sorted({u.lo, (u.lo + u.hi) / 2, u.hi}) for u in sysm.inputs]
        tails = np.array(list(itertools.product(*levels)), dtype=float)
        cands = np.repeat(u0[None], len(tails), axis=0)
        cands[:, tie.until:] = tails[:, None, :]
        cands = snap_inputs(sysm, cands)
        x0 = np.repeat(lead.x0[:1], len(tails), axis=0)
        states = np.stack([t.states for t in rollout(sysm, x0, cands)])
        f = C.And(tuple(mine)) if len(mine) > 1 else mine[0]
        n = len(src)
        zeros = np.zeros_like(states)
        sig = [states if k == q else (np.repeat(lead.states[:1], len(tails), axis=0) if k == leader else zeros)
               for k in range(n)]
        rob = monitor_robustness(f, sig)[:, 0]
        return cands[np.argsort(-np.where(np.isnan(rob), -np.inf, rob), kind="stable")]

    def _branch_alone(self, q: int, mine: list[C.Formula], tie: Tie, lead: Judged, leader: int,
                      starts: np.ndarray, first: int, iterations: int, n: int,
                      label: str = "") -> tuple[np.ndarray, int]:
        """The companion's branch planned alone against the leader's plan, its shared prefix held fixed.

        A small problem (the companion's columns only, the leader's rows constants) that moves the
        branch start onto its side of what it must avoid before the joint linearisation; whatever
        it reaches is only a start.  ``starts[first:]`` are tried in turn until one gives a plan of
        this problem: from a start on the wrong side the linearisation settles on the boundary of
        what the companion must avoid (pre-opacity's corner of A4, where 'in a destination' and
        'not in A4' trade off exactly and the linearised optimum is 0), and no trust region around
        it reaches the plan on the other side.  Returns the inputs and the index after the start
        that gave a plan (``len(starts)`` when none did; the inputs are then ``starts[first]``'s result).
        """
        if not mine:
            return starts[first], len(starts)
        kept = None
        for k in range(first, len(starts)):
            if self.limits.stop_reason() is not None:
                break
            out = self._alone(q, mine, iterations, f"{label}branch {n}.{k + 1}", known={leader: lead.states[0]},
                              start=starts[k], frozen=tie.until, position_trust=True)
            got = starts[k] if out.judged is None else out.judged.inputs[0]
            if out.truth is Truth.SAT:
                return got, k + 1
            kept = got if kept is None else kept
        return (starts[first] if kept is None else kept), len(starts)

    def _inside_start(self, x0: np.ndarray) -> Judged | None:
        """The best constant inputs (each at a bound or in the middle) whose rollouts stay inside the state bounds.

        Judged by the true robustness of the body, the same inputs for every decision trace; None
        when no such constant input keeps every rollout inside.
        """
        problem = self.problem
        sysm = problem.spec.system
        n_dec, N = problem.n_decision, problem.spec.horizon
        levels = [sorted({u.lo, (u.lo + u.hi) / 2, u.hi}) for u in sysm.inputs]
        best: Judged | None = None
        for level in itertools.product(*levels):
            u = snap_inputs(sysm, np.broadcast_to(np.array(level, dtype=float), (n_dec, N, len(level))).copy())
            cand = evaluate_plan(problem, u, x0)
            if outside_state_bounds(sysm, cand.states).any() or np.isnan(cand.robustness):
                continue
            if best is None or cand.robustness > best.robustness:
                best = cand
        return best

    def _start_state(self) -> np.ndarray:
        """The start of every decision trace: the middle of the initial box, or a point of the initial polytope."""
        sysm = self.problem.spec.system
        x0 = np.array([(a + b) / 2 for a, b in zip(sysm.init.lo, sysm.init.hi)])
        if sysm.init.A:
            p = self.backend.feasible_point(np.array(sysm.init.A), np.array(sysm.init.b), np.array(sysm.init.lo),
                                            np.array(sysm.init.hi))
            x0 = p if p is not None else x0
        return x0

    def _alone(self, position: int, gs: list[C.Formula], iterations: int, label: str, *,
               known: dict[int, np.ndarray] | None = None, start: np.ndarray | None = None,
               frozen: int = 0, position_trust: bool | None = None, robust: bool = False) -> Answer:
        """The trace at prefix ``position`` linearised alone on the conjuncts ``gs``.

        The other positions are ``known`` states (held fixed) or zeros (``gs`` does not mention
        them); ``start`` gives its first inputs, of which the first ``frozen`` steps are kept.
        ``robust``: once a plan is found, keep raising its robustness (``maximize robustness``)
        instead of stopping at the first plan.
        """
        problem = self.problem
        spec = problem.spec
        src = problem.instances[0].sources
        known = known or {}
        dummy = Fixed(np.zeros((spec.horizon + 1, len(spec.system.states))))
        inst = Instance(tuple(Decision(0) if q == position else (Fixed(known[q]) if q in known else dummy)
                              for q in range(len(src))))
        sub = C.And(tuple(gs)) if len(gs) > 1 else gs[0]
        objective = C.Objective((C.ObjectiveTerm(-1.0, C.ObjectiveTermKind.ROBUSTNESS),), sense_was_max=True) \
            if robust else None
        planner = Planner(Problem(spec, sub, 1, (inst,), objective), self.limits, self.backend, seeding=False,
                          start=None if start is None else start[None],
                          position_trust=self.position_trust if position_trust is None else position_trust,
                          frozen=frozen)
        out = planner.nonlinear(iterations)
        self.solves.extend(_relabel(r, label) for r in planner.solves)
        return out

    def _plan_alone(self, position: int, gs: list[C.Formula], iterations: int, label: str, *,
                    start: np.ndarray | None = None, robust: bool = False) -> Judged | None:
        """The trace at prefix ``position`` planned alone on the conjuncts ``gs`` (None: no validated plan)."""
        out = self._alone(position, gs, iterations, label, start=start, robust=robust)
        return out.judged if out.truth is Truth.SAT else None

    def _seed(self, iterations: int, x0: np.ndarray) -> np.ndarray | None:
        """A first reference for several decision traces: each trace's own conjuncts planned alone.

        Linearising the joint problem around constant inputs is poor for a multi-trace body; the
        conjuncts that mention one decision trace only (each trace's task) are planned for that
        trace by itself, and a trace without such conjuncts starts on the first trace's plan
        (companions usually have to stay near it).  The seed is only a reference: the joint
        problem is then linearised around it and its result validated as always.
        """
        problem = self.problem
        if problem.n_decision < 2 or len(problem.instances) != 1:
            return None
        body = problem.body
        conj = body.args if isinstance(body, C.And) else (body,)
        src = problem.instances[0].sources
        own: dict[int, list[C.Formula]] = {}
        for g in conj:
            used = C.traces_used(g)
            decs = {dec.index for q in used if isinstance(dec := src[q], Decision)}
            if len(decs) == 1 and all(isinstance(src[q], Decision) for q in used):
                own.setdefault(next(iter(decs)), []).append(g)
        if not own:
            return None
        spec = problem.spec
        sysm = spec.system
        plans: dict[int, np.ndarray] = {}
        solved: list[tuple[frozenset, np.ndarray]] = []
        for d, gs in sorted(own.items()):
            position = next(q for q in range(len(src)) if src[q] == Decision(d))
            # Conjuncts up to renaming the trace: a trace whose own conjuncts an earlier trace's
            # plan already covers (pre-opacity's companion has the plan's task) starts on that plan.
            key = frozenset(rename_trace(g, position, -1) for g in gs)
            earlier = next((u for k, u in solved if key <= k), None)
            if earlier is not None:
                plans[d] = earlier
                continue
            out = self._alone(position, gs, iterations, f"seed {d + 1}")
            if out.judged is None:
                continue
            plans[d] = out.judged.inputs[0]
            solved.append((key, plans[d]))
        if not plans:
            return None
        first = plans[min(plans)]
        seed = np.stack([plans.get(d, first) for d in range(problem.n_decision)])
        if 0 not in plans:
            return seed
        # Then the other traces against the first one's plan, held fixed: with the first trace
        # known, the body is a much smaller problem (its premises about that trace are constants).
        fixed0 = Fixed(rollout(sysm, x0[None], seed[:1])[0].states)
        inst = Instance(tuple(fixed0 if s == Decision(0) else (Decision(s.index - 1) if isinstance(s, Decision) else s)
                              for s in src))
        rest = Planner(Problem(spec, body, problem.n_decision - 1, (inst,)), self.limits, self.backend,
                       seeding=False, start=seed[1:])
        out = rest.nonlinear(iterations)
        self.solves.extend(_relabel(r, "seed others") for r in rest.solves)
        if out.judged is not None:
            seed[1:] = out.judged.inputs
        return seed

    def _needs_second_phase(self) -> bool:
        """Whether phase 1 (max of one shared margin, the body's robustness) leaves something to optimise.

        'maximize robustness' is exactly phase 1.
        """
        obj = self.problem.objective
        if obj is None:
            return False
        return not all(t.kind is C.ObjectiveTermKind.ROBUSTNESS and t.formula is None and t.coef < 0
                       for t in obj.terms)


def _relabel(rec: SolveRecord, prefix: str) -> SolveRecord:
    return dataclasses.replace(rec, phase=f"{prefix.rstrip(': ')}: {rec.phase}")


def is_nonlinear(spec: C.Spec, body: C.Formula, objective: C.Objective | None = None) -> bool:
    """True when the dynamics or a predicate row of ``body`` is not affine (planning linearises).

    So is a predicate of an objective's ``robustness(phi)``: its rows are linearised with the body's.
    """
    subs = [t.formula for t in objective.terms if t.formula is not None] if objective is not None else []
    return (discrete_affine_model(spec.system) is None or not formula_is_affine(body)
            or not all(formula_is_affine(f) for f in subs))
