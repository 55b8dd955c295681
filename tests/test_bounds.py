"""Tests for hypercheck.semantics.bounds: every tuple's robustness lies inside its bounds.

The true values come from the naive reference of test_monitor (recursion on
the definitions, itertools.product over the completions of a partial tuple).
"""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hypercheck.core import Always, Binary, Eventually, depth
from hypercheck.semantics.bounds import TupleBounds
from test_monitor import NX, C, Reference, atom, formulas, sub, trace_arrays, x
import lanes


@st.composite
def partial_tuples(draw):
    k = draw(st.integers(1, 3))
    body = draw(formulas(k, max_leaves=5))
    n = draw(st.integers(1, 4))
    traces = draw(trace_arrays(n, depth(body) + 1 + draw(st.integers(0, 1))))
    # Each position: fixed to a trace, ranging over candidates, or free.
    modes = draw(st.lists(st.sampled_from(["fixed", "cand", "free"]), min_size=k, max_size=k))
    sel = [draw(st.integers(0, n - 1)) if m == "fixed" else np.arange(n) if m == "cand" else None for m in modes]
    return body, traces, sel


def _check(body, traces, sel):
    lo, hi = TupleBounds(body, traces).bounds(sel)
    n = len(traces)
    cands = [q for q, s in enumerate(sel) if isinstance(s, np.ndarray)]
    free = [q for q, s in enumerate(sel) if s is None]
    for c in range(n):
        for completion in itertools.product(range(n), repeat=len(free)):
            tup = [s if isinstance(s, (int, np.integer)) else None for s in sel]
            for q in cands:
                tup[q] = c
            for q, i in zip(free, completion):
                tup[q] = i
            r = Reference(tuple(traces[i] for i in tup)).rho(body, 0)
            l_c = np.broadcast_to(lo, (n,))[c] if cands else lo
            h_c = np.broadcast_to(hi, (n,))[c] if cands else hi
            if not np.isnan(r):
                assert l_c <= r <= h_c, (tup, l_c, r, h_c)


@settings(max_examples=lanes.examples(300), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(partial_tuples())
def test_bounds_hold_every_completion(problem):
    _check(*problem)


def test_bounds_survive_cancellation_in_rows():
    """(a + 1e8) - (b + 1e8) rounds differently from a - b: the widening covers it."""
    rng = np.random.default_rng(0)
    traces = rng.uniform(-1, 1, (6, 4, NX))
    row = sub(Binary("+", x(0, 0), C(1e8)), Binary("+", x(0, 1), C(1e8)))
    for body in (atom(row), Always(0, 3, atom(row)), Eventually(0, 3, atom(row))):
        for sel in ([np.arange(6), None], [2, np.arange(6)], [np.arange(6), 4]):
            _check(body, traces, sel)
            lo, hi = TupleBounds(body, traces).bounds(sel)
            assert np.all(hi - lo < 10)  # widened by a few ulps of 1e8, not lost
