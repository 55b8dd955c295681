"""The sequential-linearisation strategy: nonlinear dynamics or predicates linearised around the true rollout.

Each step solves a MILP linearised around the current inputs' rollout, inside a trust region
on the inputs, and accepts it only when the true robustness (or, once a plan is known, the
true cost) improves; once a plan is known, its objective steps hold the margins at
``max(rho / 2, margin_floor(min_robustness))``, a reserve against the linearisation error.
It finds plans and proves nothing. :func:`alone` plans one decision trace by itself (for
seeding a joint problem, and for leader first).
"""

from __future__ import annotations

import itertools
from typing import cast

import numpy as np

from ... import core as C
from ...core.expr import derivative, variables
from ...core.walk import atoms, rename_trace
from ...semantics.simulate import rollout
from ...semantics.traces import outside_state_bounds, snap_inputs
from ...tolerances import margin_floor
from ..answer import Answer
from ..backends import Hint, SolveStatus
from ..encode import Linearised, Margins, Reference
from ..plan import EPS, Planner, evaluate_plan, relabelled
from ..problem import Decision, Fixed, Instance, Judged, Problem
from ..verdict import Truth
from . import polish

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
# A linearisation that ends without a plan hands its best rollout to the polish on the true
# dynamics (:mod:`.polish`); a test or a benchmark may turn it off.
POLISH = True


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


def _has_equality(f: C.Formula) -> bool:
    return any(a.kind is C.AtomKind.EQUAL for a in atoms(f))


# ------------------------------------------------------------ nonlinear
def nonlinear(pl: Planner, iterations: int) -> Answer:
    """Sequential linearisation with a trust region on the inputs (ratio test on true values)."""
    T = Truth
    problem = pl.problem
    spec, n_dec = problem.spec, problem.n_decision
    sysm = spec.system
    N, nu = spec.horizon, len(sysm.inputs)
    lo = np.array([u.lo for u in sysm.inputs])
    hi = np.array([u.hi for u in sysm.inputs])
    x0 = _start_state(pl)
    # The middle of each input's range, moved into its domain (an integer, a set's value).
    u = snap_inputs(sysm, np.broadcast_to((lo + hi) / 2, (n_dec, N, nu)))
    if pl.start is not None:
        u = np.array(pl.start, dtype=float)
    seed = _seed(pl, iterations, x0) if pl.seeding else None
    if seed is not None:
        u = seed
    cur = evaluate_plan(problem, u, np.tile(x0, (n_dec, 1)))
    width = np.where(hi > lo, hi - lo, 1.0)
    s_lo = np.array([x.lo for x in sysm.states])
    s_hi = np.array([x.hi for x in sysm.states])
    s_width = np.where(np.isfinite(s_hi - s_lo) & (s_hi > s_lo), s_hi - s_lo, 1.0)
    curved = _nonlinear_states(sysm)
    radius = INITIAL_TRUST * width
    feasible = pl.good(cur)
    best = cur if feasible else None
    # Phase "robustness" until the true rollout satisfies the formula; then, if the
    # spec has an objective, phase "objective" keeps it satisfied and lowers the cost.
    optimise_cost = pl.needs_second_phase()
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
        if pl.limits.stop_reason() is not None:
            break  # the run's budget is spent: keep what is in hand
        factor = radius / width
        s_rad = np.where(curved | pl.position_trust, factor.max(initial=INITIAL_TRUST) * s_width, np.inf)
        u_rad = radius
        if pl.frozen:
            u_rad = np.broadcast_to(radius, cur.inputs.shape).copy()
            u_rad[:, :pl.frozen] = 0.0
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
            hint = Hint(last_x, cur.cost - STEP_COST_CUT * scale, STEP_COST_GAP * scale, light=pl.light_steps)
            step = pl.solve(f"linearised {it + 1} (objective)", hint, mode=Linearised(ref),
                            margins=Margins("split", floor, floor), phase_one=False)
        else:
            # While no plan is known, the step may stop at the first solution predicted to reach
            # the margin floor (the objective is the margin negated). Asking it to clear the floor
            # by the last step's linearisation error as well was measured: 3-anonymity took 2.7x
            # the CPU, and no failing pre-opacity start was rescued.
            target = None if feasible else -margin_floor(problem.min_robustness)
            hint = Hint(last_x, target, max(STEP_ROBUSTNESS_GAP * abs(cur.robustness), EPS), light=pl.light_steps)
            step = pl.solve(f"linearised {it + 1}", hint, mode=Linearised(ref), margins=sqp_margins, phase_one=True,
                            nodes=None if feasible else STEP_NODES)
        res = step.res
        if not res.has_solution:
            if not (feasible or restarted) and outside_state_bounds(sysm, cur.states).any():
                # The reference leaves the state bounds and no step in its trust region gets back
                # inside them (mid-range inputs over a long horizon drive the unicycle out of its
                # box): a smaller region cannot help, a reference inside the bounds can.
                inside = _inside_start(pl, cur.x0)
                if inside is not None:
                    restarted = True
                    pl.record(step, accepted=False, note="no solution of the linearisation around a"
                              " reference that leaves the state bounds; restarted from constant inputs"
                              " that keep them")
                    cur, last_x = inside, None
                    continue
            pl.record(step, accepted=False, note="no solution of the linearisation; trust region shrunk")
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
        new, t_val = pl.evaluate(step)
        if cost_phase:
            ok = pl.good(new) and new.cost is not None
            assert cur.cost is not None  # the cost phase has an objective, which gives every candidate a cost
            actual = (cur.cost - cast(float, new.cost)) if ok else -np.inf  # ok: new.cost is not None
            predicted = cur.cost - res.objective
        else:
            actual = new.robustness - cur.robustness
            predicted = -res.objective - cur.robustness
        ratio = actual / predicted if predicted > MIN_PREDICTED else (1.0 if actual > 0 else -1.0)
        # Once a plan is known, a step must keep one: a more robust rollout that is not a
        # trace of the system (it leaves the state bounds) is no progress.
        accepted = actual > MIN_GAIN and (not feasible or pl.good(new))
        if not accepted and ratio > SHRINK_BELOW:
            ratio = 0.0  # a rejected step shrinks the trust region
        pl.record(step, new, t_val, accepted=accepted)
        rejected = 0 if accepted else rejected + 1
        if accepted:
            cur = new
            last_x = res.x
        # Trust the model more where it predicted well, less where it did not.
        if ratio < SHRINK_BELOW:
            radius = radius / 2
        elif ratio > GROW_ABOVE:
            radius = np.minimum(radius * 2, width)
        if pl.good(cur):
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
    how, after = "sequential linearisation", ""
    reached = cur.robustness
    if best is None and POLISH and polish.accepts(pl) and pl.limits.stop_reason() is None:
        # The first-order model could go no further: a smooth ascent on the true dynamics may.
        polished = polish.polish(pl, cur)
        if polished is not None:
            cur = polished[0]
            how += f", polished on the true dynamics ({polished[1]} SLSQP iterations)"
            after = f"; polished on the true dynamics to {cur.robustness:.3g}"
            if pl.good(cur):
                best = cur
        else:
            after = "; the polish on the true dynamics could not raise it"
    if best is not None:
        return pl.answer(T.SAT, True, f"plan found by {how}", best, linearised=True)
    if stalled >= STALL_STEPS:
        return pl.answer(T.UNKNOWN, False,
                         f"no plan found: for {STALL_STEPS} linearisation steps running the model could not go"
                         f" {STALL_FRACTION:.0%} of the way to a plan (stalled at true robustness"
                         f" {reached:.3g}{after}); this is not a proof of infeasibility", cur, linearised=True)
    return pl.answer(T.UNKNOWN, False,
                     f"no plan found in {iterations} linearisation iterations (best true robustness"
                     f" {reached:.3g}{after}); this is not a proof of infeasibility", cur, linearised=True)


def _inside_start(pl: Planner, x0: np.ndarray) -> Judged | None:
    """The best constant inputs (each at a bound or in the middle) whose rollouts stay inside the state bounds.

    Judged by the true robustness of the body, the same inputs for every decision trace; None
    when no such constant input keeps every rollout inside.
    """
    problem = pl.problem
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


def _start_state(pl: Planner) -> np.ndarray:
    """The start of every decision trace: the middle of the initial box, or a point of the initial polytope."""
    sysm = pl.problem.spec.system
    x0 = np.array([(a + b) / 2 for a, b in zip(sysm.init.lo, sysm.init.hi)])
    if sysm.init.A:
        p = pl.backend.feasible_point(np.array(sysm.init.A), np.array(sysm.init.b), np.array(sysm.init.lo),
                                      np.array(sysm.init.hi))
        x0 = p if p is not None else x0
    return x0


def alone(pl: Planner, position: int, gs: list[C.Formula], iterations: int, label: str, *,
          known: dict[int, np.ndarray] | None = None, start: np.ndarray | None = None,
          frozen: int = 0, position_trust: bool | None = None, robust: bool = False) -> Answer:
    """The trace at prefix ``position`` linearised alone on the conjuncts ``gs``.

    The other positions are ``known`` states (held fixed) or zeros (``gs`` does not mention
    them); ``start`` gives its first inputs, of which the first ``frozen`` steps are kept.
    ``robust``: once a plan is found, keep raising its robustness (``maximize robustness``)
    instead of stopping at the first plan.
    """
    problem = pl.problem
    spec = problem.spec
    src = problem.instances[0].sources
    known = known or {}
    dummy = Fixed(np.zeros((spec.horizon + 1, len(spec.system.states))))
    inst = Instance(tuple(Decision(0) if q == position else (Fixed(known[q]) if q in known else dummy)
                          for q in range(len(src))))
    sub = C.And(tuple(gs)) if len(gs) > 1 else gs[0]
    objective = C.Objective((C.ObjectiveTerm(-1.0, C.ObjectiveTermKind.ROBUSTNESS),), sense_was_max=True) \
        if robust else None
    planner = Planner(Problem(spec, sub, 1, (inst,), objective), pl.limits, pl.backend, seeding=False,
                      start=None if start is None else start[None],
                      position_trust=pl.position_trust if position_trust is None else position_trust,
                      frozen=frozen)
    out = nonlinear(planner, iterations)
    pl.solves.extend(relabelled(r, label) for r in planner.solves)
    return out


def plan_alone(pl: Planner, position: int, gs: list[C.Formula], iterations: int, label: str, *,
               start: np.ndarray | None = None, robust: bool = False) -> Judged | None:
    """The trace at prefix ``position`` planned alone on the conjuncts ``gs`` (None: no validated plan)."""
    out = alone(pl, position, gs, iterations, label, start=start, robust=robust)
    return out.judged if out.truth is Truth.SAT else None


def _seed(pl: Planner, iterations: int, x0: np.ndarray) -> np.ndarray | None:
    """A first reference for several decision traces: each trace's own conjuncts planned alone.

    Linearising the joint problem around constant inputs is poor for a multi-trace body; the
    conjuncts that mention one decision trace only (each trace's task) are planned for that
    trace by itself, and a trace without such conjuncts starts on the first trace's plan
    (companions usually have to stay near it).  The seed is only a reference: the joint
    problem is then linearised around it and its result validated as always.
    """
    problem = pl.problem
    if problem.n_decision < 2 or len(problem.instances) != 1 or problem.pins or problem.shares:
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
        out = alone(pl, position, gs, iterations, f"seed {d + 1}")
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
    rest = Planner(Problem(spec, body, problem.n_decision - 1, (inst,)), pl.limits, pl.backend,
                   seeding=False, start=seed[1:])
    out = nonlinear(rest, iterations)
    pl.solves.extend(relabelled(r, "seed others") for r in rest.solves)
    if out.judged is not None:
        seed[1:] = out.judged.inputs
    return seed
