"""Tests for hypercheck.semantics.monitor against independent references.

The reference here is deliberately naive: plain Python recursion on
``(formula, trace tuple, t)`` straight from the definitions, scalar
``expr.evaluate`` per time step, and ``itertools.product`` over trace tuples.
It shares no code with the monitor beyond the expression evaluator.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import tracemalloc

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from hypercheck.core import (
    Always,
    And,
    Atom,
    AtomKind,
    Binary,
    BoolConst,
    Const,
    Eventually,
    Not,
    Or,
    Quantifier,
    QuantifierKind,
    Unary,
    Until,
    Var,
    depth,
)
from hypercheck.core.expr import evaluate
from hypercheck.semantics import monitor as monitor_module
from hypercheck.semantics.monitor import (
    Choice,
    TraceSetResult,
    evaluate_trace_set,
    robustness,
    satisfaction,
    sliding_max,
    sliding_min,
)
import lanes

INF = math.inf
NX = 2


def x(i: int, q: int = 0) -> Var:
    return Var("x", i, q)


def atom(*rows, strict: bool = False) -> Atom:
    return Atom(AtomKind.COMPARE, tuple(rows), strict)


def sub(a, b):
    return Binary("-", a, b)


def C(v: float) -> Const:
    return Const(float(v))


def sig(*columns) -> np.ndarray:
    """A single trace ``(T, nx)`` from per-component sample lists."""
    return np.array(columns, dtype=float).T


# ---------------------------------------------------------------------------
# The naive reference


class Reference:
    """Robustness and truth of a formula on one trace tuple, from the definitions."""

    def __init__(self, tup):
        self.tup = tup  # tuple of (T, nx) arrays, one per prefix position
        self.memo = {}

    def row(self, e, t):
        return float(evaluate(e, lambda v: float(self.tup[v.trace][t, v.index])))

    def rho(self, f, t):
        key = (id(f), t, "rho")
        if key not in self.memo:
            self.memo[key] = self._rho(f, t)
        return self.memo[key]

    def sat(self, f, t):
        key = (id(f), t, "sat")
        if key not in self.memo:
            self.memo[key] = self._sat(f, t)
        return self.memo[key]

    def _rho(self, f, t):
        if isinstance(f, BoolConst):
            return INF if f.value else -INF
        if isinstance(f, Atom):
            return min((self.row(e, t) for e in f.rows), default=INF)
        if isinstance(f, Not):
            return -self.rho(f.arg, t)
        if isinstance(f, And):
            return min((self.rho(g, t) for g in f.args), default=INF)
        if isinstance(f, Or):
            return max((self.rho(g, t) for g in f.args), default=-INF)
        if isinstance(f, Eventually):
            return max(self.rho(f.arg, s) for s in range(t + f.lo, t + f.hi + 1))
        if isinstance(f, Always):
            return min(self.rho(f.arg, s) for s in range(t + f.lo, t + f.hi + 1))
        if isinstance(f, Until):
            best = -INF
            for s in range(t + f.lo, t + f.hi + 1):
                left = min(self.rho(f.left, r) for r in range(t + f.lo, s + 1))
                best = max(best, min(self.rho(f.right, s), left))
            return best
        raise TypeError(f)

    def _sat(self, f, t):
        if isinstance(f, BoolConst):
            return f.value
        if isinstance(f, Atom):
            if f.strict:
                return all(self.row(e, t) > 0 for e in f.rows)
            return all(self.row(e, t) >= 0 for e in f.rows)
        if isinstance(f, Not):
            return not self.sat(f.arg, t)
        if isinstance(f, And):
            return all(self.sat(g, t) for g in f.args)
        if isinstance(f, Or):
            return any(self.sat(g, t) for g in f.args)
        if isinstance(f, Eventually):
            return any(self.sat(f.arg, s) for s in range(t + f.lo, t + f.hi + 1))
        if isinstance(f, Always):
            return all(self.sat(f.arg, s) for s in range(t + f.lo, t + f.hi + 1))
        if isinstance(f, Until):
            return any(
                self.sat(f.right, s) and all(self.sat(f.left, r) for r in range(t + f.lo, s + 1))
                for s in range(t + f.lo, t + f.hi + 1)
            )
        raise TypeError(f)


def reference_trace_set(prefix, body, traces):
    """``(robustness, satisfied, choices)`` by brute force over all tuples."""
    n, k = len(traces), len(prefix)
    table = {}
    for tup in itertools.product(range(n), repeat=k):
        ref = Reference(tuple(traces[i] for i in tup))
        table[tup] = (ref.rho(body, 0), ref.sat(body, 0))

    def value(fixed):
        if len(fixed) == k:
            return table[fixed]
        vals = [value(fixed + (i,)) for i in range(n)]
        if prefix[len(fixed)].kind is QuantifierKind.EXISTS:
            return max(r for r, _ in vals), any(s for _, s in vals)
        return min(r for r, _ in vals), all(s for _, s in vals)

    choices = []
    fixed = ()
    for q in prefix:
        vals = [value(fixed + (i,)) for i in range(n)]
        sats = [i for i in range(n) if vals[i][1]]
        unsats = [i for i in range(n) if not vals[i][1]]
        # max()/min() return the first of equal keys: lowest index on ties.
        if q.kind is QuantifierKind.EXISTS and sats:
            i, role = max(sats, key=lambda j: vals[j][0]), "witness"
        elif q.kind is QuantifierKind.EXISTS:
            i, role = max(range(n), key=lambda j: vals[j][0]), "best"
        elif not unsats:
            i, role = min(range(n), key=lambda j: vals[j][0]), "worst"
        else:
            i, role = min(unsats, key=lambda j: vals[j][0]), "counterexample"
        choices.append(Choice(q, i, role))
        fixed += (i,)
    r, s = value(())
    return r, s, tuple(choices)


# ---------------------------------------------------------------------------
# Random formulas and traces

TRANSCENDENTAL = {"sin", "cos", "tan", "exp", "log", "sqrt"}


def uses_transcendental(f) -> bool:
    def expr(e):
        if isinstance(e, Unary):
            return e.op in TRANSCENDENTAL or expr(e.arg)
        if isinstance(e, Binary):
            return expr(e.left) or expr(e.right)
        return False

    if isinstance(f, Atom):
        return any(expr(e) for e in f.rows)
    children = {
        Not: lambda g: (g.arg,),
        And: lambda g: g.args,
        Or: lambda g: g.args,
        Eventually: lambda g: (g.arg,),
        Always: lambda g: (g.arg,),
        Until: lambda g: (g.left, g.right),
    }
    get = children.get(type(f))
    return bool(get) and any(uses_transcendental(g) for g in get(f))


small_int = st.integers(-2, 2)


@st.composite
def rows(draw, k: int):
    """A scalar row over prefix positions ``< k``."""
    q = st.integers(0, k - 1)
    i = st.integers(0, NX - 1)
    kind = draw(st.sampled_from(["diff", "lin", "sin", "pow", "abs", "const"]))
    if kind == "diff":  # x[a] - x[b] - c: the multi-trace comparison, ties galore
        return sub(sub(x(draw(i), draw(q)), x(draw(i), draw(q))), C(draw(small_int)))
    if kind == "lin":
        return Binary("+", Binary("*", C(draw(small_int)), x(draw(i), draw(q))), C(draw(small_int)))
    if kind == "sin":
        return sub(Binary("*", C(draw(small_int)), Unary("sin", x(draw(i), draw(q)))), x(draw(i), draw(q)))
    if kind == "pow":
        return sub(Binary("^", x(draw(i), draw(q)), C(2)), C(draw(st.integers(0, 4))))
    if kind == "abs":
        return Unary("neg", sub(Unary("abs", x(draw(i), draw(q))), C(draw(st.integers(0, 2)))))
    return C(draw(small_int))


def atoms(k: int):
    return st.builds(
        lambda rs, strict: Atom(AtomKind.COMPARE, tuple(rs), strict),
        st.lists(rows(k), min_size=1, max_size=2),
        st.booleans(),
    )


intervals = st.integers(0, 2).flatmap(lambda lo: st.tuples(st.just(lo), st.integers(lo, lo + 2)))


def formulas(k: int, max_leaves: int = 6):
    base = st.one_of(atoms(k), atoms(k), atoms(k), st.builds(BoolConst, st.booleans()))

    def extend(children):
        return st.one_of(
            children.map(Not),
            st.lists(children, min_size=0, max_size=3).map(lambda a: And(tuple(a))),
            st.lists(children, min_size=0, max_size=3).map(lambda a: Or(tuple(a))),
            st.builds(lambda iv, g: Eventually(iv[0], iv[1], g), intervals, children),
            st.builds(lambda iv, g: Always(iv[0], iv[1], g), intervals, children),
            st.builds(lambda iv, l, r: Until(iv[0], iv[1], l, r), intervals, children, children),
        )

    return st.recursive(base, extend, max_leaves=max_leaves)


def trace_arrays(n: int, T: int):
    """Integer-valued traces (ties and exact zeros everywhere) or general floats."""
    ints = arrays(np.float64, (n, T, NX), elements=st.integers(-2, 2).map(float))
    floats = arrays(
        np.float64, (n, T, NX), elements=st.floats(-3, 3, allow_nan=False, allow_subnormal=False)
    )
    return st.one_of(ints, ints, floats)


@st.composite
def problems(draw, max_k: int = 3, max_n: int = 3):
    k = draw(st.integers(1, max_k))
    body = draw(formulas(k))
    n = draw(st.integers(1, max_n))
    T = depth(body) + 1 + draw(st.integers(0, 2))
    traces = draw(trace_arrays(n, T))
    prefix = tuple(
        Quantifier(draw(st.sampled_from(list(QuantifierKind))), f"p{q}") for q in range(k)
    )
    return prefix, body, traces


def assert_rho_equal(actual, expected, f):
    actual = np.asarray(actual, dtype=float)
    expected = np.asarray(expected, dtype=float)
    if uses_transcendental(f):
        np.testing.assert_allclose(actual, expected, rtol=0, atol=1e-12)
    else:
        np.testing.assert_array_equal(actual, expected)


FAST = settings(max_examples=lanes.examples(120), deadline=None, suppress_health_check=[HealthCheck.too_slow])


# ---------------------------------------------------------------------------
# Random formulas: monitor == reference


@FAST
@given(problems())
def test_signals_match_reference_on_tuple_grid(problem):
    """``robustness``/``satisfaction`` over a broadcast tuple grid, at every t."""
    prefix, body, traces = problem
    n, T, _ = traces.shape
    k = len(prefix)
    signals = [traces.reshape((1,) * q + (n,) + (1,) * (k - q - 1) + (T, NX)) for q in range(k)]
    L = T - depth(body)
    rho = robustness(body, signals)
    sat = satisfaction(body, signals)
    assert rho.shape == (n,) * k + (L,) and rho.dtype == np.float64
    assert sat.shape == (n,) * k + (L,) and sat.dtype == np.bool_
    exp_rho = np.empty_like(rho)
    exp_sat = np.empty_like(sat)
    for tup in itertools.product(range(n), repeat=k):
        ref = Reference(tuple(traces[i] for i in tup))
        for t in range(L):
            exp_rho[tup + (t,)] = ref.rho(body, t)
            exp_sat[tup + (t,)] = ref.sat(body, t)
    assert_rho_equal(rho, exp_rho, body)
    np.testing.assert_array_equal(sat, exp_sat)


@FAST
@given(problems())
def test_trace_set_matches_reference(problem):
    prefix, body, traces = problem
    got = evaluate_trace_set(prefix, body, traces)
    r, s, choices = reference_trace_set(prefix, body, traces)
    assert isinstance(got, TraceSetResult)
    assert got.satisfied == s
    assert_rho_equal(got.robustness, r, body)
    if not uses_transcendental(body):  # choices may legitimately differ on 1-ulp "ties"
        assert got.choices == choices


PREFIXES = [
    kinds for k in (1, 2, 3) for kinds in itertools.product(("exists", "forall"), repeat=k)
]

# A body mentioning all three positions, with multi-trace atoms and temporal nesting.
THREE_TRACE_BODY = Or(
    (
        Always(0, 1, atom(sub(x(0, 0), x(0, 1)))),
        And(
            (
                Until(1, 2, atom(sub(x(1, 2), C(-1))), atom(sub(x(0, 2), x(0, 0)), strict=True)),
                Eventually(0, 2, Not(atom(sub(x(1, 1), x(1, 2))))),
            )
        ),
    )
)


@pytest.mark.parametrize("kinds", PREFIXES, ids=lambda ks: "".join(k[0].upper() for k in ks))
@settings(max_examples=lanes.examples(15), deadline=None)
@given(data=st.data())
def test_every_prefix_up_to_three(kinds, data):
    k = len(kinds)
    prefix = tuple(Quantifier(QuantifierKind(kind), f"p{q}") for q, kind in enumerate(kinds))
    if k == 3 and data.draw(st.booleans()):
        body = THREE_TRACE_BODY
    else:
        body = data.draw(formulas(k, max_leaves=4))
    n = data.draw(st.integers(1, 3))
    traces = data.draw(trace_arrays(n, depth(body) + 1 + data.draw(st.integers(0, 1))))
    got = evaluate_trace_set(prefix, body, traces)
    r, s, choices = reference_trace_set(prefix, body, traces)
    assert got.satisfied == s
    assert_rho_equal(got.robustness, r, body)
    if not uses_transcendental(body):
        assert got.choices == choices


# ---------------------------------------------------------------------------
# Chunking and choices


@settings(max_examples=lanes.examples(60), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems(max_n=4), st.sampled_from([1, 40, 200, 1000]))
def test_chunked_equals_unchunked(problem, budget):
    prefix, body, traces = problem
    whole = evaluate_trace_set(prefix, body, traces)
    chunked = evaluate_trace_set(prefix, body, traces, memory_budget=budget)
    assert chunked.satisfied == whole.satisfied
    assert chunked.choices == whole.choices
    # Identical, not close: min/max are exact and every tuple sees the same arithmetic.
    assert chunked.robustness == whole.robustness or (
        math.isnan(chunked.robustness) and math.isnan(whole.robustness)
    )


@settings(max_examples=lanes.examples(60), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems(max_n=4), st.sampled_from([1, 300, 2**27]))
def test_choices_satisfy_their_definitions(problem, budget):
    """Re-evaluate the sub-formula at each level with the chosen outer traces fixed."""
    prefix, body, traces = problem
    res = evaluate_trace_set(prefix, body, traces, memory_budget=budget)
    n = len(traces)
    k = len(prefix)
    assert len(res.choices) == k
    assert tuple(c.quantifier for c in res.choices) == prefix
    chosen = tuple(c.trace for c in res.choices)
    for l, c in enumerate(res.choices):
        # Sub-results per candidate trace i at level l: fix positions < l to the
        # choices, l to i, and quantify the rest over the whole set.
        vals = []
        for i in range(n):
            tails = list(itertools.product(range(n), repeat=k - l - 1))
            table = {}
            for tail in tails:
                tup = chosen[:l] + (i,) + tail
                ref = Reference(tuple(traces[j] for j in tup))
                table[tail] = (ref.rho(body, 0), ref.sat(body, 0))

            def value(fixed, l=l, table=table):
                if len(fixed) == k - l - 1:
                    return table[fixed]
                vs = [value(fixed + (j,)) for j in range(n)]
                if prefix[l + 1 + len(fixed)].kind is QuantifierKind.EXISTS:
                    return max(v[0] for v in vs), any(v[1] for v in vs)
                return min(v[0] for v in vs), all(v[1] for v in vs)

            vals.append(value(()))
        rho_i, sat_i = vals[c.trace]
        rhos = [v[0] for v in vals]
        if l == 0:
            assert res.satisfied == (
                any(v[1] for v in vals) if c.quantifier.kind is QuantifierKind.EXISTS else all(v[1] for v in vals)
            )
        tol = 1e-12 if uses_transcendental(body) else 0.0
        if c.quantifier.kind is QuantifierKind.EXISTS:
            if any(v[1] for v in vals):
                assert c.role == "witness" and sat_i
                assert rho_i >= max(v[0] for v in vals if v[1]) - tol
            else:
                assert c.role == "best"
                assert rho_i >= max(rhos) - tol
        else:
            if all(v[1] for v in vals):
                assert c.role == "worst"
                assert rho_i <= min(rhos) + tol
            else:
                assert c.role == "counterexample" and not sat_i
                assert rho_i <= min(v[0] for v in vals if not v[1]) + tol


def test_chunking_bounds_memory():
    """A tight budget really shrinks the peak allocation (numpy reports to tracemalloc)."""
    rng = np.random.default_rng(1)
    n, T = 14, 30
    traces = rng.integers(-3, 4, size=(n, T, NX)).astype(float)
    body = Until(
        0,
        20,
        Always(0, 5, atom(sub(x(0, 0), x(0, 1)), sub(x(1, 2), x(1, 0)))),
        Eventually(0, 3, atom(sub(Binary("^", x(0, 2), C(2)), x(1, 1)))),
    )
    E, A = QuantifierKind.EXISTS, QuantifierKind.FORALL
    prefix = (Quantifier(A, "a"), Quantifier(E, "b"), Quantifier(A, "c"))

    def peak(budget, method="grid"):
        tracemalloc.start()
        try:
            res = evaluate_trace_set(prefix, body, traces, memory_budget=budget, method=method)
            return res, tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    whole, big = peak(2**27)
    budget = 20_000
    chunked, small = peak(budget)
    assert chunked == whole
    # The grid is n^3 * (depth+1) = 14^3 * 24 ~ 66k elements per array, with
    # several arrays alive; the budget is in elements of 8 bytes.
    assert big > 10 * 8 * budget
    assert small < 3 * 8 * budget + 200_000
    # The search evaluates blocks of last-position candidates: within the budget too.
    searched, small = peak(budget, "prune")
    assert searched == whole
    assert small < 3 * 8 * budget + 200_000


def test_unused_prefix_positions():
    """Quantifiers over traces the body never mentions are no-ops (choice: trace 0)."""
    traces = np.array([[[1.0, 0]], [[-1.0, 0]], [[3.0, 0]]])  # n=3, T=1
    body = atom(x(0, 1))  # only position 1
    E, A = Quantifier(QuantifierKind.EXISTS, "a"), Quantifier(QuantifierKind.FORALL, "b")
    res = evaluate_trace_set((A, E, A), body, traces)
    assert res == TraceSetResult(3.0, True, (Choice(A, 0, "worst"), Choice(E, 2, "witness"), Choice(A, 0, "worst")))
    res = evaluate_trace_set((E, A), body, traces, memory_budget=1)
    assert res == TraceSetResult(-1.0, False, (Choice(E, 0, "best"), Choice(A, 1, "counterexample")))
    # A closed body with a prefix, and with no prefix at all.
    res = evaluate_trace_set((A,), BoolConst(False), traces)
    assert res == TraceSetResult(-INF, False, (Choice(A, 0, "counterexample"),))
    assert evaluate_trace_set((), atom(C(2)), traces) == TraceSetResult(2.0, True, ())


# ---------------------------------------------------------------------------
# Hand-computed values


def test_atom_by_hand():
    s = sig([1, -2, 0, 3])
    f = atom(x(0), sub(C(2), x(0)))  # x >= 0 and 2 - x >= 0
    np.testing.assert_array_equal(robustness(f, [s]), [1, -2, 0, -1])
    np.testing.assert_array_equal(satisfaction(f, [s]), [True, False, True, False])
    g = atom(x(0), sub(C(2), x(0)), strict=True)
    np.testing.assert_array_equal(robustness(g, [s]), [1, -2, 0, -1])
    np.testing.assert_array_equal(satisfaction(g, [s]), [True, False, False, False])
    # A constant row broadcasts over time.
    np.testing.assert_array_equal(robustness(atom(C(-1.5)), [s]), [-1.5] * 4)


def test_boolconst_by_hand():
    s = sig([5, 5, 5])
    np.testing.assert_array_equal(robustness(BoolConst(True), [s]), [INF] * 3)
    np.testing.assert_array_equal(robustness(BoolConst(False), [s]), [-INF] * 3)
    np.testing.assert_array_equal(satisfaction(BoolConst(False), [s]), [False] * 3)
    np.testing.assert_array_equal(robustness(Or(()), [s]), [-INF] * 3)
    np.testing.assert_array_equal(satisfaction(And(()), [s]), [True] * 3)


def test_boolean_is_not_the_sign_of_robustness():
    s = sig([0, 1, -1])
    a = atom(x(0))  # x >= 0: true at 0 with robustness 0
    strict = atom(x(0), strict=True)  # x > 0: false at 0 with robustness 0
    np.testing.assert_array_equal(robustness(a, [s]), [0, 1, -1])
    np.testing.assert_array_equal(satisfaction(a, [s]), [True, True, False])
    np.testing.assert_array_equal(satisfaction(strict, [s]), [False, True, False])
    np.testing.assert_array_equal(satisfaction(Not(a), [s]), [False, False, True])
    np.testing.assert_array_equal(satisfaction(Not(strict), [s]), [True, False, True])
    # Same robustness 0 at t=0 for a, Not(a), strict, Not(strict); four truths.
    np.testing.assert_array_equal(robustness(Not(a), [s]), [0, -1, 1])
    np.testing.assert_array_equal(satisfaction(And((a, Not(strict))), [s]), [True, False, False])


def test_not_and_or_by_hand():
    s = sig([1, -2, 4, 0], [3, 0, -1, 2])
    p, q = atom(x(0)), atom(x(1))
    np.testing.assert_array_equal(robustness(Not(p), [s]), [-1, 2, -4, 0])
    np.testing.assert_array_equal(robustness(And((p, q)), [s]), [1, -2, -1, 0])
    np.testing.assert_array_equal(robustness(Or((p, q)), [s]), [3, 0, 4, 2])
    np.testing.assert_array_equal(satisfaction(Or((p, q)), [s]), [True, True, True, True])
    np.testing.assert_array_equal(satisfaction(And((p, Not(q))), [s]), [False, False, True, False])
    # n-ary node truncates to its shortest child: F[0,1] p has length 3.
    f = And((q, Eventually(0, 1, p)))
    np.testing.assert_array_equal(robustness(f, [s]), [1, 0, -1])  # min(q, [1, 4, 4])


def test_eventually_always_by_hand():
    s = sig([3, 1, 4, 1, 5, 9])
    p = atom(x(0))
    np.testing.assert_array_equal(robustness(Eventually(1, 2, p), [s]), [4, 4, 5, 9])
    np.testing.assert_array_equal(robustness(Always(0, 1, p), [s]), [1, 1, 1, 1, 5])
    np.testing.assert_array_equal(robustness(Always(2, 2, p), [s]), [4, 1, 5, 9])
    np.testing.assert_array_equal(robustness(Eventually(0, 5, p), [s]), [9])
    g = atom(sub(x(0), C(3)), strict=True)  # x > 3: [F,F,T,F,T,T]
    ge = atom(sub(x(0), C(3)))  # x >= 3: [T,F,T,F,T,T] (differs at t=0, robustness 0)
    np.testing.assert_array_equal(satisfaction(Eventually(0, 1, ge), [s]), [True, True, True, True, True])
    np.testing.assert_array_equal(satisfaction(Eventually(0, 1, g), [s]), [False, True, True, True, True])
    np.testing.assert_array_equal(satisfaction(Always(1, 2, g), [s]), [False, False, False, True])
    # Nested: G[0,1] F[1,2] x  = min over t..t+1 of [4, 4, 5, 9]
    np.testing.assert_array_equal(robustness(Always(0, 1, Eventually(1, 2, p)), [s]), [4, 4, 5])


def test_until_by_hand_seed_convention():
    # left rho1 = x0, right rho2 = x1
    s = sig([-1, -2, 3, 1, 2, 0], [0, 5, 2, -1, 4, -3])
    f = Until(2, 3, atom(x(0)), atom(x(1)))
    # t=0: t'=2: min(2, 3) = 2;  t'=3: min(-1, min(3, 1)) = -1   -> 2
    # t=1: t'=3: min(-1, 1) = -1; t'=4: min(4, min(1, 2)) = 1    -> 1
    # t=2: t'=4: min(4, 2) = 2;   t'=5: min(-3, min(2, 0)) = -3  -> 2
    np.testing.assert_array_equal(robustness(f, [s]), [2, 1, 2])
    # Maler-Nickovic would require the left side from t on: at t=0 it would be
    # min(..., rho1(0) = -1, rho1(1) = -2) <= -1, i.e. false.  Seed: true.
    # left truth: [F,F,T,T,T,T] (0 counts); right: [T,T,T,F,T,F]
    np.testing.assert_array_equal(satisfaction(f, [s]), [True, True, True])
    # With a strict left, rho1(5) = 0 is false: t=2 still true via t'=4.
    g = Until(2, 3, atom(x(0), strict=True), atom(x(1)))
    np.testing.assert_array_equal(satisfaction(g, [s]), [True, True, True])
    # Right must hold *with* the left at t' itself (both ends inclusive):
    # U[0,1]: t=0: t'=0: min(0, -1) = -1; t'=1: min(5, min(-1,-2)) = -2 -> -1
    #         t=1: t'=1: min(5, -2) = -2; t'=2: min(2, min(-2, 3)) = -2 -> -2
    #         t=2: t'=2: min(2, 3) = 2;  t'=3: ...                      -> 2
    #         t=3: t'=3: min(-1, 1) = -1; t'=4: min(4, min(1, 2)) = 1   -> 1
    #         t=4: t'=4: min(4, 2) = 2;  t'=5: min(-3, 0) = -3          -> 2
    h = Until(0, 1, atom(x(0)), atom(x(1)))
    np.testing.assert_array_equal(robustness(h, [s]), [-1, -2, 2, 1, 2])
    np.testing.assert_array_equal(satisfaction(h, [s]), [False, False, True, True, True])
    # a == b: U[k,k](l, r)(t) = min(l(t+k), r(t+k))
    np.testing.assert_array_equal(robustness(Until(1, 1, atom(x(0)), atom(x(1))), [s]), [-2, 2, -1, 2, -3])
    np.testing.assert_array_equal(robustness(Until(0, 0, atom(x(0)), atom(x(1))), [s]), [-1, -2, 2, -1, 2, -3])


def test_until_matches_brute_force_with_infinities():
    """Random signals with many ties and +-inf: Until == the definition, long windows too."""
    rng = np.random.default_rng(7)
    choices = np.array([-INF, -2.0, -1.0, 0.0, 1.0, 2.0, INF])
    for _ in range(40):
        T = int(rng.integers(1, 40))
        s = rng.choice(choices, size=(T, 2))
        a = int(rng.integers(0, T))
        b = int(rng.integers(a, T))
        f = Until(a, b, atom(x(0)), atom(x(1)))
        ref = Reference((s,))
        got = robustness(f, [s])
        exp = [ref.rho(f, t) for t in range(T - b)]
        np.testing.assert_array_equal(got, exp)
        np.testing.assert_array_equal(satisfaction(f, [s]), [ref.sat(f, t) for t in range(T - b)])


def test_trace_set_by_hand():
    # Two traces of one component: a = [2, 0], b = [1, 3].
    traces = np.array([[[2.0], [0.0]], [[1.0], [3.0]]])
    A, E = Quantifier(QuantifierKind.FORALL, "p"), Quantifier(QuantifierKind.EXISTS, "q")
    # forall p exists q: F[0,1] (x@p - x@q >= 0)... with p, q over {a, b}
    body = Eventually(0, 1, atom(sub(x(0, 0), x(0, 1))))
    # rho(p, q) = max over t of x_p(t) - x_q(t):
    #   (a,a)=0 (a,b)=max(1,-3)=1 (b,a)=max(-1,3)=3 (b,b)=0
    # exists q: a -> max(0, 1) = 1 (witness b: both true, b more robust), b -> max(3, 0) = 3 (a)
    # forall p: min(1, 3) = 1, worst: a
    res = evaluate_trace_set((A, E), body, traces)
    assert res == TraceSetResult(1.0, True, (Choice(A, 0, "worst"), Choice(E, 1, "witness")))
    # exists p forall q of the strict version: (a,a) and (b,b) are 0, false.
    strict = Eventually(0, 1, atom(sub(x(0, 0), x(0, 1)), strict=True))
    res = evaluate_trace_set((E, A), strict, traces)
    # forall q: a -> min(0 (false), 1) = 0, counterexample a; b -> min(3, 0 (false)) = 0, cex b
    # exists p: neither holds; best = max(0, 0) -> lowest index a
    assert res == TraceSetResult(0.0, False, (Choice(E, 0, "best"), Choice(A, 0, "counterexample")))


# ---------------------------------------------------------------------------
# Sliding windows


def brute_sliding(x, lo, hi, f):
    L = x.shape[-1]
    return np.stack([f(x[..., t + lo : t + hi + 1], axis=-1) for t in range(L - hi)], axis=-1) if L - hi > 0 else x[..., :0]


def test_sliding_against_brute_force():
    rng = np.random.default_rng(3)
    for L in range(1, 14):
        for lo in range(L):
            for hi in range(lo, L + 1):
                v = rng.integers(-3, 4, size=(2, L)).astype(float)
                v[rng.random(v.shape) < 0.1] = INF
                v[rng.random(v.shape) < 0.1] = -INF
                np.testing.assert_array_equal(sliding_max(v, lo, hi), brute_sliding(v, lo, hi, np.max))
                np.testing.assert_array_equal(sliding_min(v, lo, hi), brute_sliding(v, lo, hi, np.min))
    # window = L
    v = rng.normal(size=50)
    assert sliding_max(v, 0, 49).tolist() == [v.max()]
    assert sliding_min(v, 0, 49).tolist() == [v.min()]


@settings(max_examples=lanes.examples(100), deadline=None)
@given(
    st.integers(1, 60).flatmap(
        lambda L: st.tuples(
            arrays(np.float64, (3, L), elements=st.floats(-1e6, 1e6, allow_nan=False)),
            st.integers(0, L - 1).flatmap(lambda lo: st.tuples(st.just(lo), st.integers(lo, L))),
        )
    )
)
def test_sliding_random(args):
    v, (lo, hi) = args
    np.testing.assert_array_equal(sliding_max(v, lo, hi), brute_sliding(v, lo, hi, np.max))
    np.testing.assert_array_equal(sliding_min(v, lo, hi), brute_sliding(v, lo, hi, np.min))


def test_sliding_bool_int_and_errors():
    b = np.array([[False, True, False, False, True]])
    np.testing.assert_array_equal(sliding_max(b, 0, 1), [[True, True, False, True]])
    np.testing.assert_array_equal(sliding_min(b, 0, 1), [[False, False, False, False]])
    i = np.array([3, -7, 2, 9])
    np.testing.assert_array_equal(sliding_min(i, 1, 3), [-7])
    assert sliding_max(np.zeros(3), 0, 3).shape == (0,)
    with pytest.raises(ValueError):
        sliding_max(np.zeros(3), 0, 4)
    with pytest.raises(ValueError):
        sliding_max(np.zeros(3), 2, 1)
    with pytest.raises(ValueError):
        sliding_min(np.zeros(3), -1, 1)


# ---------------------------------------------------------------------------
# Interface details and errors


def test_broadcast_batches_and_output_is_fresh():
    rng = np.random.default_rng(5)
    a = rng.normal(size=(4, 1, 6, NX))
    b = rng.normal(size=(1, 3, 6, NX))
    f = Always(0, 2, atom(sub(x(0, 0), x(1, 1))))
    r = robustness(f, [a, b])
    assert r.shape == (4, 3, 4)
    for i in range(4):
        for j in range(3):
            np.testing.assert_array_equal(r[i, j], robustness(f, [a[i, 0], b[0, j]]))
    # A single-trace formula still has the full batch shape; a bare variable
    # row must not alias the input.
    g = atom(x(0, 0))
    r = robustness(g, [a, b])
    assert r.shape == (4, 3, 6)
    r[...] = 99.0
    assert not (a == 99.0).any()


def test_errors():
    s = sig([1, 2, 3])
    with pytest.raises(ValueError, match="kind 'x'"):
        robustness(atom(Var("u", 0, 0)), [s])
    with pytest.raises(ValueError, match="trace position"):
        robustness(atom(x(0, 1)), [s])
    with pytest.raises(ValueError, match="depth"):
        robustness(Eventually(0, 4, atom(x(0))), [s])
    traces = np.zeros((2, 3, 1))
    E = Quantifier(QuantifierKind.EXISTS, "p")
    with pytest.raises(ValueError, match="empty"):
        evaluate_trace_set((E,), atom(x(0)), np.zeros((0, 3, 1)))
    with pytest.raises(ValueError, match="depth"):
        evaluate_trace_set((E,), Always(0, 3, atom(x(0))), traces)
    with pytest.raises(ValueError, match="prefix"):
        evaluate_trace_set((E,), atom(x(0, 1)), traces)
    # T - 1 == depth is fine
    assert evaluate_trace_set((E,), Always(0, 2, atom(x(0))), traces).satisfied


def test_trace_set_truth_at_boundaries_and_nan_is_exact():
    """The trace-set evaluator takes the truth from the robustness's sign only where that is
    non-zero and defined; at 0 and at nan it runs the Boolean semantics."""
    traces = np.array([[[0.0], [2.0]], [[1.0], [3.0]]])  # two traces, two samples
    fa, ex = Quantifier(QuantifierKind.FORALL, "a"), Quantifier(QuantifierKind.EXISTS, "a")
    strict, weak = atom(x(0), strict=True), atom(x(0))
    r = evaluate_trace_set((fa,), strict, traces)
    assert r.robustness == 0 and r.satisfied is False  # x > 0 fails on the trace at 0
    r = evaluate_trace_set((fa,), weak, traces)
    assert r.robustness == 0 and r.satisfied is True
    r = evaluate_trace_set((ex,), Not(weak), traces)
    assert r.robustness == 0 and r.satisfied is False
    # sqrt of a negative number: nan robustness; the Boolean semantics decides (nan >= 0 is false).
    nan_atom = Atom(AtomKind.COMPARE, (Unary("sqrt", sub(C(-1.0), x(0))),))
    r = evaluate_trace_set((ex,), nan_atom, traces)
    assert math.isnan(r.robustness) and r.satisfied is False


# ---------------------------------------------------------------------------
# The pruned search (method='prune') against brute force, on sets large enough to prune

# The default leaves sets whose grid is small to the grid, and evaluates the search's small
# subtrees as grids: these tests force the search on every set, with the inner grids off (0),
# at a few sizes, and on from the root (2**40).
INNER_GRIDS = [0, 64, 512, 2**40]


@contextlib.contextmanager
def searching(grid_elements: int):
    """The search on every set, its inner nodes evaluated as grids up to ``grid_elements`` elements."""
    saved = monitor_module.SEARCH_FROM, monitor_module._Search.GRID_ELEMENTS
    monitor_module.SEARCH_FROM, monitor_module._Search.GRID_ELEMENTS = -1, grid_elements
    try:
        yield
    finally:
        monitor_module.SEARCH_FROM, monitor_module._Search.GRID_ELEMENTS = saved


@st.composite
def search_problems(draw):
    k = draw(st.integers(2, 3))
    body = draw(formulas(k, max_leaves=5))
    n = draw(st.integers(2, 7 if k == 2 else 5))
    traces = draw(trace_arrays(n, depth(body) + 1 + draw(st.integers(0, 1))))
    prefix = tuple(Quantifier(draw(st.sampled_from(list(QuantifierKind))), f"p{q}") for q in range(k))
    return prefix, body, traces


@settings(max_examples=lanes.examples(200), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(search_problems(), st.sampled_from([2**27, 1]), st.sampled_from(INNER_GRIDS))
def test_search_matches_brute_force(problem, budget, inner):
    """Robustness, truth and choices of the search equal itertools.product's, ties included."""
    prefix, body, traces = problem
    with searching(inner):
        got = evaluate_trace_set(prefix, body, traces, memory_budget=budget, method="prune")
    r, s, choices = reference_trace_set(prefix, body, traces)
    assert got.satisfied == s
    assert_rho_equal(got.robustness, r, body)
    if not uses_transcendental(body):
        assert got.choices == choices
    grid = evaluate_trace_set(prefix, body, traces, memory_budget=budget, method="grid")
    assert (got.robustness == grid.robustness or math.isnan(grid.robustness)) and got.choices == grid.choices


def _walk_sets(n, T, seed):
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.uniform(-0.3, 0.3, (n, T, NX)), axis=1)


# The benchmark's shapes: closeness of two traces for a while, and a goal reached.
NEAR = And((Always(0, 4, atom(sub(C(0.5), sub(x(0, 1), x(0, 0))), sub(C(0.5), sub(x(0, 0), x(0, 1))))),
            Eventually(0, 8, atom(sub(x(0, 1), C(1))))))
NEAR3 = And((Always(0, 4, atom(sub(C(0.5), sub(x(0, 1), x(0, 0))), sub(x(0, 2), sub(x(0, 0), C(0.5))))),
             Eventually(0, 8, atom(sub(x(0, 1), C(1)), sub(C(-1), x(0, 2))))))


@pytest.mark.parametrize("kinds", [("forall", "exists"), ("exists", "forall"), ("forall", "forall"),
                                   ("exists", "exists")])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_search_on_random_walks_matches_brute_force(kinds, seed):
    """Sets of 40 float traces, where bounds prune: the result is still the brute-force one
    (searched: two quantifiers leave no inner node small enough for a grid)."""
    traces = _walk_sets(40, 12, seed)
    prefix = tuple(Quantifier(QuantifierKind(kind), f"p{q}") for q, kind in enumerate(kinds))
    with searching(monitor_module._Search.GRID_ELEMENTS):
        got = evaluate_trace_set(prefix, NEAR, traces)
    assert (got.robustness, got.satisfied, got.choices) == reference_trace_set(prefix, NEAR, traces)


@pytest.mark.parametrize("inner", [0, monitor_module._Search.GRID_ELEMENTS])  # the latter: grids at level 1
@pytest.mark.parametrize("kinds", [("forall", "exists", "exists"), ("exists", "forall", "exists"),
                                   ("forall", "exists", "forall")])
def test_search_three_traces_matches_brute_force(kinds, inner):
    traces = _walk_sets(12, 12, 3)
    prefix = tuple(Quantifier(QuantifierKind(kind), f"p{q}") for q, kind in enumerate(kinds))
    with searching(inner):
        got = evaluate_trace_set(prefix, NEAR3, traces)
    assert (got.robustness, got.satisfied, got.choices) == reference_trace_set(prefix, NEAR3, traces)


@pytest.mark.parametrize("inner", [0, 2**40])
def test_search_ties_go_to_the_lowest_index(inner):
    """Identical traces tie everywhere: every quantifier picks trace 0's copy with the lowest index."""
    base = _walk_sets(5, 12, 4)
    traces = np.concatenate([base, base, base])  # trace i == trace i + 5 == trace i + 10
    for kinds in [("forall", "exists"), ("exists", "forall"), ("exists", "exists")]:
        prefix = tuple(Quantifier(QuantifierKind(kind), f"p{q}") for q, kind in enumerate(kinds))
        with searching(inner):
            got = evaluate_trace_set(prefix, NEAR, traces)
        assert (got.robustness, got.satisfied, got.choices) == reference_trace_set(prefix, NEAR, traces)
        assert all(c.trace < 5 for c in got.choices)


@pytest.mark.slow
@pytest.mark.parametrize("kinds, tied", [(("forall",) * 9, True), (("exists",) * 9, False),
                                         (("forall", "exists") * 4 + ("forall",), False)])
def test_a_long_prefix_over_few_traces_is_searched_in_grids(kinds, tied):
    """Nine quantifiers over three traces: the search's subtrees below the root are grids, not up
    to 3^8 calls of its nodes (counts calls, not time), and the answer is still brute force's.
    Where every tuple ties, node by node the search skips the ties that cannot change a choice
    (a higher index, a robustness other than 0): one path of calls, not all 3^8 + ... + 1."""
    from hypercheck.semantics.bounds import TupleBounds
    from hypercheck.semantics.monitor import _Search

    traces = _walk_sets(1, 2, 7).repeat(3, axis=0) if tied else _walk_sets(3, 2, 7)
    prefix = tuple(Quantifier(QuantifierKind(kind), f"p{q}") for q, kind in enumerate(kinds))
    body = And(tuple(atom(sub(x(0, q), C(-0.1 * q))) for q in range(len(kinds))))
    want = reference_trace_set(prefix, body, traces)
    calls = {}
    for inner in [monitor_module._Search.GRID_ELEMENTS, 0]:
        search = _Search(prefix, body, traces, 2**27, TupleBounds(body, traces))
        search.GRID_ELEMENTS = inner
        st_, R, B, path = search.node(0, (), -INF, INF)
        assert (R, B) == want[:2] and path == tuple(c.trace for c in want[2])
        calls[inner] = search.nodes
    assert calls[monitor_module._Search.GRID_ELEMENTS] <= 1 + 3
    if tied:
        assert calls[0] <= 9 * 3  # every node of levels 0 to 8 would be (3**9 - 1) // 2 = 9,841
    got = evaluate_trace_set(prefix, body, traces)
    assert (got.robustness, got.satisfied, got.choices) == want


def test_search_prunes_most_tuples():
    """Most pairs are decided by their bounds alone (counts tuples, not time)."""
    from hypercheck.semantics.bounds import TupleBounds
    from hypercheck.semantics.monitor import _Search

    traces = _walk_sets(300, 12, 5)
    prefix = (Quantifier(QuantifierKind.FORALL, "a"), Quantifier(QuantifierKind.EXISTS, "b"))
    search = _Search(prefix, NEAR, traces, 2**27, TupleBounds(NEAR, traces))
    st_, R, B, path = search.node(0, (), -INF, INF)
    grid = evaluate_trace_set(prefix, NEAR, traces, method="grid")
    assert (R, B) == (grid.robustness, grid.satisfied) and path == tuple(c.trace for c in grid.choices)
    assert search.evaluated < 300 * 300 / 4


@settings(max_examples=lanes.examples(150), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(search_problems(), st.sampled_from(INNER_GRIDS), st.data())
def test_search_over_an_outer_range_matches_the_grid(problem, inner, data):
    """A distributed piece (the outermost quantifier over traces lo..hi-1) searched, with and
    without inner grids, gives the grid's answer for that piece (itself checked against brute
    force in test_distributed), choices indexing the whole set."""
    prefix, body, traces = problem
    n = len(traces)
    lo = data.draw(st.integers(0, n - 1))
    hi = data.draw(st.integers(lo + 1, n))
    with searching(inner):
        got = evaluate_trace_set(prefix, body, traces, outer=range(lo, hi))
    grid = evaluate_trace_set(prefix, body, traces, outer=range(lo, hi), method="grid")
    assert got.satisfied == grid.satisfied and got.choices == grid.choices
    assert got.robustness == grid.robustness or (math.isnan(got.robustness) and math.isnan(grid.robustness))


@pytest.mark.parametrize("inner", [0, 2**40])
def test_search_falls_back_on_nan(inner):
    """A nan robustness (log of a negative) is outside the search's order: the grid's answer."""
    body = atom(Unary("log", sub(x(0, 0), x(0, 1))))
    traces = _walk_sets(6, 3, 6)
    prefix = (Quantifier(QuantifierKind.FORALL, "a"), Quantifier(QuantifierKind.EXISTS, "b"))
    with searching(inner):
        got = evaluate_trace_set(prefix, body, traces)
    grid = evaluate_trace_set(prefix, body, traces, method="grid")
    assert math.isnan(got.robustness) and got.choices == grid.choices and got.satisfied == grid.satisfied


def test_a_quantifier_kind_is_an_enum_not_a_word():
    # A word where the kind belongs would compare unequal to every kind, so it is refused, not read as forall.
    with pytest.raises(ValueError, match="unknown quantifier kind 'exists'"):
        evaluate_trace_set((Quantifier("exists", "a"),), atom(x(0)), np.zeros((1, 1, NX)))  # type: ignore[arg-type]


def test_unknown_method():
    with pytest.raises(ValueError, match="method"):
        evaluate_trace_set((Quantifier(QuantifierKind.EXISTS, "a"),), atom(x(0)), np.zeros((1, 1, NX)), method="fast")


@pytest.mark.parametrize("kinds", [("forall", "forall", "exists"), ("forall", "exists", "forall")])
def test_an_inner_quantifier_decided_by_a_copy_of_an_outer_trace_is_not_searched_pair_by_pair(kinds):
    """forall a. forall b. exists c. G[0, 4] (a.x - c.x <= 0.5 | F[0, 3] (b.y - c.y >= 0.2)): c = a gives
    0.5 for every (a, b). Real tuples with c a copy of an outer trace bound every child of the
    middle position at once, and the ties they leave cannot change a choice: the search makes
    about one call per outer trace, not one per pair (issue 33), and its answer is brute force's."""
    from hypercheck.semantics.bounds import TupleBounds
    from hypercheck.semantics.monitor import _Search

    n = 40
    traces = _walk_sets(n, 10, 11)
    body = Always(0, 4, Or((atom(sub(C(0.5), sub(x(0, 0), x(0, 2)))),
                            Eventually(0, 3, atom(sub(sub(x(1, 1), x(1, 2)), C(0.2)))))))
    prefix = tuple(Quantifier(QuantifierKind(kind), f"p{q}") for q, kind in enumerate(kinds))
    want = reference_trace_set(prefix, body, traces[:12])
    got = evaluate_trace_set(prefix, body, traces[:12])
    assert (got.robustness, got.satisfied, got.choices) == want
    search = _Search(prefix, body, traces, 2**27, TupleBounds(body, traces))
    search.GRID_ELEMENTS = 0  # node by node, so the calls count what the search does
    st_, R, B, path = search.node(0, (), -INF, INF)
    grid = evaluate_trace_set(prefix, body, traces, method="grid")
    assert (R, B, path) == (grid.robustness, grid.satisfied, tuple(c.trace for c in grid.choices))
    if kinds[-1] == "exists":
        assert search.nodes <= 3 * n  # pair by pair: 1 + n + n^2 = 1,641


def _until_by_definition(r1, r2, a, b):
    """max over k in a..b of min(r2(t+k), min over j in 0..k of r1(t+j))... from s = t + a, as _until's docstring."""
    L = min(len(r1), len(r2))
    out = []
    for t in range(L - b):
        s = t + a
        out.append(max(min(r2[s + k], min(r1[s:s + k + 1])) for k in range(b - a + 1)))
    return out


@settings(max_examples=lanes.examples(200), deadline=None)
@given(st.integers(0, 5), st.integers(0, 40), st.integers(0, 30), st.integers(0, 2**32 - 1), st.booleans())
def test_until_windows_by_doubling_are_the_definition(a, width, extra, seed, boolean):
    """Windows of every length up to 41 clamps (the spec strategies stop at 3): each doubling level
    and the final overlapping pair, on values with many ties, and on booleans, batched."""
    from hypercheck.semantics.monitor import _until

    b = a + width
    rng = np.random.default_rng(seed)
    L = b + 1 + extra
    # r1 mostly high, with rare dips: the running minimum P stays up over long windows, so the
    # until's value depends on the window's far end (with r1 and r2 uniform, a window's first few
    # samples decide it nearly always, and a window cut short would pass).
    # And r2 mostly low, with rare spikes: the value is a spike's, wherever in the window it is.
    r1 = np.where(rng.random((2, L)) < 0.03, rng.integers(-3, 1, size=(2, L)), rng.integers(4, 6, size=(2, L)))
    r1 = r1.astype(float)
    L2 = L + int(rng.integers(0, 3))
    r2 = np.where(rng.random((2, L2)) < 0.1, rng.integers(1, 4, size=(2, L2)), rng.integers(-3, 1, size=(2, L2)))
    r2 = r2.astype(float)
    if boolean:
        r1, r2 = r1 > 0, r2 > 0
    got = _until(r1, r2, a, b)
    for i in range(2):
        assert got[i].tolist() == _until_by_definition(r1[i].tolist(), r2[i].tolist(), a, b)
