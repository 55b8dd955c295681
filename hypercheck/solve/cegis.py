"""Quantifier alternation: Algorithm 2 of the seed paper (recursive counterexample-guided synthesis).

The prefix is split into blocks of equal quantifiers.  ``exists(blocks, fixed, body)``
decides ``E B0 . rest . body`` given concrete traces for the earlier positions:

* one block: SolvePlan;
* otherwise CEGIS: a first candidate from SolvePlan with every later quantifier
  relaxed to ``exists``; then repeatedly check the candidate against
  ``A B1 . rest`` (``forall``), add the counterexample to the finite candidate
  domain of B1, and re-solve the candidate against every counterexample so far
  (one copy of the body per counterexample, each with its own copies of the
  later existential traces, and one margin maximised across all of them).

``forall(blocks, fixed, body)`` decides ``A B0 . rest . body``:

* one block (CountCheck): differential evolution first, then the exact MILP on
  the negated body (for linear dynamics its "no solution" is a proof; for
  nonlinear dynamics sequential linearisation, which proves nothing);
* otherwise by duality: ``A B0 . rest . phi`` holds iff
  ``E B0 . dual(rest) . !phi`` does not.

Every decision records whether it is exact, and why not when it is not.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .. import core as C
from .encode import Instance
from .falsify import falsify
from .plan import PlanOutcome, solve_instances

MARGIN_CAP = 1e-3  # see Cegis._solve


@dataclass(frozen=True)
class Block:
    kind: str  # "exists" | "forall"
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


def _dual(blocks: list[Block]) -> list[Block]:
    flip = {"exists": "forall", "forall": "exists"}
    return [Block(flip[b.kind], b.positions) for b in blocks]


@dataclass
class Trace:
    """A concrete trace for one prefix position."""

    inputs: np.ndarray  # (N, nu)
    x0: np.ndarray  # (nx,)
    states: np.ndarray  # (N+1, nx), on the true dynamics

    def same_as(self, other: "Trace") -> bool:
        return bool(np.allclose(self.inputs, other.inputs, atol=1e-9) and np.allclose(self.x0, other.x0, atol=1e-9))


@dataclass
class Iteration:
    """One round of a CEGIS loop, for reports."""

    level: int
    round: int
    candidate_robustness: float | None
    counterexample_robustness: float | None
    source: str  # "DE", "MILP", "linearised MILP", "recursion" or "none"
    seconds: float
    note: str = ""


@dataclass
class Decision:
    value: bool | None  # None: unknown
    exact: bool
    witness: dict[int, Trace] = field(default_factory=dict)  # traces of the first block (and companions)
    reasons: list[str] = field(default_factory=list)  # why the decision is not exact (or not made)
    source: str = ""  # how a counterexample check decided: "DE", "MILP", "linearised MILP", "recursion"
    robustness: float | None = None  # a counterexample's robustness of the body


class Cegis:
    def __init__(self, spec: C.Spec, *, objective: C.Objective | None = None, time_limit=None, mip_gap=None,
                 lin_iterations=None, max_iterations=None):
        self.spec = spec
        self.objective = objective
        self.time_limit = time_limit
        self.mip_gap = mip_gap
        self.lin_iterations = lin_iterations
        finite = all(u.domain in ("int", "set") for u in spec.system.inputs) and spec.system.init.is_point
        # Finite input spaces have finitely many counterexamples (none repeats), so the loop ends
        # with an exact answer; the cap only guards against the unexpected.
        self.finite = finite
        self.max_iterations = 100_000 if finite else (max_iterations or spec.options.max_iterations)
        self.iterations: list[Iteration] = []
        self.solves: list = []  # every SolveRecord, in order
        self.falsify_seconds = 0.0  # time in differential evolution
        self.milp_calls = 0
        self.de_evaluations = 0
        self.seed = spec.options.seed

    # ------------------------------------------------------------ building blocks
    def _solve(self, body, free: list[int], instances: list[dict], objective,
               robust: bool = False) -> tuple[PlanOutcome, list]:
        """SolvePlan over decision traces ``free`` (positions, shared by all instances) and per-instance data.

        Each instance maps positions to a Trace (fixed) or to the string "copy" (a fresh
        decision trace for that instance); positions in ``free`` are shared decisions.
        """
        n_dec = len(free)
        insts = []
        for inst in instances:
            src = []
            for q in range(len(self.spec.prefix)):
                if q in free:
                    src.append(free.index(q))
                elif inst.get(q) == "copy":
                    src.append(n_dec)
                    n_dec += 1
                else:
                    src.append(inst[q].states)
            insts.append(Instance(tuple(src)))
        # Without an objective (counterexample searches, verify) any solution will do, not the
        # most robust one: proving a margin optimal is where the time goes when margins tie.
        # Plans for synth (an objective) and candidates on continuous inputs (robust to the
        # counterexamples so far) keep the full margin.
        cap = MARGIN_CAP if objective is None and not (robust and not self.finite) else None
        out = solve_instances(self.spec, body, n_dec, insts, objective=objective, time_limit=self.time_limit,
                              mip_gap=self.mip_gap, iterations=self.lin_iterations, margin_cap=cap)
        self.milp_calls += len(out.solves)
        self.solves.extend(out.solves)
        return out, insts

    @staticmethod
    def _traces(solved: tuple[PlanOutcome, list], positions: list[int], instance: int = 0) -> dict[int, Trace]:
        """Traces of the given positions in a solved plan (from its instance ``instance``)."""
        out, insts = solved
        c = out.candidate
        inst = insts[instance]
        res = {}
        for q in positions:
            d = inst.sources[q]
            if isinstance(d, (int, np.integer)):
                res[q] = Trace(c.inputs[d], c.x0[d], c.traces[d])
        return res

    def _record(self, it: Iteration) -> None:
        """Keep a CEGIS round for the report and tell a progress listener about it."""
        from .progress import Event, emit

        self.iterations.append(it)
        emit(Event("round", f"CEGIS level {it.level} round {it.round} ({it.source})", it.candidate_robustness,
                   it.seconds))

    # ------------------------------------------------------------ exists
    def exists(self, blocks: list[Block], fixed: dict[int, Trace], body: C.Formula, level: int = 0,
               objective=None) -> Decision:
        """Decide ``E blocks[0] . blocks[1:] . body`` with ``fixed`` traces for earlier positions."""
        b0 = list(blocks[0].positions)
        if len(blocks) == 1:
            solved = self._solve(body, b0, [dict(fixed)], objective)
            out = solved[0]
            if out.status == "plan":
                return Decision(True, True, self._traces(solved, b0))
            if out.status == "infeasible":
                return Decision(False, out.how == "proved", reasons=[] if out.how == "proved" else [out.message])
            # No verdict; the best traces tried are kept so that reports can show what was reached
            # (they are labelled candidates: they do not satisfy the formula).
            best = self._traces(solved, b0) if out.candidate is not None else {}
            return Decision(None, False, best, reasons=[out.message])
        b1 = list(blocks[1].positions)
        later = [q for b in blocks[2:] for q in b.positions]
        t0 = time.perf_counter()
        # Line 1 of Algorithm 2: every quantifier relaxed to 'exists' (implied by the formula).
        solved = self._solve(body, b0 + b1 + later, [dict(fixed)], objective)
        first = solved[0]
        if first.status != "plan":
            self._record(Iteration(level, 0, None, None, "none", time.perf_counter() - t0,
                                             f"relaxed problem: {first.status}"))
            if first.status == "infeasible":
                return Decision(False, first.how == "proved",
                                reasons=[] if first.how == "proved" else [first.message])
            return Decision(None, False, reasons=[first.message])
        candidate = self._traces(solved, b0)
        companions = self._traces(solved, b1 + later)
        domain: list[dict[int, Trace]] = [{q: companions[q] for q in b1}]
        exact = True
        reasons: list[str] = []
        cand_rob = first.candidate.robustness
        for rnd in range(1, self.max_iterations + 1):
            t0 = time.perf_counter()
            check = self.forall(blocks[1:], {**fixed, **candidate}, body, level + 1)
            if check.value is None:
                self._record(Iteration(level, rnd, cand_rob, None, "none", time.perf_counter() - t0,
                                                 "the counterexample check could not decide"))
                return Decision(None, False, candidate, reasons=check.reasons)
            if check.value:
                exact = exact and check.exact
                reasons += check.reasons
                self._record(Iteration(level, rnd, cand_rob, None, check.source, time.perf_counter() - t0,
                                                 "no counterexample" + ("" if check.exact else " found (not proved)")))
                return Decision(True, exact, {**candidate, **companions}, reasons)
            cex = {q: check.witness[q] for q in b1}
            self._record(Iteration(level, rnd, cand_rob, check.robustness, check.source,
                                             time.perf_counter() - t0))
            if any(all(cex[q].same_as(u[q]) for q in b1) for u in domain):
                # With more than one alternation after this block the relaxed re-solve cannot
                # exclude a counterexample it has seen: stop rather than loop.
                return Decision(None, False, candidate,
                                reasons=["a counterexample repeated: the candidate solve relaxes the quantifiers"
                                         " after the next block, so it cannot exclude it"])
            domain.append(cex)
            # Re-solve: one copy of the body per counterexample, later traces copied per instance.
            instances = [{**fixed, **u, **{q: "copy" for q in later}} for u in domain]
            t0 = time.perf_counter()
            solved = self._solve(body, b0, instances, objective, robust=True)
            nxt = solved[0]
            if nxt.status == "infeasible":
                return Decision(False, exact and nxt.how == "proved",
                                reasons=reasons + ([] if nxt.how == "proved" else [nxt.message]))
            if nxt.status != "plan":
                return Decision(None, False, candidate, reasons=reasons + [nxt.message])
            candidate = self._traces(solved, b0)
            companions = {**domain[-1], **self._traces(solved, later, instance=len(domain) - 1)}
            cand_rob = nxt.candidate.robustness
        return Decision(None, False, candidate,
                        reasons=[f"the CEGIS loop reached its budget of {self.max_iterations} iterations"
                                 " (option max_iterations)"])

    # ------------------------------------------------------------ forall
    def forall(self, blocks: list[Block], fixed: dict[int, Trace], body: C.Formula, level: int) -> Decision:
        """Decide ``A blocks[0] . blocks[1:] . body``; when false, ``witness`` is a counterexample."""
        b0 = list(blocks[0].positions)
        if len(blocks) > 1:
            d = self.exists(_dual(blocks), fixed, C.Not(body), level)
            if d.value is None:
                return Decision(None, False, reasons=d.reasons)
            return Decision(not d.value, d.exact, d.witness if d.value else {}, d.reasons, source="recursion")
        # CountCheck: the most violating assignment of the universal block.
        fixed_states = {q: t.states for q, t in fixed.items()}
        seeds = []
        t_de = time.perf_counter()
        found = falsify(self.spec, body, fixed_states, b0, seeds, seed=self.seed)
        self.falsify_seconds += time.perf_counter() - t_de
        if found is not None:
            witness = {q: Trace(found.inputs[i], found.x0[i], found.traces[i]) for i, q in enumerate(b0)}
            self.de_evaluations += found.evaluations
            return Decision(False, True, witness, source="DE", robustness=found.robustness)
        solved = self._solve(C.Not(body), b0, [dict(fixed)], None)
        out = solved[0]
        if out.status == "plan":
            return Decision(False, True, self._traces(solved, b0),
                            source="linearised MILP" if out.linearised else "MILP",
                            robustness=-out.candidate.robustness)
        if out.status == "infeasible" and out.how == "proved":
            return Decision(True, True, source="MILP")
        why = ("no counterexample found by differential evolution or sequential linearisation"
               if out.linearised else f"no counterexample found by differential evolution; the MILP: {out.message}")
        return Decision(True, False, reasons=[why], source="none")
