"""SolvePlan: input sequences for the decision traces that jointly satisfy the body.

Linear dynamics and affine predicates are solved exactly in two phases:

1. maximise one margin shared by every atom row.  Its optimum is the best
   achievable robustness, so ``max < 0`` proves the formula infeasible and
   ``max > 0`` gives a plan;
2. if the spec has an objective (or equality atoms, whose tolerance caps the
   shared margin), solve again for the objective with the margins held at
   half the phase-1 optimum.

Nonlinear dynamics or predicates go through sequential linearisation around
the true rollout of the current inputs, with a trust region on the inputs,
accepting a step only when the true robustness (or, once feasible, the true
cost) improves.

Every plan is re-simulated on the true dynamics and re-checked by the
monitor before it is returned; a plan that fails that check is never a witness.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .. import core as C
from ..core.expr import substitute
from ..core.walk import atoms, map_atoms
from .backends.scipy_highs import MILPResult, SolveStatus, solve_milp
from .encode import Encoding, Instance, Margins, Reference, encode
from ..semantics.monitor import robustness as monitor_robustness
from ..semantics.monitor import satisfaction as monitor_satisfaction
from .progress import Event, emit
from ..semantics.simulate import simulate

EPS = 1e-6  # margins closer to zero than this are boundary cases, not verdicts
INITIAL_TRUST = 0.25  # initial trust-region half-width, as a fraction of each input's (and state's) range


def _nonlinear_states(system: C.System) -> np.ndarray:
    """Which states the one-step map depends on nonlinearly (their linearisation needs a trust region)."""
    from ..core.expr import derivative, variables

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


@dataclass
class Candidate:
    """Decision inputs with their true rollouts and true (monitor) robustness."""

    inputs: np.ndarray  # (n_dec, N, nu)
    x0: np.ndarray  # (n_dec, nx)
    traces: np.ndarray  # (n_dec, N+1, nx), simulated on the true dynamics
    robustness: float
    satisfied: bool
    cost: float | None = None


@dataclass
class SolveRecord:
    """One MILP solve, for reports."""

    phase: str
    status: str
    seconds: float
    encode_seconds: float
    size: dict
    value: float | None = None
    true_robustness: float | None = None
    accepted: bool | None = None
    note: str = ""
    big_m: tuple[float, float] = (0.0, 0.0)  # (largest, median) big-M of this MILP
    validate_seconds: float = 0.0  # decoding, re-simulation and the monitor's check of its plan


@dataclass
class PlanOutcome:
    status: Literal["plan", "infeasible", "unknown"]
    how: str  # "proved", "witness", "linearisation", "time limit", ...
    message: str
    candidate: Candidate | None = None
    solves: list[SolveRecord] = field(default_factory=list)
    linearised: bool = False
    big_m: tuple[float, float] = (0.0, 0.0)

    @property
    def milp_size(self) -> dict:
        return self.solves[-1].size if self.solves else {}


def _has_equality(f: C.Formula) -> bool:
    return any(a.kind is C.AtomKind.EQUAL for a in atoms(f))


def _instances(spec: C.Spec, n_dec: int, fixed: dict[int, np.ndarray] | None):
    """The single instance of an exists-only body: positions 0..n-1 decision traces, others fixed."""
    fixed = fixed or {}
    src = []
    d = 0
    for q in range(len(spec.prefix)):
        if q in fixed:
            src.append(np.asarray(fixed[q], dtype=float))
        else:
            src.append(d)
            d += 1
    return [Instance(tuple(src))]


def validate(spec: C.Spec, body: C.Formula, instances, inputs: np.ndarray, x0: np.ndarray) -> Candidate:
    """True rollouts of the decision inputs and the monitor's verdict over every instance."""
    traces = simulate(spec.system, x0, inputs)
    rob, sat = np.inf, True
    for inst in instances:
        sigs = [traces[s] if isinstance(s, (int, np.integer)) else s for s in inst.sources]
        if not sigs:
            continue
        r = float(monitor_robustness(body, [s[None] for s in sigs])[0, 0])
        b = bool(monitor_satisfaction(body, [s[None] for s in sigs])[0, 0])
        rob, sat = min(rob, r), sat and b
    # A plan is a trace of the system only if it starts in the initial set and stays in the bounds.
    sat = sat and _within_bounds(spec.system, traces) and _in_initial_set(spec.system, x0) and not np.isnan(rob)
    return Candidate(inputs, x0, traces, rob, sat)


def _in_initial_set(system: C.System, x0: np.ndarray, tol: float = 1e-7) -> bool:
    init = system.init
    x0 = np.atleast_2d(x0)
    ok = (x0 >= np.array(init.lo) - tol).all() and (x0 <= np.array(init.hi) + tol).all()
    if init.A:
        ok = ok and bool((x0 @ np.array(init.A).T <= np.array(init.b) + tol).all())
    return bool(ok)


def _within_bounds(system: C.System, traces: np.ndarray, tol: float = 1e-7) -> bool:
    lo = np.array([s.lo for s in system.states])
    hi = np.array([s.hi for s in system.states])
    return bool(np.isfinite(traces).all() and (traces >= lo - tol).all() and (traces <= hi + tol).all())


def objective_value(obj: C.Objective | None, cand: Candidate, instance: Instance) -> float | None:
    """The objective evaluated on the true traces (robustness taken from the monitor)."""
    if obj is None:
        return None
    from ..core.expr import evaluate

    K = C.ObjectiveTermKind
    total = obj.constant
    for term in obj.terms:
        if term.kind is K.ROBUSTNESS:
            total += term.coef * cand.robustness
            continue
        src = instance.sources[term.trace]
        if not isinstance(src, (int, np.integer)):
            continue
        if term.kind is K.PATHLENGTH:
            x = cand.traces[src]
            ys = np.stack([np.broadcast_to(evaluate(e, lambda v: x[:, v.index]), x.shape[:1]) for e in term.exprs],
                          axis=1)
            steps = np.abs(np.diff(ys, axis=0))
        else:
            steps = np.abs(cand.inputs[src][:, list(term.inputs)])
        per = steps.sum(axis=1) if term.norm == "1" else steps.max(axis=1, initial=0.0)
        total += term.coef * float(per.sum())
    return total


class _Planner:
    def __init__(self, spec: C.Spec, body: C.Formula, n_dec: int, instances, time_limit, mip_gap,
                 objective: C.Objective | None, margin_cap: float | None = None, seeding: bool = True,
                 start: np.ndarray | None = None):
        self.seeding = seeding
        self.start = start  # first inputs of the decision traces for the linearisation
        self.spec = spec
        self.objective = objective
        self.margin_cap = margin_cap
        self.body = body
        self.n_dec = n_dec
        self.instances = instances
        self.time_limit = time_limit
        self.mip_gap = mip_gap
        self.solves: list[SolveRecord] = []
        self.big_m = (0.0, 0.0)

    def _solve(self, phase: str, **kw) -> tuple[Encoding, MILPResult]:
        t0 = time.perf_counter()
        enc = encode(self.spec, self.n_dec, self.instances, body=self.body, objective=self.objective, **kw)
        t_enc = time.perf_counter() - t0
        self.big_m = enc.milp.big_m
        if enc.infeasible:
            rec = SolveRecord(phase, "infeasible by bounds", 0.0, t_enc, enc.milp.size(), note=enc.infeasible)
            self.solves.append(rec)
            return enc, MILPResult(SolveStatus.INFEASIBLE, None, None, None, None, 0.0, enc.infeasible, 0)
        res = solve_milp(enc.milp, time_limit=self.time_limit, mip_gap=self.mip_gap)
        value = None if res.objective is None else res.objective
        self.solves.append(SolveRecord(phase, res.status.value, res.seconds, t_enc, enc.milp.size(), value,
                                       big_m=enc.milp.big_m))
        return enc, res

    def _candidate(self, enc: Encoding, res: MILPResult) -> Candidate:
        t0 = time.perf_counter()
        dec = enc.decode(res.x)
        cand = validate(self.spec, self.body, self.instances, dec["u"], dec["x0"])
        self.solves[-1].validate_seconds = time.perf_counter() - t0
        cand.cost = objective_value(self.objective, cand, self.instances[0])
        rec = self.solves[-1]
        rec.true_robustness = cand.robustness
        emit(Event("solve", rec.phase, cand.robustness, rec.seconds))
        return cand



    # ------------------------------------------------------------ linear
    def linear(self) -> PlanOutcome:
        # A margin of at least 0: rows that cannot reach 0 within the bounds are pruned at
        # encoding time, and an infeasible MILP proves that no plan has robustness >= 0.
        enc, res = self._solve("max robustness", margins=Margins("shared", 0.0, cap=self.margin_cap), phase_one=True)
        if res.status is SolveStatus.INFEASIBLE:
            why = enc.infeasible or "no plan reaches robustness 0 (the MILP is infeasible)"
            return self._out("infeasible", "proved", f"infeasible: {why}")
        if not res.has_solution:
            return self._out("unknown", res.status.value, f"no verdict: the solver stopped ({res.status.value})")
        rho = -res.objective
        bound = -res.bound if res.bound is not None else None
        optimal = res.status is SolveStatus.OPTIMAL
        if optimal and rho < -EPS and (bound is None or bound < -EPS):
            return self._out("infeasible", "proved",
                             f"infeasible: the best achievable robustness is {rho:.6g} < 0")
        if rho <= EPS:
            if optimal:
                # Robustness 0 at best: a plan may still satisfy the Boolean semantics (non-strict
                # predicates holding with equality); the monitor decides for this candidate.
                cand = self._candidate(enc, res)
                if cand.satisfied:
                    return self._out("plan", "boundary",
                                     "plan found, but with robustness 0: it satisfies the formula only on a boundary"
                                     " (an arbitrarily small perturbation can break it)", cand)
                return self._out("unknown", "boundary",
                                 f"the best achievable robustness is {rho:.3g}, too close to 0 to decide")
            return self._out("unknown", res.status.value,
                             f"no plan with positive robustness found before the solver stopped ({res.status.value})")
        best = self._candidate(enc, res)
        # Phase 2: the objective, with the margins kept at half the phase-1 optimum.
        if self._needs_second_phase_spec():
            floor = rho / 2
            enc2, res2 = self._solve("objective", margins=Margins("split", floor, floor), phase_one=False)
            if res2.has_solution:
                cand2 = self._candidate(enc2, res2)
                if cand2.satisfied and cand2.robustness > 0:
                    best = cand2
                else:
                    self.solves[-1].note = "plan failed validation; kept the phase-1 plan"
        if not (best.satisfied and best.robustness > 0):
            return self._out("unknown", "validation failed",
                             f"the solver's plan does not satisfy the formula on the true dynamics"
                             f" (true robustness {best.robustness:.3g})")
        return self._out("plan", "witness", "plan found", best)

    # ------------------------------------------------------------ nonlinear
    def nonlinear(self, iterations: int) -> PlanOutcome:
        """Sequential linearisation with a trust region on the inputs (ratio test on true values)."""
        sysm = self.spec.system
        N, nu = self.spec.horizon, len(sysm.inputs)
        lo = np.array([u.lo for u in sysm.inputs])
        hi = np.array([u.hi for u in sysm.inputs])
        x0 = np.array([(a + b) / 2 for a, b in zip(sysm.init.lo, sysm.init.hi)])
        if sysm.init.A:
            from .backends.scipy_highs import lp_feasible_point

            p = lp_feasible_point(np.array(sysm.init.A), np.array(sysm.init.b), np.array(sysm.init.lo),
                                  np.array(sysm.init.hi))
            x0 = p if p is not None else x0
        u = np.broadcast_to((lo + hi) / 2, (self.n_dec, N, nu)).copy()
        if self.start is not None:
            u = np.array(self.start, dtype=float)
        seed = self._seed(iterations, x0) if self.seeding else None
        if seed is not None:
            u = seed
        cur = validate(self.spec, self.body, self.instances, u, np.tile(x0, (self.n_dec, 1)))
        cur.cost = objective_value(self.objective, cur, self.instances[0])
        width = np.where(hi > lo, hi - lo, 1.0)
        s_lo = np.array([x.lo for x in sysm.states])
        s_hi = np.array([x.hi for x in sysm.states])
        s_width = np.where(np.isfinite(s_hi - s_lo) & (s_hi > s_lo), s_hi - s_lo, 1.0)
        curved = _nonlinear_states(sysm)
        radius = INITIAL_TRUST * width
        feasible = cur.satisfied and cur.robustness > 0
        best = cur if feasible else None
        # Phase "robustness" until the true rollout satisfies the formula; then, if the
        # spec has an objective, phase "objective" keeps it satisfied and lowers the cost.
        optimise_cost = self._needs_second_phase_spec()
        # Equalities cap a shared margin at the tolerance, which leaves the MILP with a flat
        # objective; hold them at half the tolerance and let the other rows' margin move.
        tol = self.spec.tolerance
        self._sqp_margins = (Margins("split", None, tol / 2) if _has_equality(self.body) and tol
                             else Margins("shared"))
        # 'maximize robustness' keeps improving robustness after the first feasible plan.
        more_robust = self.objective is not None and not optimise_cost
        small_steps = rejected = 0
        for it in range(iterations):
            factor = radius / width
            s_rad = np.where(curved, factor.max(initial=INITIAL_TRUST) * s_width, np.inf)
            ref = Reference(cur.traces, cur.inputs, radius, s_rad)
            cost_phase = feasible and optimise_cost
            if cost_phase:
                floor = max(cur.robustness / 2, EPS)
                enc, res = self._solve(f"linearised {it + 1} (objective)", reference=ref,
                                       margins=Margins("split", floor, floor), phase_one=False)
            else:
                enc, res = self._solve(f"linearised {it + 1}", reference=ref, margins=self._sqp_margins,
                                       phase_one=True)
            rec = self.solves[-1]
            if not res.has_solution:
                rec.note = "no solution of the linearisation; trust region shrunk"
                rec.accepted = False
                radius = radius / 2
                if np.all(radius < 1e-4 * width):
                    break
                continue
            new = self._candidate(enc, res)
            if cost_phase:
                ok = new.satisfied and new.robustness > 0 and new.cost is not None
                actual = (cur.cost - new.cost) if ok else -np.inf
                predicted = cur.cost - res.objective
            else:
                actual = new.robustness - cur.robustness
                predicted = -res.objective - cur.robustness
            ratio = actual / predicted if predicted > 1e-12 else (1.0 if actual > 0 else -1.0)
            accepted = actual > 1e-9
            rec.accepted = accepted
            rejected = 0 if accepted else rejected + 1
            if accepted:
                cur = new
            # Trust the model more where it predicted well, less where it did not.
            if ratio < 0.25:
                radius = radius / 2
            elif ratio > 0.75:
                radius = np.minimum(radius * 2, width)
            if cur.satisfied and cur.robustness > 0:
                if not feasible:
                    feasible = True
                    best = cur
                    if not (optimise_cost or more_robust):
                        break
                    continue
                if cost_phase:
                    if cur.cost is not None and (best.cost is None or cur.cost < best.cost):
                        best = cur
                    scale = max(abs(cur.cost), 1e-9)
                elif cur.robustness > best.robustness:
                    best = cur
                    scale = max(abs(cur.robustness), 1e-9)
                else:
                    scale = 1.0
                if accepted:
                    small_steps = small_steps + 1 if actual / scale < 1e-3 else 0
                # Converged: improvements have become negligible, or the model keeps failing.
                if small_steps >= 2 or rejected >= 3:
                    break
            if np.all(radius < 1e-4 * width):
                break
        if best is not None:
            return self._out("plan", "witness", "plan found by sequential linearisation", best, linearised=True)
        return self._out("unknown", "linearisation",
                         f"no plan found in {iterations} linearisation iterations (best true robustness"
                         f" {cur.robustness:.3g}); this is not a proof of infeasibility", cur, linearised=True)

    def _seed(self, iterations: int, x0: np.ndarray) -> np.ndarray | None:
        """A first reference for several decision traces: each trace's own conjuncts planned alone.

        Linearising the joint problem around constant inputs is poor for a multi-trace body; the
        conjuncts that mention one decision trace only (each trace's task) are planned for that
        trace by itself, and a trace without such conjuncts starts on the first trace's plan
        (companions usually have to stay near it).  The seed is only a reference: the joint
        problem is then linearised around it and its result validated as always.
        """
        if self.n_dec < 2 or len(self.instances) != 1:
            return None
        conj = self.body.args if isinstance(self.body, C.And) else (self.body,)
        src = self.instances[0].sources
        own: dict[int, list[C.Formula]] = {}
        for g in conj:
            decs = {src[q] for q in C.traces_used(g) if isinstance(src[q], (int, np.integer))}
            fixed = [q for q in C.traces_used(g) if not isinstance(src[q], (int, np.integer))]
            if len(decs) == 1 and not fixed:
                own.setdefault(int(next(iter(decs))), []).append(g)
        if not own:
            return None
        sysm = self.spec.system
        N, nx = self.spec.horizon, len(sysm.states)
        dummy = np.zeros((N + 1, nx))
        plans: dict[int, np.ndarray] = {}
        solved: list[tuple[frozenset, np.ndarray]] = []
        for d, gs in sorted(own.items()):
            position = next(q for q in range(len(src)) if isinstance(src[q], (int, np.integer)) and src[q] == d)
            # Conjuncts up to renaming the trace: a trace whose own conjuncts an earlier trace's
            # plan already covers (pre-opacity's companion has the plan's task) starts on that plan.
            key = frozenset(_rename_trace(g, position, -1) for g in gs)
            earlier = next((u for k, u in solved if key <= k), None)
            if earlier is not None:
                plans[d] = earlier
                continue
            sub = C.And(tuple(gs)) if len(gs) > 1 else gs[0]
            inst = Instance(tuple(0 if q == position else dummy for q in range(len(src))))
            sub_planner = _Planner(self.spec, sub, 1, [inst], self.time_limit, self.mip_gap, None, seeding=False)
            out = sub_planner.nonlinear(iterations)
            self.solves.extend(_relabel(r, f"seed {d + 1}") for r in sub_planner.solves)
            if out.candidate is None:
                continue
            plans[d] = out.candidate.inputs[0]
            solved.append((key, plans[d]))
        if not plans:
            return None
        first = plans[min(plans)]
        seed = np.stack([plans.get(d, first) for d in range(self.n_dec)])
        if 0 not in plans:
            return seed
        # Then the other traces against the first one's plan, held fixed: with the first trace
        # known, the body is a much smaller problem (its premises about that trace are constants).
        fixed0 = simulate(sysm, x0[None], seed[:1])[0]
        inst = Instance(tuple(fixed0 if (isinstance(q, (int, np.integer)) and q == 0)
                              else (q - 1 if isinstance(q, (int, np.integer)) else q) for q in src))
        rest = _Planner(self.spec, self.body, self.n_dec - 1, [inst], self.time_limit, self.mip_gap, None,
                        seeding=False, start=seed[1:])
        out = rest.nonlinear(iterations)
        self.solves.extend(_relabel(r, "seed others") for r in rest.solves)
        if out.candidate is not None:
            seed[1:] = out.candidate.inputs
        return seed

    def _needs_second_phase_spec(self) -> bool:
        """Whether phase 1 (max of one shared margin) leaves something to optimise.

        'maximize robustness' is exactly phase 1, unless equalities cap the shared margin.
        """
        obj = self.objective
        if obj is None:
            return False
        only_robustness = all(t.kind is C.ObjectiveTermKind.ROBUSTNESS and t.formula is None and t.coef < 0
                              for t in obj.terms)
        return not only_robustness or _has_equality(self.body)

    def _out(self, status, how, message, cand=None, linearised=False) -> PlanOutcome:
        return PlanOutcome(status, how, message, cand, self.solves, linearised, self.big_m)


def _relabel(rec: SolveRecord, prefix: str) -> SolveRecord:
    rec.phase = f"{prefix}: {rec.phase}"
    return rec


def _rename_trace(f: C.Formula, old: int, new: int) -> C.Formula:
    """``f`` with trace position ``old`` renamed to ``new`` (a key for equal per-trace tasks)."""

    def var(v: C.Var) -> C.Var:
        return C.Var(v.kind, v.index, new) if v.trace == old else v

    return map_atoms(f, lambda a: dataclasses.replace(a, rows=tuple(substitute(r, var) for r in a.rows)))


def solve_instances(spec: C.Spec, body: C.Formula, n_dec: int, instances, *, objective: C.Objective | None,
                    time_limit: float | None = None, mip_gap: float | None = None,
                    iterations: int | None = None, margin_cap: float | None = None) -> PlanOutcome:
    """Inputs for ``n_dec`` decision traces that satisfy ``body`` in every instance.

    ``margin_cap`` bounds the margin from above: the solver may stop at any plan reaching it
    (a plan is a plan; it is exact all the same, and far faster when margins tie).
    """
    planner = _Planner(spec, body, n_dec, list(instances),
                       time_limit if time_limit is not None else spec.options.time_limit,
                       mip_gap if mip_gap is not None else spec.options.mip_gap, objective, margin_cap)
    if is_nonlinear(spec, body):
        return planner.nonlinear(iterations if iterations is not None else spec.options.lin_iterations)
    return planner.linear()


def solve_plan(spec: C.Spec, *, body: C.Formula | None = None, fixed: dict[int, np.ndarray] | None = None,
               time_limit: float | None = None, mip_gap: float | None = None,
               iterations: int | None = None, use_objective: bool = True) -> PlanOutcome:
    """Inputs for the prefix's free traces that satisfy ``body`` (default: the spec's) with the fixed ones."""
    body = body if body is not None else spec.body
    if body is None:
        raise ValueError("the spec has no formula")
    n_dec = len(spec.prefix) - len(fixed or {})
    return solve_instances(spec, body, n_dec, _instances(spec, n_dec, fixed),
                           objective=spec.objective if use_objective else None,
                           time_limit=time_limit, mip_gap=mip_gap, iterations=iterations)


def is_nonlinear(spec: C.Spec, body: C.Formula) -> bool:
    """True when the dynamics or a predicate row of ``body`` is not affine (planning linearises)."""
    from .encode import formula_is_affine
    from ..semantics.simulate import discrete_affine_model

    return discrete_affine_model(spec.system) is None or not formula_is_affine(body)


