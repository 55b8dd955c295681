"""The leader-first strategy: several decision traces with a guard ``G[lo, hi](P -> Q)`` on the first one.

The first trace (the leader) is planned alone; then the others, tied to its columns up to
the branch or on the body restricted to its premise times (:mod:`..restrict`), with
interchangeable companions met in one order only (:mod:`..symmetry`). Every attempt is a
restriction of the body, so its plans are plans of the body; the joint problems are planned
by sequential linearisation (:mod:`.linearisation`).
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np

from ... import core as C
from ...core.walk import rename_trace
from ...semantics.monitor import robustness as monitor_robustness
from ...semantics.simulate import rollout
from ...semantics.traces import snap_inputs
from ..answer import Answer
from ..plan import Planner, evaluate_plan, relabelled
from ..problem import Decision, Judged, Tie
from ..restrict import Guard, conjuncts, equal_to, guards, premise_times, restrict
from ..symmetry import symmetric
from ..verdict import Truth
from . import linearisation as L

# ------------------------------------------------------------ leader first
def by_leader(pl: Planner, iterations: int) -> Answer | None:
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
       in this order: tied (when a companion can be tied), restricted, joint;
    4. validate the plan against the *original* body; on failure, try the next way;
    5. the tied ways first, from the leader's plan and then from a robust plan of the leader
       (its task alone, ``maximize robustness``: another premise point and heading for the
       companions); then the other ways from both, in the same order. The robust plan is
       made only once the first plan's ways fail (when the first plan has no tied ways,
       only after all of its ways).

    Ties and the restriction are restrictions: every plan they give is a plan of the body.
    """
    problem = pl.problem
    if problem.n_decision < 2 or len(problem.instances) != 1 or problem.pins or problem.shares:
        return None
    src = problem.instances[0].sources
    leader = next(q for q, s in enumerate(src) if s == Decision(0))
    gs = guards(problem.body, leader)
    own = [g for g in conjuncts(problem.body) if C.traces_used(g) == {leader}]
    if not gs or not own:
        return None
    first = L.plan_alone(pl, leader, own, iterations, "leader")
    if first is None or any(premise_times(g, leader, first.states[0]) is None for g in gs):
        return None
    # The ways from the leader's plan, and from a robust plan of the leader's task alone (deep
    # inside its regions, not on their edges): where the first plan fixed a premise point or a
    # heading that leaves a companion no way out (pre-opacity's companion unable to turn off to
    # A5 in four steps), the robust one may not. The tied ways of both come before the others:
    # a tied way that ends a hair below 0 from the first plan is that case, and the joint and
    # restricted ways from the same plan ended there too: two literal pre-opacity starts of 30
    # (seed 944306599) took 14.9 and 30.3 CPU s with every way of the first plan before the
    # robust one, 9.6 and 9.0 with the tied ways of both first (3-, 4- and 5-anonymity: no
    # change). Asked before everything, the robust plan slowed 3-anonymity and moved every
    # shipped plan.
    best: Judged | None = None

    def ways(lead: Judged, label: str, phase: str) -> Answer | None:
        nonlocal best
        got = _from_leader(pl, lead, gs, leader, iterations, label, phase=phase)
        if isinstance(got, Answer):
            return got
        best = _better(best, got)
        return None

    def robust_plan() -> Judged | None:
        robust = L.plan_alone(pl, leader, own, iterations, "robust leader", robust=True)
        if robust is not None and np.allclose(robust.inputs, first.inputs, rtol=0.0, atol=1e-9):
            return None  # the same plan again: its ways were just tried
        return robust

    stopped = pl.limits.stop_reason
    tied = _has_ties(pl, first, gs, leader)
    if (got := ways(first, "", "tied")) is not None:
        return got
    robust = robust_plan() if tied and stopped() is None else None
    if robust is not None and (got := ways(robust, "robust leader, ", "tied")) is not None:
        return got
    if stopped() is None and (got := ways(first, "", "untied")) is not None:
        return got
    if not tied and stopped() is None:
        robust = robust_plan()  # without tied ways it waits for all of the first plan's ways
    if robust is not None and stopped() is None:
        if (got := ways(robust, "robust leader, ", "untied" if tied else "all")) is not None:
            return got
    rob = f" (best true robustness {best.robustness:.3g})" if best is not None else ""
    return pl.answer(Truth.UNKNOWN, False,
                     f"no plan found with the leader first{rob}; this is not a proof of infeasibility", best,
                     linearised=True)


def _better(best: Judged | None, got: Judged | None) -> Judged | None:
    return got if got is not None and (best is None or got.robustness > best.robustness) else best


def _has_ties(pl: Planner, lead: Judged, gs: tuple[Guard, ...], leader: int) -> bool:
    """Whether the tied ways apply from the leader's plan ``lead`` (a companion tied to it up to its premise)."""
    times = {g.conjunct: premise_times(g, leader, lead.states[0]) for g in gs}
    return not any(t is None for t in times.values()) and bool(_ties(pl, gs, times, leader))


def _from_leader(pl: Planner, first: Judged, gs: tuple[Guard, ...], leader: int, iterations: int,
                 label: str, phase: str = "all") -> Answer | Judged | None:
    """Steps 2-4 of :func:`by_leader` from the leader's plan ``first``: a plan, or the most robust candidate reached."""
    problem = pl.problem
    src = problem.instances[0].sources
    times = {g.conjunct: premise_times(g, leader, first.states[0]) for g in gs}
    if any(t is None for t in times.values()):
        return None
    ties = _ties(pl, gs, times, leader)
    last_only = {k: ts[-1:] for k, ts in times.items()}  # type: ignore[index]  # no None: returned above
    # Each restriction is tried first with its interchangeable companions met in one order only
    # (:mod:`.symmetry`), when that removes anything; then as it is.
    restricted_ways = [(w, t) for t in [last_only] + ([times] if last_only != times else [])
                       for w in ("symmetric", "restricted")]
    untied: tuple[Tie, ...] = ()
    # The tied ways (when a companion can be tied), then the restrictions, then the joint
    # problem: from a leader plan whose tied ways end a hair below 0, the joint problem ended
    # there too, after 7 CPU s on a literal pre-opacity start (seed 2504663642, start 19), where
    # the restriction to the last premise time then planned at once.
    # (name, premise times of the restriction or None, ties, which branch start of the tied traces)
    attempts: list[tuple[str, dict | None, tuple[Tie, ...], int]] = []
    if ties:
        attempts += [("tied", None, ties, 0), ("tied", None, ties, 1)]
    attempts += [(w, t, untied, 0) for w, t in restricted_ways]
    attempts.append(("joint", None, untied, 0))
    best: Judged | None = None
    following: dict[int, int] = {}  # per tied trace, the branch start after the one last used
    replanned: dict[frozenset, Judged | None] = {}  # the leader re-planned, by its conjuncts
    for n, (name, fixed, ties, rank) in enumerate(attempts, 1):
        if phase != "all" and (name == "tied") != (phase == "tied"):
            continue  # numbered in the whole list all the same, so that a way keeps its label
        if pl.limits.stop_reason() is not None:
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
                    again = L.plan_alone(pl, leader, mine, iterations, f"{label}leader {n}", start=first.inputs[0])
                    if again is None:
                        again = L.plan_alone(pl, leader, mine, iterations, f"{label}leader {n} again")
                    replanned[key] = again
                lead = replanned[key]
                if lead is None:
                    continue
        else:
            body = problem.body
        start = np.repeat(lead.inputs[:1], problem.n_decision, axis=0)
        companions = [_companion(pl, body, tie, leader) for tie in ties]
        branches = [_branch_starts(pl, q, mine, tie, lead, leader) for (q, mine), tie in zip(companions, ties)]
        # The first tied attempt takes the first branch start whose branch alone gives a plan;
        # the second one the next such start (none left: every start was tried, skip it).
        at = [0 if rank == 0 else following.get(tie.trace, 1) for tie in ties]
        if any(k >= len(b) for k, b in zip(at, branches)):
            continue  # no other branch start to try
        for (q, mine), tie, b, k in zip(companions, ties, branches, at):
            start[tie.trace], following[tie.trace] = _branch_alone(pl, q, mine, tie, lead, leader, b, k,
                                                                   iterations, n, label)
        sub = Planner(dataclasses.replace(problem, body=body, ties=ties), pl.limits, pl.backend,
                      seeding=False, start=start, position_trust=True, light_steps=fixed is not None)
        out = L.nonlinear(sub, iterations)
        pl.solves.extend(relabelled(rec, f"{label}{name} {n}") for rec in sub.solves)
        pl.big_m = sub.big_m
        if out.judged is None:
            continue
        cand = evaluate_plan(problem, out.judged.inputs, out.judged.x0)
        if out.truth is Truth.SAT and pl.good(cand):
            how = f"leader first, {name}" + (", from a robust leader plan" if label else "")
            return pl.answer(Truth.SAT, True, f"plan found by sequential linearisation ({how})", cand,
                             linearised=True)
        best = cand if best is None or cand.robustness > best.robustness else best
    return best


def _ties(pl: Planner, gs, times: dict, leader: int) -> tuple[Tie, ...]:
    """Ties of the decision traces each guard's consequent makes equal to the leader, up to the branch.

    A trace is tied up to the first premise time (the earliest over the guards that relate it
    to the leader; its equality at later premise times stays a row), and only when it has a
    task of its own that the leader's plan already does: a copy of the leader that branches
    off later, as pre-opacity's companion.  Traces with no task of their own, which must
    diverge at the premise times (anonymity's companions), are left untied.
    """
    problem = pl.problem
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


def _companion(pl: Planner, body: C.Formula, tie: Tie, leader: int) -> tuple[int, list[C.Formula]]:
    """The prefix position of a tied trace, and the conjuncts of ``body`` over it (and the leader) only."""
    src = pl.problem.instances[0].sources
    q = next(k for k, s in enumerate(src) if s == Decision(tie.trace))
    return q, [g for g in conjuncts(body) if q in C.traces_used(g) and C.traces_used(g) <= {q, leader}]


def _branch_starts(pl: Planner, q: int, mine: list[C.Formula], tie: Tie, lead: Judged,
                   leader: int) -> np.ndarray:
    """First inputs of a tied companion, best first: the leader's up to the branch, then a constant input.

    A copy of the leader would follow it into what the companion must avoid (pre-opacity's
    A4), and a linearisation around the copy cannot leave it: the best of the constant tails
    (each input at its bounds or in the middle), judged by the robustness of the companion's
    conjuncts against the leader's plan, is a start on the right side.
    """
    sysm = pl.problem.spec.system
    src = pl.problem.instances[0].sources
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


def _branch_alone(pl: Planner, q: int, mine: list[C.Formula], tie: Tie, lead: Judged, leader: int,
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
        if pl.limits.stop_reason() is not None:
            break
        out = L.alone(pl, q, mine, iterations, f"{label}branch {n}.{k + 1}", known={leader: lead.states[0]},
                      start=starts[k], frozen=tie.until, position_trust=True)
        got = starts[k] if out.judged is None else out.judged.inputs[0]
        if out.truth is Truth.SAT:
            return got, k + 1
        kept = got if kept is None else kept
    return (starts[first] if kept is None else kept), len(starts)
