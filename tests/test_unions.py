"""Unions of boxes and ``F`` windows in every formulation: optima against brute force, and the hull's rows.

Each formulation of :class:`hypercheck.solve.encode.Formulation` (the convex-hull or big-M form
of a union of polytopes and of a union of faces; ``F`` as free binaries, exactly one, or the
"reached by" chain; the alternatives of ``|`` and ``U`` chosen exactly once or at least once) must
give the same MILP optimum: phase 1's ``max rho`` is the best
robustness over every trace, which brute force computes with the monitor over every input
sequence of a small integer system.  The Boolean mode (non-strict rows at 0, the margin over
the strict ones) must be positive exactly when some trace satisfies the formula.
"""

from __future__ import annotations

import random

import numpy as np
import pytest
from systems import SYSTEMS, all_traces

from hypercheck import api
from hypercheck.semantics.monitor import robustness as monitor_robustness
from hypercheck.semantics.monitor import satisfaction as monitor_satisfaction
from hypercheck.solve import backends
from hypercheck.solve.backends import SolveStatus
from hypercheck.solve.encode import Formulation, Margins, encode
from hypercheck.solve.limits import Limits
from hypercheck.solve.plan import instances_of
from hypercheck.solve.problem import Problem

FORMULATIONS = [
    Formulation(),  # the defaults
    Formulation("bigm", "bigm", "hull", "any"),  # the defaults before exactly-one choices
    Formulation("bigm", "bigm", "free", "any"),
    Formulation("hull", "bigm", "free"),
    Formulation("hull", "hull", "one"),
    Formulation("bigm", "hull", "chain", "any"),
    Formulation("hull", "hull", "chain"),
]


class UnionGen:
    """Random formulas whose leaves are unions of boxes (some negated), over one or two traces."""

    def __init__(self, rng: random.Random, traces: list[str], dim: int):
        self.r, self.traces, self.dim = rng, traces, dim

    def bound(self) -> float:
        # Half-integers mostly (robustness never exactly 0), integers sometimes (boundary cases).
        return self.r.randint(-3, 2) + (0.5 if self.r.random() < 0.7 else 0.0)

    def box(self) -> str:
        sides = []
        for _ in range(self.dim):
            lo = self.bound()
            sides.append(f"[{lo}, {lo + self.r.randint(1, 3)}]")
        return f"box({' x '.join(sides)})"

    def member(self) -> str:
        a = self.r.choice(self.traces)
        return f"{a}.p {'not in' if self.r.random() < 0.2 else 'in'} {self.box()}"

    def union(self) -> str:
        u = " | ".join(f"({self.member()})" for _ in range(self.r.randint(2, 3)))
        return f"!({u})" if self.r.random() < 0.25 else f"({u})"

    def formula(self, budget: int, size: int) -> str:
        r = self.r
        if size <= 1 or budget <= 0:
            return self.union()
        k = r.randrange(5)
        if k == 0:
            return f"({self.formula(budget, size - 1)}) & ({self.union()})"
        if k == 1:
            return f"({self.formula(budget, size - 1)}) | ({self.union()})"
        lo = r.randint(0, budget)
        hi = r.randint(lo, budget)
        if k == 2:
            return f"F[{lo}, {hi}] ({self.formula(budget - hi, size - 1)})"
        if k == 3:
            return f"G[{lo}, {hi}] ({self.formula(budget - hi, size - 1)})"
        return f"({self.union()}) U[{lo}, {hi}] ({self.formula(budget - hi, size - 1)})"


def _cases(count: int, seed: int):
    rng = random.Random(seed)
    out = []
    for i in range(count):
        name = ("plane", "walk", "walk2")[i % 3]
        text, _, dim = SYSTEMS["walk" if name == "walk2" else name]
        traces = ["a", "b"] if name == "walk2" else ["a"]
        horizon = 3
        body = UnionGen(rng, traces, dim).formula(horizon, rng.randint(1, 3))
        prefix = " ".join(f"exists {t}." for t in traces)
        out.append(pytest.param(text + f"horizon {horizon}\nformula {prefix} {body}\n", id=f"{i}-{name}"))
    return out


CASES = _cases(36, 20261215)


def _brute_force(spec):
    """(best robustness, some trace satisfies) over every combination of traces."""
    states = all_traces(spec)
    n = len(spec.prefix)
    idx = np.array(np.meshgrid(*[np.arange(len(states))] * n, indexing="ij")).reshape(n, -1)
    sigs = [states[i] for i in idx]
    return float(monitor_robustness(spec.body, sigs)[:, 0].max()), bool(monitor_satisfaction(spec.body, sigs)[:, 0].any())


def _solve(spec, solver, formulation, margins) -> tuple[float | None, bool]:
    """(the MILP's maximum margin, or None when infeasible; whether the solver proved it the maximum).

    scipy's HiGHS sometimes solves a model only with its rows scaled, and that path's "optimal"
    is not taken (``SolveStatus.FEASIBLE``): its value is then a solution's, at most the maximum.
    """
    n, inst = instances_of(spec, {})
    enc = encode(Problem(spec, spec.body, n, inst), margins=margins, formulation=formulation)
    if enc.infeasible:
        return None, True
    res = backends.get(solver).solve(enc.milp, Limits.of(spec.options, mip_gap=0.0))
    if res.status is SolveStatus.INFEASIBLE:
        return None, True
    assert res.status in (SolveStatus.OPTIMAL, SolveStatus.FEASIBLE), res.message
    return -res.objective, res.status is SolveStatus.OPTIMAL


@pytest.mark.parametrize("text", CASES)
def test_every_formulation_gives_the_brute_force_optimum(text, solver):
    spec = api.loads(text)
    best, _ = _brute_force(spec)
    for f in FORMULATIONS:
        # Phase 1 without a floor: the margin ranges over every value a row can take, so
        # max rho is the best robustness even when it is negative (up to the solvers' 1e-6 tolerance).
        got, proved = _solve(spec, solver, f, Margins("shared"))
        assert got is not None, f
        if proved:
            assert got == pytest.approx(best, abs=1e-5), (f, got, best)
        else:  # a solution, not a proved maximum: never above the brute-force one
            assert got <= best + 1e-5, (f, got, best)


@pytest.mark.parametrize("text", CASES)
def test_every_formulation_decides_the_boolean_semantics(text, solver):
    spec = api.loads(text)
    _, some = _brute_force(spec)
    for f in FORMULATIONS:
        # Non-strict rows at 0, the margin over the strict ones (a lattice: strict rows that
        # hold do so by at least 0.5 here), so a positive maximum is a satisfying trace.
        got, proved = _solve(spec, solver, f, Margins("boolean"))
        if got is not None and got > 1e-6:
            assert some, (f, got)  # a solution of positive margin is a satisfying trace
        else:
            assert not proved or not some, (f, got, some)  # a proved maximum of 0 or infeasible: none


def test_the_cases_have_unions_of_both_shapes_and_varied_optima():
    # The brute-force tests are only as good as their cases: both shapes of union occur
    # (boxes, and negated boxes as unions of faces), optima of both signs, some satisfiable
    # and some not.
    texts = [p.values[0] for p in CASES]
    assert sum(" | " in t for t in texts) >= 30 and sum("!(" in t for t in texts) >= 5
    assert sum("not in" in t for t in texts) >= 5 and sum("F[" in t for t in texts) >= 8
    results = [_brute_force(api.loads(t)) for t in texts]
    assert sum(b > 0 for b, _ in results) >= 8 and sum(b < 0 for b, _ in results) >= 8
    assert sum(s for _, s in results) >= 8 and sum(not s for _, s in results) >= 8


UNION = SYSTEMS["plane"][0] + ("horizon 3\nregion A = box(p: [1, 2] x [0.5, 1])\nregion B = box(p: [-2, -1] x [-1, 3])\n"
                               "formula exists a. G[0, 3] (a.p in A | a.p in B | a.p in box(p: [0.25, 0.75] x [0.25, 0.5]))\n")


def _union_milp(formulation):
    spec = api.loads(UNION)
    n, inst = instances_of(spec, {})
    return encode(Problem(spec, spec.body, n, inst), margins=Margins("shared", 0.0), formulation=formulation).milp


def test_a_union_of_boxes_is_encoded_in_the_convex_hull_form():
    milp = _union_milp(Formulation(unions="hull"))
    A = milp.A.tocsr()
    x = milp.groups["x0"]  # (N + 1, 2): the state columns
    k = 3
    # No big-M row at all: the union's faces hold against the members' copies of the states.
    assert milp.big_m == (0.0, 0.0)
    assert _union_milp(Formulation(unions="bigm")).big_m[0] > 0
    for t in range(1, 4):  # (at t = 0 the state is fixed at 0: the copies' bounds are 0 and have no lam term)
        for i in range(2):
            col = x[t, i]
            # x = sum of the members' copies: an equality row with +1 on the state and -1 on k copies.
            link = [r for r in A[:, col].nonzero()[0]
                    if milp.row_lo[r] == milp.row_hi[r] == 0.0 and A[r, col] == 1.0
                    and sorted(A[r].data.tolist()) == [-1.0] * k + [1.0]]
            assert len(link) == 1, (t, i, len(link))
            copies = [c for c in A[link[0]].indices if c != col]
            for c in copies:
                # Each copy is held within lam times the state's bounds: two rows over (copy, lam)...
                rows = [r for r in A[:, c].nonzero()[0] if A[r].nnz == 2]
                assert len(rows) == 2, (t, i, c)
                lams = {int(j) for r in rows for j in A[r].indices if j != c}
                assert len(lams) == 1
                # ... and appears in the member's face rows, over (copy, lam, margin copy), not big-M.
                faces = [r for r in A[:, c].nonzero()[0] if A[r].nnz == 3 and milp.row_lo[r] == 0.0]
                assert len(faces) >= 1 and all(lams <= set(A[r].indices.tolist()) for r in faces)


def test_the_choices_of_a_must_hold_union_are_a_set_partition_by_default():
    # G (A | B | C) in big-M form: at each step 2 binaries and a continuous last choice whose sum
    # is exactly 1 by default (choices="one"), at least 1 with choices="any".  (The union cannot
    # hold at step 0, where the state is fixed outside it: there the choices are bounded to 0.)
    def choice_rows(formulation):
        milp = _union_milp(formulation)
        A = milp.A.tocsr()
        integer = np.asarray(milp.integrality, bool)
        rows = []
        for r in range(milp.n_rows):
            cols, vals = A[r].indices, A[r].data
            if len(cols) == 3 and np.all(vals == 1.0) and integer[cols].sum() == 2:
                rows.append((milp.row_lo[r], milp.row_hi[r]))
        return rows

    one = choice_rows(Formulation(unions="bigm"))
    anyof = choice_rows(Formulation(unions="bigm", choices="any"))
    assert len(one) == len(anyof) == 4  # one per step 0..3
    assert all(lo == hi == 1.0 for lo, hi in one)
    assert all(lo == 1.0 and hi == np.inf for lo, hi in anyof)
