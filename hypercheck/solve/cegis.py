"""Quantifier alternation: Algorithm 2 of the seed paper (recursive counterexample-guided synthesis).

The prefix is split into blocks of equal quantifiers.  ``exists(blocks, fixed, body)``
decides ``E B0 . rest . body`` given concrete traces for the earlier positions:

* one block: SolvePlan;
* otherwise CEGIS: a first candidate from SolvePlan with every later quantifier
  relaxed to ``exists``; then repeatedly check the candidate against
  ``A B1 . rest`` (``forall``), add the counterexample to the finite candidate
  domain of B1 (as a :class:`Tied` instance where it copies the candidate), and re-solve the candidate against every counterexample so far
  (one copy of the body per counterexample, each with its own copies of the
  later existential traces, and one margin maximised across all of them).

``forall(blocks, fixed, body)`` decides ``A B0 . rest . body``:

* one block (CountCheck): differential evolution first, then the exact MILP on
  the negated body (for linear dynamics its "no solution" is a proof; for
  nonlinear dynamics the sound relaxation of the dynamics first, whose "no
  solution" is a proof too, then sequential linearisation, which proves nothing);
* otherwise by duality: ``A B0 . rest . phi`` holds iff
  ``E B0 . dual(rest) . !phi`` does not.

Every answer records whether it is exact, and why not when it is not.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from .. import core as C
from .. import tolerances
from ..core.expr import linear_form
from ..core.walk import atoms
from ..semantics.simulate import discrete_affine_model
from ..semantics.traces import TOLERANCE as TRACE_TOLERANCE, Trace
from .strategies.exact import integer_states
from . import backends, tube as tubes
from .backends import SolverBackend
from .falsify import first_counterexample
from .limits import Limits
from .answer import Answer, SolveRecord
from .plan import Carry, is_nonlinear, nonlinear_parts
from .portfolio import solve_instances
from .problem import Decision, Fixed, Instance, Pin, Problem, Share
from .progress import Event, emit
from .verdict import CheckSource, Truth

MARGIN_CAP = tolerances.ANY_SOLUTION_CAP  # see Cegis._solve
STAY_SLACK = 2.0 ** -24  # how far a robust plan's real-valued run may pass a state bound (Cegis._stays)
assert STAY_SLACK < TRACE_TOLERANCE
SPOT_DRAWS = 256  # disturbance sequences a shared-drift plan is checked under by the monitor (Cegis._shared_drift)
COPY = "copy"  # in an instance description: a fresh decision trace for this instance alone


@dataclass(frozen=True)
class Tied:
    """In an instance description: this universal position *is* the decision trace of ``position``.

    A counterexample that copies the candidate's own trace (``b`` answering ``a`` with ``b = a``)
    is generalised to this symbolic instance: it says the body must fail with the universal trace
    equal to the candidate, whatever the candidate is, instead of only for the one candidate seen.
    It is still one of the universal block's instances (every decision trace is a trace of the
    system), so a re-solve with it relaxes the sentence no more than one with the concrete trace.
    """

    position: int


@dataclass(frozen=True, eq=False)
class Driven:
    """In an instance description: the plan's own run under the disturbance sequence ``w`` nature picked.

    The decision trace of ``position`` (its controls and its start), with its disturbance
    columns ``w`` ``(N, number of disturbances)``: one scenario of a robust plan.
    """

    position: int
    w: np.ndarray


PLAN = 0  # the plan's position: nature picks its disturbances after its inputs (docs/language.md)


def _resolve(instance: dict, traces: dict[int, Trace]) -> dict[int, Trace]:
    """An instance description's concrete traces, its ties read from ``traces`` (a candidate's); no scenarios."""
    return {q: traces[v.position] if isinstance(v, Tied) else v for q, v in instance.items()
            if not isinstance(v, Driven)}


def _generalise(cex: dict[int, Trace], candidate: dict[int, Trace]) -> dict[int, Trace | Tied]:
    """Each counterexample trace that copies a candidate trace (the same states) becomes a :class:`Tied`."""
    out: dict[int, Trace | Tied] = {}
    for q, t in cex.items():
        same = [p for p, c in candidate.items() if np.allclose(t.states, c.states, rtol=0.0, atol=1e-9)]
        out[q] = Tied(same[0]) if same else t
    return out


@dataclass(frozen=True)
class Block:
    kind: C.QuantifierKind
    positions: tuple[int, ...]


def _nominal(u: C.InputDecl) -> float:
    """A disturbance's nominal value: a normal one's mean; else 0 when it is allowed, else the allowed value nearest 0."""
    if u.law is not None and u.law[0] == "normal":
        return u.law[1]
    if u.domain == "set":
        return min(u.values, key=lambda v: (abs(v), v))
    return min(max(0.0, u.lo), u.hi)  # an integer disturbance's bounds are integers


def blocks_of(prefix: tuple[C.Quantifier, ...]) -> list[Block]:
    """Maximal runs of equal quantifiers."""
    out: list[Block] = []
    for q_index, q in enumerate(prefix):
        if out and out[-1].kind == q.kind:
            out[-1] = Block(q.kind, out[-1].positions + (q_index,))
        else:
            out.append(Block(q.kind, (q_index,)))
    return out


def _goes_on(out: Answer) -> bool:
    """An undecided candidate solve whose candidate the CEGIS loop can still use (a boundary case)."""
    return out.truth is Truth.UNKNOWN and out.boundary and out.judged is not None


def _dual(blocks: list[Block]) -> list[Block]:
    return [Block(b.kind.dual, b.positions) for b in blocks]


@dataclass(frozen=True, kw_only=True)
class Round:
    """One round of a CEGIS loop, for reports."""

    level: int
    round: int
    candidate_robustness: float | None
    counterexample_robustness: float | None
    source: CheckSource
    seconds: float
    note: str = ""


class Cegis:
    """Algorithm 2 over one spec, under one budget; keeps every solve and round for the report."""

    def __init__(self, spec: C.Spec, limits: Limits, backend: SolverBackend | None = None):
        self.spec = spec
        self.limits = limits
        self.backend = backend or backends.get(limits.solver)
        if limits.confirm != "off":
            self.backend = backends.Confirmed(self.backend, backends.get(limits.confirm))
        # Whether any solve of this spec linearises (the negated body is affine iff the body is).
        assert spec.body is not None  # synthesise and verify refuse a spec without a formula first
        self.linearised = is_nonlinear(spec, spec.body, spec.objective)
        self.linearised_by = nonlinear_parts(spec, spec.body, spec.objective) if self.linearised else ()
        # Finite input spaces have finitely many counterexamples (none repeats), so the loop ends
        # with an exact answer; the cap only guards against the unexpected.
        self.finite = all(u.domain in ("int", "set") for u in spec.system.inputs) and spec.system.init.is_point
        # Disturbances of an exists-prefixed spec: the plan's are nature's, picked after its inputs
        # (a universal block of their own); every other trace's go with its inputs, as its quantifier says.
        sysm = spec.system
        self.nature = sysm.disturbances if spec.prefix[0].kind is C.QuantifierKind.EXISTS else ()
        self.controls = sysm.controls
        self.nominal = np.array([_nominal(sysm.inputs[k]) for k in self.nature])
        self.scenarios = 0  # disturbance sequences the last robust plan was re-solved against
        self.shared_drift = False  # the last robust plan was proved by shared drift (solve/tube.py)
        self._tube_try = False  # inside the tube's first try (its rounds say so)
        self.max_iterations = 100_000 if self.finite else limits.max_iterations
        self.rounds: list[Round] = []
        self.solves: list[SolveRecord] = []
        self.falsify_seconds = 0.0  # time in differential evolution
        self.relaxation_proofs: list[int] = []  # refinements of each decision made on a sound relaxation

    # ------------------------------------------------------------ building blocks
    def _solve(self, body, free: list[int], instances: list[dict], objective, robust: bool = False,
               min_robustness: float = 0.0, prove_first: bool = False, start: np.ndarray | None = None,
               carry: Carry | None = None, restriction: bool = False,
               pins: dict[int, Trace] | None = None, worst: bool = False,
               margin_cap: float | None = None) -> tuple[Answer, tuple[Instance, ...]]:
        """SolvePlan over decision traces ``free`` (positions, shared by all instances) and per-instance data.

        Each instance maps positions to a Trace (fixed), to :data:`COPY` (a fresh decision
        trace for that instance), to :class:`Tied` (the decision trace of a position in
        ``free``) or to :class:`Driven` (a fresh decision trace with the controls and start of
        a position in ``free`` and a disturbance sequence of its own); positions in ``free``
        are shared decisions. ``pins``: free positions whose controls and start are a given
        trace's (nature's search for a disturbance that breaks a candidate plan). The plan's
        own decision trace, when free and not pinned, has the nominal disturbance. ``worst``:
        the full margin, not any solution (nature's most violating disturbance); ``margin_cap``:
        else the margin's cap (None: the full margin).
        """
        n_dec = len(free)
        insts = []
        pins = pins or {}
        pin_list: list[Pin] = []
        shares: list[Share] = []
        for q, t in pins.items():
            pin_list.append(Pin(free.index(q), self.controls, t.inputs[:, list(self.controls)], t.states[0]))
        if self.nature and PLAN in free and PLAN not in pins:
            pin_list.append(Pin(free.index(PLAN), self.nature, self._nominal_w()))
        for inst in instances:
            src: list[Decision | Fixed] = []
            for q in range(len(self.spec.prefix)):
                if isinstance(inst.get(q), Driven):
                    drv = inst[q]
                    shares.append(Share(n_dec, free.index(drv.position), self.controls))
                    pin_list.append(Pin(n_dec, self.nature, drv.w))
                    src.append(Decision(n_dec))
                    n_dec += 1
                elif q in free:
                    src.append(Decision(free.index(q)))
                elif inst.get(q) == COPY:
                    src.append(Decision(n_dec))
                    n_dec += 1
                elif isinstance(inst.get(q), Tied):
                    src.append(Decision(free.index(inst[q].position)))
                else:
                    src.append(Fixed(inst[q].states))
            insts.append(Instance(tuple(src)))
        # Without an objective (counterexample searches, verify) any solution will do, not the
        # most robust one: proving a margin optimal is where the time goes when margins tie.
        # Plans for synth (an objective) and candidates on continuous inputs (robust to the
        # counterexamples so far) keep the full margin.
        cap = MARGIN_CAP if objective is None and not (robust and not self.finite) and not worst else margin_cap
        problem = Problem(self.spec, body, n_dec, tuple(insts), objective, cap, min_robustness=min_robustness,
                          restriction=restriction, prove_first=prove_first, pins=tuple(pin_list),
                          shares=tuple(shares), unbounded=tuple(free.index(q) for q in pins))
        out = solve_instances(problem, self.limits, self.backend, start=start, carry=carry)
        self.solves.extend(out.solves)
        if out.refinements is not None and out.truth is Truth.UNSAT:
            self.relaxation_proofs.append(out.refinements)
        return out, tuple(insts)

    def _robust_blocks(self, blocks: list[Block]) -> tuple[list[Block], list[Block]]:
        """``[E plan]`` and the blocks its check decides: nature's pick of the plan's disturbance, then the rest.

        The plan's own position is universal in the check (its controls and start pinned, its
        disturbance free), in one block with the next universal block when the plan is alone
        in the first block; the other traces of the first block come after it, in order.
        """
        E, A = C.QuantifierKind.EXISTS, C.QuantifierKind.FORALL
        with_plan = tuple(q for q in blocks[0].positions if q != PLAN)
        tail = blocks[1:]
        if with_plan:
            check = [Block(A, (PLAN,)), Block(E, with_plan)] + tail
        elif tail:
            check = [Block(A, (PLAN,) + tail[0].positions)] + tail[1:]
        else:
            check = [Block(A, (PLAN,))]
        return [Block(E, (PLAN,))], check

    def _tube(self, body: C.Formula, spread: np.ndarray | None = None) -> float | None:
        """How far any disturbance can move a row of ``body`` or a state bound on the plan's trace (None: not known).

        For affine dynamics the plan's deviation from its nominal run at step t is
        ``sum_k A^(t-1-k) E (w_k - nominal)``, at most ``sum_j |A^j E| r`` per state (``E`` the
        disturbance columns of ``B``, ``r`` the largest deviation each disturbance allows); a row
        ``sum_i c_i x_i + c`` of the plan's states moves by at most ``sum_i |c_i| dev_i``. The
        monitor's robustness is 1-Lipschitz in the rows, so a nominal run with a margin above the
        largest such move satisfies the body and keeps the bounds under every disturbance. None for
        nonlinear dynamics or rows that are not affine. ``spread``: each disturbance's deviation from
        its nominal value to use instead of the bounds' (chance mode: a random one's typical spread).
        """
        sysm = self.spec.system
        model = discrete_affine_model(sysm)
        if model is None:
            return None
        A, B, _ = model
        E = B[:, list(self.nature)]
        r = spread if spread is not None else np.array(
            [max(sysm.inputs[k].hi - v, v - sysm.inputs[k].lo) for k, v in zip(self.nature, self.nominal)])
        S, P = np.zeros_like(E), E.copy()
        for _ in range(self.spec.horizon):
            S, P = S + np.abs(P), A @ P
        dev = S @ r  # the largest deviation of each state, over the horizon (the sums only grow)
        worst = float(dev.max(initial=0.0))  # a state bound's row
        for a in atoms(body):
            for row in a.rows:
                lf = linear_form(row)
                if lf is None:
                    return None
                move = sum(abs(c) * dev[v.index] for v, c in lf[0].items() if v.trace == PLAN and v.kind == "x")
                worst = max(worst, float(move))
        return worst if np.isfinite(worst) else None

    def _shared_drift(self, block: Block, fixed: dict[int, Trace], body: C.Formula, objective,
                      min_robustness: float, costs: bool) -> Answer | None:
        """A robust plan of ``E block . body`` proved by shared drift (:mod:`.tube`), or None (no such plan found).

        The nominal runs (every trace at its nominal disturbance) must satisfy the body and the
        state bounds with every row lowered by what the disturbances can move it when each
        companion takes the plan's disturbance; then every disturbed run has companions. The
        plan is checked again by the monitor under sampled disturbances before it counts.
        """
        sysm = self.spec.system
        drift = tubes.drift_of(sysm, self.nature, self.nominal, self.spec.horizon)
        if drift is None:
            return None
        qs = list(block.positions)
        # The states no disturbance reaches run as in the nominal runs, which keep their bounds.
        full = C.And((body,) + tuple(self._stays(q, drift.drifting) for q in qs))
        tight = tubes.tighten(full, drift, frozenset(qs), len(sysm.states))
        if tight is None:
            return None
        t0 = time.perf_counter()
        # The nominal runs: the same spec with every disturbance held at its nominal value (an
        # input of one value), so that every strategy of the portfolio plans them as usual.
        nominal = {k: float(v) for k, v in zip(self.nature, self.nominal)}
        calm_inputs = tuple(dataclasses.replace(u, lo=nominal[k], hi=nominal[k], domain="set", values=(nominal[k],),
                                                disturbance=False, law=None) if k in nominal else u
                            for k, u in enumerate(sysm.inputs))
        calm = Cegis(dataclasses.replace(self.spec, system=dataclasses.replace(sysm, inputs=calm_inputs)),
                     self.limits, self.backend)
        out = calm.exists([block], fixed, tight, 0, objective, min_robustness)  # its "infeasible" proves nothing here
        self.solves.extend(calm.solves)
        self.rounds.extend(calm.rounds)
        self.falsify_seconds += calm.falsify_seconds
        note = "shared drift (each companion takes the plan's disturbance; margins from the tube): "
        if out.truth is not Truth.SAT:
            self._record(Round(level=0, round=0, candidate_robustness=None, counterexample_robustness=None,
                               source=CheckSource.NONE, seconds=time.perf_counter() - t0,
                               note=note + ("no plan with these margins" if out.truth is Truth.UNSAT
                                            else "no plan found")))
            return None
        traces = {q: out.traces[q] for q in qs}
        bad = tubes.spot_check(self.spec, full, traces, self.nature, self.nominal, SPOT_DRAWS, self.limits.seed)
        self._record(Round(level=0, round=0, candidate_robustness=None,
                           counterexample_robustness=None, source=CheckSource.TUBE,
                           seconds=time.perf_counter() - t0,
                           note=note + (f"proved; {SPOT_DRAWS} sampled disturbance sequences checked" if not bad
                                        else f"{bad} of {SPOT_DRAWS} sampled sequences break it: not used")))
        if bad:  # the argument's conclusion fails on a concrete run: never report it
            return None
        # The proof is the nominal runs' margins; no relaxation decided anything of this plan.
        self.shared_drift, self.scenarios, self.relaxation_proofs = True, 0, []
        return Answer(truth=Truth.SAT, exact=True, traces=traces, optimal=False, gap=None,
                      not_optimal=("not proved optimal: the plan is the best with the margins shared drift needs,"
                                   " and a plan with other companions may cost less") if costs else "")

    def _stays(self, q: int, only: frozenset[int] | None = None) -> C.Formula:
        """``G[0, N]`` trace ``q`` within every finite state bound: what a robust plan keeps, whatever nature does.

        Real-valued states may pass a bound by :data:`STAY_SLACK`, above the solvers' feasibility
        tolerance (a scenario the MILP keeps at a bound is not refuted again by that bound) and
        below a trace's (``traces.TOLERANCE``: a run that leaves by more is no trace). Integer
        states leave a bound by 1 or not at all, so their rows are exact (and on the lattice).
        ``only``: the bounds of these states alone.
        """
        rows = []
        slack = 0.0 if integer_states(self.spec.system) else STAY_SLACK
        for i, s in enumerate(self.spec.system.states):
            if only is not None and i not in only:
                continue
            x = C.Var("x", i, q)
            if np.isfinite(s.lo):
                rows.append(C.Binary("-", x, C.Const(s.lo - slack)))
            if np.isfinite(s.hi):
                rows.append(C.Binary("-", C.Const(s.hi + slack), x))
        if not rows:
            return C.BoolConst(True)
        name = self.spec.prefix[q].name
        inside = C.Atom(C.AtomKind.COMPARE, tuple(rows), False, f"{name} within its state bounds")
        return C.Always(0, self.spec.horizon, inside)

    def _nominal_w(self) -> np.ndarray:
        """The nominal disturbance sequence ``(N, number of disturbances)`` (see :func:`_nominal`)."""
        return np.broadcast_to(self.nominal, (self.spec.horizon, len(self.nature))).copy()

    @staticmethod
    def _carry(solved: tuple[Answer, tuple[Instance, ...]]) -> Carry | None:
        """A start for the next CEGIS re-solve from this one: what its instances had, the candidate left out.

        The next re-solve has these instances and one more (the new counterexample), so their
        formula variables and their own copies of the later traces keep their keys. The
        candidate's inputs are not carried: the new counterexample refutes them, so with them
        fixed the start could never be completed.
        """
        out, insts = solved
        if out.solution is None:
            return None
        enc, x = out.solution
        shared = {s.index for s in insts[0].sources if isinstance(s, Decision)}
        for inst in insts[1:]:
            shared &= {s.index for s in inst.sources if isinstance(s, Decision)}
        copies = sorted({s.index for inst in insts for s in inst.sources if isinstance(s, Decision)} - shared)
        keys = tuple(("trace", d) for d in copies) + tuple(("instance", i) for i in range(len(insts)))
        return Carry(enc, x, keys)

    @staticmethod
    def _traces(solved: tuple[Answer, tuple[Instance, ...]], positions: list[int],
                instance: int = 0) -> dict[int, Trace]:
        """Traces of the given positions in a solved plan (from its instance ``instance``)."""
        out, insts = solved
        c = out.judged
        assert c is not None  # called on plans and on undecided solves that kept their candidate
        inst = insts[instance]
        return {q: c.traces[src.index] for q in positions if isinstance(src := inst.sources[q], Decision)}

    def _record(self, it: Round) -> None:
        """Keep a CEGIS round for the report and tell a progress listener about it."""
        self.rounds.append(it)
        emit(Event("round", f"CEGIS level {it.level} round {it.round} ({it.source.value})", it.candidate_robustness,
                   it.seconds))

    # ------------------------------------------------------------ exists
    def exists(self, blocks: list[Block], fixed: dict[int, Trace], body: C.Formula, level: int = 0,
               objective: C.Objective | None = None, min_robustness: float = 0.0, restriction: bool = False,
               pins: dict[int, Trace] | None = None) -> Answer:
        """Decide ``E blocks[0] . blocks[1:] . body`` with ``fixed`` traces for earlier positions.

        ``objective`` and ``min_robustness`` (synth's) apply to the plans of ``blocks[0]``;
        ``pins``: positions of ``blocks[0]`` whose controls and start are given (see ``_solve``).
        With disturbances, the top level plans robustly: the plan's inputs first, then
        nature's disturbance of the plan (a universal block with the next one), then the
        rest of the prefix in order (:meth:`_robust_blocks`).
        """
        pins = pins or {}
        check_blocks, check_pins = blocks[1:], {}
        robust = bool(self.nature) and level == 0 and PLAN in blocks[0].positions and PLAN not in pins
        tube_try = robust and restriction and min_robustness > 0 and self._tube_try
        costs = objective is not None and any(t.kind is not C.ObjectiveTermKind.ROBUSTNESS for t in objective.terms)
        if robust and len(blocks) == 1 and (self.linearised or not costs) and not self._tube_try:
            # Companions that take the plan's own disturbance give a proof when the deviation is
            # affine: over nonlinear dynamics the only one (nature's check is linearised there, it
            # proves nothing); over linear dynamics a first try without a cost (with one, the loop's
            # plan is optimal among robust plans, and this one need not be).
            shared = self._shared_drift(blocks[0], fixed, body, objective, min_robustness, costs)
            if shared is not None:
                return shared
            stop = self.limits.stop_reason()
            if stop is not None:
                return Answer(truth=Truth.UNKNOWN, exact=False, reasons=(stop,))
        if robust and not restriction and not costs:
            tube = self._tube(body)
            if tube is not None and tube > min_robustness:
                # A first try on a restriction: a nominal plan whose margin (with the state bounds)
                # exceeds what any disturbance can move a row (``_tube``) holds under every one, so
                # nature's check usually refutes nothing; only its plans count. Not with a cost to
                # minimise: the margin costs more than robustness needs (the loop finds the optimum).
                self._tube_try = True
                try:
                    tight = self.exists(blocks, fixed, C.And((body, self._stays(PLAN))), level, objective, tube,
                                        restriction=True, pins=pins)
                finally:
                    self._tube_try = False
                if tight.truth is Truth.SAT:
                    return dataclasses.replace(tight, optimal=False, gap=None)
                if self.limits.stop_reason() is not None:
                    return tight
        if robust:
            blocks, check_blocks = self._robust_blocks(blocks)
        b0 = list(blocks[0].positions)
        if len(blocks) == 1 and not robust:
            solved = self._solve(body, b0, [dict(fixed)], objective, min_robustness=min_robustness,
                                 restriction=restriction, pins=pins)
            out = solved[0]
            if out.truth is Truth.SAT:
                return Answer(truth=Truth.SAT, exact=True, traces=self._traces(solved, b0), optimal=out.optimal,
                              not_optimal=out.not_optimal, gap=out.gap)
            if out.truth is Truth.UNSAT:
                return Answer(truth=Truth.UNSAT, exact=out.exact, reasons=() if out.exact else out.reasons)
            # No verdict; the best traces tried are kept so that reports can show what was reached
            # (they are labelled candidates: they do not satisfy the formula).
            if out.judged is None:
                return Answer(truth=Truth.UNKNOWN, exact=False, reasons=out.reasons)
            return Answer(truth=Truth.UNKNOWN, exact=False, traces=self._traces(solved, b0), reasons=out.reasons)
        b1 = list(check_blocks[0].positions)
        later = [q for b in check_blocks[1:] for q in b.positions]
        t0 = time.perf_counter()
        # Line 1 of Algorithm 2: every quantifier relaxed to 'exists' (implied by the formula);
        # nature's part of the plan relaxed to its nominal disturbance.
        others = [q for q in b1 if q not in b0]
        solved = self._solve(body, b0 + others + later, [dict(fixed)], objective, min_robustness=min_robustness,
                             restriction=restriction, pins=pins)
        first = solved[0]
        # A boundary candidate (best robustness 0, not decided) still asks the right question
        # of the universal traces: if none refutes it, it is a witness; if they do, their
        # counterexamples can still make the re-solve infeasible. So the loop goes on from it.
        if first.truth is not Truth.SAT and not _goes_on(first):
            self._record(Round(level=level, round=0, candidate_robustness=None, counterexample_robustness=None,
                               source=CheckSource.NONE, seconds=time.perf_counter() - t0,
                               note=("tube (a margin no disturbance uses up): " if tube_try else "relaxed problem: ")
                               + ("infeasible" if first.truth is Truth.UNSAT else "unknown")))
            if first.truth is Truth.UNSAT:
                return Answer(truth=Truth.UNSAT, exact=first.exact, reasons=() if first.exact else first.reasons)
            return Answer(truth=Truth.UNKNOWN, exact=False, reasons=first.reasons)
        candidate = self._traces(solved, b0)
        companions = self._traces(solved, others + later)
        domain: list[dict[int, Trace | Tied | Driven]] = [{q: companions[q] for q in others}]
        if robust:  # the nominal scenario first: the plan as it runs without disturbance
            domain[0][PLAN] = Driven(PLAN, self._nominal_w())
            check_pins = {PLAN: candidate[PLAN]}
        # The instance whose companions are reported: a robust plan is shown in its nominal
        # scenario (the first), an alternation with the last counterexample's.
        shown = 0 if robust else None
        exact = True
        reasons: tuple[str, ...] = ()
        assert first.judged is not None  # a plan, or a boundary that goes on, carries its candidate
        cand_rob = first.judged.robustness
        # The candidate minimises the objective over a relaxation of the sentence (fewer universal
        # traces); once no counterexample exists, it is a plan, so it minimises it over the plans.
        # Not with a robustness term: that is measured against the counterexamples so far, and
        # the sentence's robustness over every universal trace may be lower.
        by_cost = objective is not None and not any(t.kind is C.ObjectiveTermKind.ROBUSTNESS
                                                    for t in objective.terms)
        optimal = first.optimal and by_cost
        # The candidate's own proved gap: its bound is over the relaxation, so below every plan's cost too.
        gap, not_optimal = (first.gap, first.not_optimal) if by_cost else (None, "")
        for rnd in range(1, self.max_iterations + 1):
            stop = self.limits.stop_reason()
            if stop is not None:
                return Answer(truth=Truth.UNKNOWN, exact=False, traces=candidate, reasons=reasons + (stop,))
            t0 = time.perf_counter()
            given = {q: t for q, t in candidate.items() if q not in check_pins}
            check = self.forall(check_blocks, {**fixed, **given}, body, level + 1,
                                pins={q: candidate[q] for q in check_pins})
            if check.truth is Truth.UNKNOWN:
                self._record(Round(level=level, round=rnd, candidate_robustness=cand_rob,
                                   counterexample_robustness=None, source=CheckSource.NONE,
                                   seconds=time.perf_counter() - t0, note="the counterexample check could not decide"))
                return Answer(truth=Truth.UNKNOWN, exact=False, traces=candidate, reasons=check.reasons)
            assert check.source is not None  # a decided check says what decided it
            if check.truth is Truth.SAT:
                exact = exact and check.exact
                reasons += check.reasons
                self._record(Round(level=level, round=rnd, candidate_robustness=cand_rob,
                                   counterexample_robustness=None, source=check.source,
                                   seconds=time.perf_counter() - t0,
                                   note="no counterexample" + ("" if check.exact else " found (not proved)")))
                self.scenarios = len(domain) if robust else 0
                return Answer(truth=Truth.SAT, exact=exact, traces={**candidate, **companions}, reasons=reasons,
                              optimal=exact and optimal, gap=gap if exact else None, not_optimal=not_optimal)
            cex = {q: check.traces[q] for q in b1}
            # The plan's run in a counterexample stands for nature's disturbance sequence alone.
            scenario = {q: Driven(q, cex.pop(q).inputs[:, list(self.nature)]) for q in check_pins}
            self._record(Round(level=level, round=rnd, candidate_robustness=cand_rob,
                               counterexample_robustness=check.robustness, source=check.source,
                               seconds=time.perf_counter() - t0))
            if any(all(cex[q].same_as(c[q]) for q in others)
                   and all(isinstance(v := u[q], Driven) and np.array_equal(scenario[q].w, v.w) for q in scenario)
                   for u, c in ((u, _resolve(u, candidate)) for u in domain)):
                # With more than one alternation after this block the relaxed re-solve cannot
                # exclude a counterexample it has seen: stop rather than loop.
                return Answer(truth=Truth.UNKNOWN, exact=False, traces=candidate,
                              reasons=("a counterexample repeated: the candidate solve relaxes the quantifiers"
                                       " after the next block, so it cannot exclude it",))
            # A counterexample that copies the candidate stands for every candidate (Tied).
            domain.append({**_generalise(cex, candidate), **scenario})
            # Re-solve: one copy of the body per counterexample, later traces copied per instance.
            instances = [{**fixed, **u, **{q: COPY for q in later}} for u in domain]
            # From the second re-solve on, the last one's instances are this one's first ones.
            carry = self._carry(solved) if rnd > 1 else None
            solved = self._solve(body, b0, instances, objective, robust=True, min_robustness=min_robustness,
                                 restriction=restriction, carry=carry, pins=pins)
            nxt = solved[0]
            if nxt.truth is Truth.UNSAT:
                return Answer(truth=Truth.UNSAT, exact=exact and nxt.exact,
                              reasons=reasons + (() if nxt.exact else nxt.reasons))
            if nxt.truth is not Truth.SAT and not _goes_on(nxt):
                return Answer(truth=Truth.UNKNOWN, exact=False, traces=candidate, reasons=reasons + nxt.reasons)
            candidate = self._traces(solved, b0)
            k = len(domain) - 1 if shown is None else shown
            companions = {**_resolve(domain[k], candidate), **self._traces(solved, later, instance=k)}
            assert nxt.judged is not None  # a plan, or a boundary that goes on, carries its candidate
            cand_rob = nxt.judged.robustness
            optimal = nxt.optimal and by_cost
            gap, not_optimal = (nxt.gap, nxt.not_optimal) if by_cost else (None, "")
        return Answer(truth=Truth.UNKNOWN, exact=False, traces=candidate,
                      reasons=(f"the CEGIS loop reached its budget of {self.max_iterations} iterations"
                               " (option max_iterations)",))

    # ------------------------------------------------------------ forall
    def forall(self, blocks: list[Block], fixed: dict[int, Trace], body: C.Formula, level: int = 0,
               pins: dict[int, Trace] | None = None) -> Answer:
        """Decide ``A blocks[0] . blocks[1:] . body``; when false, ``traces`` is a counterexample.

        ``pins``: positions of ``blocks[0]`` whose controls and start are given: the search
        is over their disturbances (nature's check of a robust candidate).
        """
        pins = pins or {}
        b0 = list(blocks[0].positions)
        if pins:  # nature wins too where the plan's run leaves the state bounds
            body = C.And((body,) + tuple(self._stays(q) for q in pins))
        if len(blocks) > 1:
            d = self.exists(_dual(blocks), fixed, C.Not(body), level, pins=pins)
            if d.truth is Truth.UNKNOWN:
                return Answer(truth=Truth.UNKNOWN, exact=False, reasons=d.reasons)
            return Answer(truth=d.truth.negated, exact=d.exact, traces=d.traces if d.truth is Truth.SAT else {},
                          reasons=d.reasons, source=CheckSource.RECURSION)
        # CountCheck: the most violating assignment of the universal block.
        fixed_states = {q: t.states for q, t in fixed.items()}
        t_de = time.perf_counter()
        pinned = {b0.index(q): (self.controls, t.inputs[:, list(self.controls)], t.states[0]) for q, t in pins.items()}
        # Nature's check over linear dynamics skips the falsifier: the MILP's most violating
        # disturbance (a corner, mostly) refutes more candidates as a scenario than the first
        # violating one the falsifier meets.
        worst = bool(pins) and not self.linearised
        found = None if worst else first_counterexample(self.spec, body, fixed_states, b0, seed=self.limits.seed,
                                                        stop=self.limits.stop_reason, pinned=pinned).counterexample
        self.falsify_seconds += time.perf_counter() - t_de
        if found is not None:
            witness = dict(zip(b0, found.traces))
            return Answer(truth=Truth.UNSAT, exact=True, traces=witness, source=CheckSource.DE,
                          robustness=found.robustness)
        # A counterexample is often a near copy of a trace it is checked against (a companion that
        # waits a step): over nonlinear dynamics its search starts from that trace's inputs.
        start = None
        if fixed and self.linearised:
            first = fixed[min(fixed)]
            start = np.repeat(first.inputs[None], len(b0), axis=0)
        solved = self._solve(C.Not(body), b0, [dict(fixed)], None, prove_first=True, start=start, pins=pins,
                             worst=worst)
        out = solved[0]
        source = (CheckSource.RELAXED_MILP if out.refinements is not None
                  else CheckSource.LINEARISED_MILP if out.linearised else CheckSource.MILP)
        # The search is a plan for the negated body: its SAT is a counterexample, so the sentence is UNSAT.
        if out.truth is Truth.SAT:
            assert out.judged is not None  # a plan carries its traces
            return Answer(truth=Truth.UNSAT, exact=True, traces=self._traces(solved, b0), source=source,
                          robustness=-out.judged.robustness)
        if out.truth is Truth.UNSAT and out.exact:
            return Answer(truth=Truth.SAT, exact=True, source=source)
        stop = self.limits.stop_reason()
        if stop is not None:
            return Answer(truth=Truth.UNKNOWN, exact=False,
                          reasons=(f"no counterexample found before the search stopped: {stop}",))
        why = ("no counterexample found by differential evolution or sequential linearisation"
               if out.linearised else f"no counterexample found by differential evolution; the MILP: {out.message}")
        if out.relaxation:
            why += f"; no proof: {out.relaxation}"
        return Answer(truth=Truth.SAT, exact=False, reasons=(why,), source=CheckSource.NONE)
