"""Interchangeable companions met in one order only (solve/symmetry.py): a restriction that loses nothing.

Checked by brute force over every triple of traces of a small integer system with the
monitor: the reduced body implies the body; every triple satisfying the star (equalities
tied to the centre) satisfies the reduced body after some permutation of its companions;
and on integer positions (tolerance below 1) the star is the chain.  The number of
alternatives kept is the closed form n * C(n - 1, K - 1) for ``permutations`` of n
destinations over K traces, the first of which is not a companion.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from hypercheck import api
from hypercheck.semantics.monitor import satisfaction
from hypercheck.solve.restrict import guards, restrict
from hypercheck.solve.symmetry import starred, symmetric
from systems import SYSTEMS, all_traces

WALK = SYSTEMS["walk"][0]
REGIONS = """
region L = box(p: [-3, -1])
region Z = box(p: [-1, 1])
region R = box(p: [1, 3])
region M = box(p: [0, 0])
region N = box(p: [2, 3])
"""
NAMES = "abcdefg"


def _spec(k: int, regions: list[str], horizon: int = 3, extra: str = "", chain: bool = True):
    traces = NAMES[:k]
    rs = ", ".join(f"R{i}" for i in range(k))
    parts = " & ".join(f"F[0, 2] ({t}.p in R{i})" for i, t in enumerate(traces))
    eq = (" == ".join(f"{t}.p" for t in traces) if chain
          else " & ".join(f"a.p == {t}.p" for t in traces[1:]))
    prefix = " ".join(f"exists {t}." for t in traces)
    text = (WALK + REGIONS + f"horizon {horizon}\ntolerance 0.5\n"
            f"formula {prefix}\n  G[0, 1] ((a.p >= 1) -> ({eq} & "
            f"(any ({rs}) in permutations([{', '.join(regions)}], {k}): {parts}))){extra}\n")
    return api.loads(text)


def _restricted(spec, times=(1,)):
    g = guards(spec.body, 0)[0]
    return restrict(spec.body, {g.conjunct: times})


def _tuples(spec, k):
    traces = all_traces(spec)
    idx = np.array(list(itertools.product(range(len(traces)), repeat=k)))
    return traces, idx


@pytest.mark.parametrize("chain", [True, False], ids=["chain", "star"])
def test_the_reduced_body_implies_the_body_and_loses_nothing_up_to_a_permutation(chain):
    spec = _spec(3, ["L", "Z", "R", "M"], chain=chain)
    body = _restricted(spec)
    free = frozenset({1, 2})
    red = symmetric(body, free, 0, spec.tolerance)
    star = starred(body, free, 0, spec.tolerance)
    assert red is not None and star is not None
    assert red.kept == ((24, 12),)  # 4 * C(3, 2) orbits of the 24 orders
    traces, idx = _tuples(spec, 3)
    sig = [traces[idx[:, q]] for q in range(3)]
    original = satisfaction(body, sig)[:, 0]
    reduced = satisfaction(red.body, sig)[:, 0]
    starred_ = satisfaction(star, sig)[:, 0]
    assert reduced.any(), "the check needs triples that satisfy the reduced body"
    assert not (reduced & ~original).any(), "the reduced body holds where the body does not"
    assert not (starred_ & ~original).any(), "the star holds where the chain does not"
    # Integer positions, tolerance 0.5: equal within 0.25 is equal within 0.5, so the star is the chain.
    assert np.array_equal(starred_, original)
    # Every triple of the star satisfies the reduced body with its companions b, c swapped or not.
    swapped = satisfaction(red.body, [sig[0], sig[2], sig[1]])[:, 0]
    assert not (starred_ & ~(reduced | swapped)).any(), "a plan of the star is lost by the reduction"


@pytest.mark.parametrize("n,k", [(3, 2), (4, 2), (4, 3), (5, 3), (5, 4), (5, 2)])
def test_one_alternative_is_kept_per_orbit_of_the_companions(n, k):
    spec = _spec(k, ["L", "Z", "R", "M", "N"][:n])
    red = symmetric(_restricted(spec), frozenset(range(1, k)), 0, spec.tolerance)
    total = math.perm(n, k)
    orbits = n * math.comb(n - 1, k - 1)
    if orbits == total:
        assert red is None  # nothing to gain (one companion)
    else:
        assert red is not None and red.kept == ((total, orbits),)


def test_companions_that_are_not_interchangeable_are_left_alone():
    # b has a task of its own that c lacks.
    spec = _spec(3, ["L", "Z", "R", "M"], extra=" & F[0, 2] (b.p <= -2)")
    assert symmetric(_restricted(spec), frozenset({1, 2}), 0, spec.tolerance) is None
    # Two companions compared by an inequality, not an equality: not separable.
    spec = _spec(3, ["L", "Z", "R", "M"], extra=" & G[0, 0] (b.p <= c.p)")
    assert symmetric(_restricted(spec), frozenset({1, 2}), 0, spec.tolerance) is None
    # One companion: nothing to permute.
    spec = _spec(2, ["L", "Z", "R"])
    assert symmetric(_restricted(spec), frozenset({1}), 0, spec.tolerance) is None


@pytest.mark.slow
def test_anonymity_plans_on_the_symmetric_restriction_and_validates_on_the_body():
    from pathlib import Path

    spec = api.load(Path(__file__).parent.parent / "specs" / "paper" / "anonymity3.hstl")
    out = api.synth(spec)
    assert out.status == "plan"
    assert any(r.phase.startswith("symmetric") for r in out.solves), [r.phase for r in out.solves]
    assert api.monitor(spec, out.traces).satisfied
