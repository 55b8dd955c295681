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

import time
from dataclasses import dataclass

import numpy as np

from .. import core as C
from .. import tolerances
from ..semantics.traces import Trace
from . import backends
from .backends import SolverBackend
from .falsify import first_counterexample
from .limits import Limits
from .answer import Answer, SolveRecord
from .plan import Carry, is_nonlinear, nonlinear_parts
from .portfolio import solve_instances
from .problem import Decision, Fixed, Instance, Problem
from .progress import Event, emit
from .verdict import CheckSource, Truth

MARGIN_CAP = tolerances.ANY_SOLUTION_CAP  # see Cegis._solve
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


def _resolve(instance: dict, traces: dict[int, Trace]) -> dict[int, Trace]:
    """An instance description's concrete traces, its ties read from ``traces`` (a candidate's)."""
    return {q: traces[v.position] if isinstance(v, Tied) else v for q, v in instance.items()}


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
        self.max_iterations = 100_000 if self.finite else limits.max_iterations
        self.rounds: list[Round] = []
        self.solves: list[SolveRecord] = []
        self.falsify_seconds = 0.0  # time in differential evolution
        self.relaxation_proofs: list[int] = []  # refinements of each decision made on a sound relaxation

    # ------------------------------------------------------------ building blocks
    def _solve(self, body, free: list[int], instances: list[dict], objective, robust: bool = False,
               min_robustness: float = 0.0, prove_first: bool = False, start: np.ndarray | None = None,
               carry: Carry | None = None, restriction: bool = False) -> tuple[Answer, tuple[Instance, ...]]:
        """SolvePlan over decision traces ``free`` (positions, shared by all instances) and per-instance data.

        Each instance maps positions to a Trace (fixed), to :data:`COPY` (a fresh decision
        trace for that instance) or to :class:`Tied` (the decision trace of a position in
        ``free``); positions in ``free`` are shared decisions.
        """
        n_dec = len(free)
        insts = []
        for inst in instances:
            src: list[Decision | Fixed] = []
            for q in range(len(self.spec.prefix)):
                if q in free:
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
        cap = MARGIN_CAP if objective is None and not (robust and not self.finite) else None
        problem = Problem(self.spec, body, n_dec, tuple(insts), objective, cap, min_robustness=min_robustness,
                          restriction=restriction,
                          prove_first=prove_first)
        out = solve_instances(problem, self.limits, self.backend, start=start, carry=carry)
        self.solves.extend(out.solves)
        if out.refinements is not None and out.truth is Truth.UNSAT:
            self.relaxation_proofs.append(out.refinements)
        return out, tuple(insts)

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
               objective: C.Objective | None = None, min_robustness: float = 0.0, restriction: bool = False) -> Answer:
        """Decide ``E blocks[0] . blocks[1:] . body`` with ``fixed`` traces for earlier positions.

        ``objective`` and ``min_robustness`` (synth's) apply to the plans of ``blocks[0]``.
        """
        b0 = list(blocks[0].positions)
        if len(blocks) == 1:
            solved = self._solve(body, b0, [dict(fixed)], objective, min_robustness=min_robustness,
                                 restriction=restriction)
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
        b1 = list(blocks[1].positions)
        later = [q for b in blocks[2:] for q in b.positions]
        t0 = time.perf_counter()
        # Line 1 of Algorithm 2: every quantifier relaxed to 'exists' (implied by the formula).
        solved = self._solve(body, b0 + b1 + later, [dict(fixed)], objective, min_robustness=min_robustness,
                             restriction=restriction)
        first = solved[0]
        # A boundary candidate (best robustness 0, not decided) still asks the right question
        # of the universal traces: if none refutes it, it is a witness; if they do, their
        # counterexamples can still make the re-solve infeasible. So the loop goes on from it.
        if first.truth is not Truth.SAT and not _goes_on(first):
            self._record(Round(level=level, round=0, candidate_robustness=None, counterexample_robustness=None,
                               source=CheckSource.NONE, seconds=time.perf_counter() - t0,
                               note="relaxed problem: " + ("infeasible" if first.truth is Truth.UNSAT else "unknown")))
            if first.truth is Truth.UNSAT:
                return Answer(truth=Truth.UNSAT, exact=first.exact, reasons=() if first.exact else first.reasons)
            return Answer(truth=Truth.UNKNOWN, exact=False, reasons=first.reasons)
        candidate = self._traces(solved, b0)
        companions = self._traces(solved, b1 + later)
        domain: list[dict[int, Trace | Tied]] = [{q: companions[q] for q in b1}]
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
            check = self.forall(blocks[1:], {**fixed, **candidate}, body, level + 1)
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
                return Answer(truth=Truth.SAT, exact=exact, traces={**candidate, **companions}, reasons=reasons,
                              optimal=exact and optimal, gap=gap if exact else None, not_optimal=not_optimal)
            cex = {q: check.traces[q] for q in b1}
            self._record(Round(level=level, round=rnd, candidate_robustness=cand_rob,
                               counterexample_robustness=check.robustness, source=check.source,
                               seconds=time.perf_counter() - t0))
            if any(all(cex[q].same_as(c[q]) for q in b1) for c in (_resolve(u, candidate) for u in domain)):
                # With more than one alternation after this block the relaxed re-solve cannot
                # exclude a counterexample it has seen: stop rather than loop.
                return Answer(truth=Truth.UNKNOWN, exact=False, traces=candidate,
                              reasons=("a counterexample repeated: the candidate solve relaxes the quantifiers"
                                       " after the next block, so it cannot exclude it",))
            # A counterexample that copies the candidate stands for every candidate (Tied).
            domain.append(_generalise(cex, candidate))
            # Re-solve: one copy of the body per counterexample, later traces copied per instance.
            instances = [{**fixed, **u, **{q: COPY for q in later}} for u in domain]
            # From the second re-solve on, the last one's instances are this one's first ones.
            carry = self._carry(solved) if rnd > 1 else None
            solved = self._solve(body, b0, instances, objective, robust=True, min_robustness=min_robustness,
                                 restriction=restriction,
                                 carry=carry)
            nxt = solved[0]
            if nxt.truth is Truth.UNSAT:
                return Answer(truth=Truth.UNSAT, exact=exact and nxt.exact,
                              reasons=reasons + (() if nxt.exact else nxt.reasons))
            if nxt.truth is not Truth.SAT and not _goes_on(nxt):
                return Answer(truth=Truth.UNKNOWN, exact=False, traces=candidate, reasons=reasons + nxt.reasons)
            candidate = self._traces(solved, b0)
            companions = {**_resolve(domain[-1], candidate), **self._traces(solved, later, instance=len(domain) - 1)}
            assert nxt.judged is not None  # a plan, or a boundary that goes on, carries its candidate
            cand_rob = nxt.judged.robustness
            optimal = nxt.optimal and by_cost
            gap, not_optimal = (nxt.gap, nxt.not_optimal) if by_cost else (None, "")
        return Answer(truth=Truth.UNKNOWN, exact=False, traces=candidate,
                      reasons=(f"the CEGIS loop reached its budget of {self.max_iterations} iterations"
                               " (option max_iterations)",))

    # ------------------------------------------------------------ forall
    def forall(self, blocks: list[Block], fixed: dict[int, Trace], body: C.Formula, level: int = 0) -> Answer:
        """Decide ``A blocks[0] . blocks[1:] . body``; when false, ``traces`` is a counterexample."""
        b0 = list(blocks[0].positions)
        if len(blocks) > 1:
            d = self.exists(_dual(blocks), fixed, C.Not(body), level)
            if d.truth is Truth.UNKNOWN:
                return Answer(truth=Truth.UNKNOWN, exact=False, reasons=d.reasons)
            return Answer(truth=d.truth.negated, exact=d.exact, traces=d.traces if d.truth is Truth.SAT else {},
                          reasons=d.reasons, source=CheckSource.RECURSION)
        # CountCheck: the most violating assignment of the universal block.
        fixed_states = {q: t.states for q, t in fixed.items()}
        t_de = time.perf_counter()
        found = first_counterexample(self.spec, body, fixed_states, b0, seed=self.limits.seed,
                                     stop=self.limits.stop_reason).counterexample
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
        solved = self._solve(C.Not(body), b0, [dict(fixed)], None, prove_first=True, start=start)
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
