"""verify --chance (solve/statistical.py): estimates against closed forms, the interval against the binomial,
its coverage and the sequential test's error rates by simulation, and the refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import binom, norm

from hypercheck import api
from hypercheck.cli import main as cli
from hypercheck.errors import HypercheckError
from hypercheck.solve.statistical import clopper_pearson, okamoto_samples

import lanes

WALK = """
system walk
  state x in [-100, 100]
  disturbance w ~ normal(0, 1)
  next x = x + w
  init x = 0
end
horizon 4
"""


def _walk(formula: str, law: str = "normal(0, 1)", bounds: str = "[-100, 100]"):
    return api.loads(WALK.replace("normal(0, 1)", law).replace("[-100, 100]", bounds) + f"formula {formula}\n")


def _bisect(f, lo=0.0, hi=1.0):
    for _ in range(200):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if f(mid) else (lo, mid)
    return (lo + hi) / 2


@pytest.mark.parametrize("k, n", [(0, 10), (3, 10), (10, 10), (17, 400), (390, 400), (0, 1)])
def test_the_interval_is_the_exact_clopper_pearson_one(k, n):
    lo, hi = clopper_pearson(k, n, 0.95)
    # The upper end: the p with P(X <= k) = 0.025; the lower: the p with P(X >= k) = 0.025.
    ref_hi = 1.0 if k == n else _bisect(lambda p: binom.cdf(k, n, p) > 0.025)
    ref_lo = 0.0 if k == 0 else _bisect(lambda p: binom.sf(k - 1, n, p) < 0.025)
    assert lo == pytest.approx(ref_lo, abs=1e-9) and hi == pytest.approx(ref_hi, abs=1e-9)


def test_the_default_sample_count_is_the_chernoff_hoeffding_one():
    n = okamoto_samples(0.01, 0.99)
    assert 2 * math.exp(-2 * n * 0.01 ** 2) <= 0.01 < 2 * math.exp(-2 * (n - 1) * 0.01 ** 2)


@pytest.mark.parametrize("formula, law, truth", [
    ("forall a. F[4, 4] (a.x <= 1)", "normal(0, 1)", norm.cdf(0.5)),  # x_4 ~ N(0, 4)
    ("forall a. forall b. F[4, 4] (a.x - b.x <= 1)", "normal(0, 1)", norm.cdf(1 / math.sqrt(8))),  # two walks apart
    ("forall a. F[1, 1] (a.x <= 0.5)", "uniform(-1, 1)", 0.75),
    ("forall a. G[1, 4] (a.x >= 0)", "uniform(0, 1)", 1.0),
])
def test_the_estimate_covers_the_closed_form(formula, law, truth):
    out = api.verify(_walk(formula, law), chance=True, samples=20_000, confidence=0.999)
    p = out.probability
    assert out.verdict == "estimated" and out.certainty == "certified"
    assert p.samples == 20_000 and p.lower <= truth <= p.upper, (p, truth)
    assert p.upper - p.lower < 0.03


def test_the_interval_covers_the_truth_at_least_at_its_confidence():
    # 300 estimates of 200 samples each, apart (their seeds): the 90% interval misses the truth in
    # at most 10% of them, up to the binomial's own spread (a one-sided 99.9% bound).
    spec = _walk("forall a. F[4, 4] (a.x <= 1)")
    truth = norm.cdf(0.5)
    rng = np.random.default_rng(lanes.seed())
    runs = 300
    misses = 0
    from hypercheck.solve import statistical as S
    for s in rng.integers(0, 2**31, size=runs):
        p = S.estimate(spec, 200, 0.9, int(s))
        misses += not (p.lower <= truth <= p.upper)
    assert misses <= binom.ppf(0.999, runs, 0.1), misses


def test_a_run_that_leaves_the_state_bounds_counts_as_a_failure():
    spec = api.loads(WALK.replace("normal(0, 1)", "uniform(-2, 2)").replace("[-100, 100]", "[-1, 1]")
                     .replace("horizon 4", "horizon 1") + "formula forall a. F[1, 1] (a.x <= 2)\n")  # out half the time
    p = api.verify(spec, chance=True, samples=20_000, confidence=0.999).probability
    # x_1 in [-1, 1]: within the bounds and <= 2; the rest leave them.
    assert p.lower <= 0.5 <= p.upper and p.out_of_bounds == p.samples - p.holds


@pytest.mark.parametrize("p0, truth, expected", [(0.60, norm.cdf(0.5), "holds"), (0.78, norm.cdf(0.5), "violated")])
def test_the_sequential_test_errs_at_most_at_its_error_rate(p0, truth, expected):
    # The truth lies outside the indifference region [p0 - 0.02, p0 + 0.02]: the test must
    # answer `expected` but in at most 5% of runs (its bounds 1/alpha and beta keep each error
    # within 0.05), up to the binomial's spread over the runs.
    from hypercheck.solve import statistical as S
    spec = _walk("forall a. F[4, 4] (a.x <= 1)")
    rng = np.random.default_rng(lanes.seed() + 1)
    runs = 60 if not lanes.full() else 400
    wrong = 0
    for s in rng.integers(0, 2**31, size=runs):
        p = S.sprt(spec, p0, 0.02, 0.95, int(s))
        assert p.decision is not None
        wrong += ("holds" if p.decision == "at least" else "violated") != expected
    assert wrong <= binom.ppf(0.999, runs, 0.05), wrong


def test_the_sequential_test_through_the_command_line(capsys):
    path = "specs/examples/drift_walk.hstl"
    assert cli(["verify", path, "--chance", "--prob-at-least", "0.5"]) == 0
    assert "holds with probability at least 0.5" in capsys.readouterr().out
    assert cli(["verify", path, "--chance", "--prob-at-least", "0.95"]) == 1
    assert cli(["verify", path, "--chance"]) == 0
    out = capsys.readouterr().out
    assert "estimated" in out and "Clopper-Pearson" in out


@pytest.mark.parametrize("text, message", [
    (WALK + "formula exists a. F[4, 4] (a.x <= 1)\n", "forall-prefixed"),
    (WALK.replace("  disturbance w ~ normal(0, 1)\n", "  input u in [-1, 1]\n  disturbance w ~ normal(0, 1)\n")
     + "formula forall a. F[4, 4] (a.x <= 1)\n", "'u' is chosen, not random"),
    (WALK.replace("w ~ normal(0, 1)", "w in [-1, 1]") + "formula forall a. F[4, 4] (a.x <= 1)\n",
     "has bounds but no distribution"),
    (WALK.replace("init x = 0", "init x in [0, 1]") + "formula forall a. F[4, 4] (a.x <= 1)\n", "not a point"),
])
def test_what_has_no_probability_is_refused(text, message):
    with pytest.raises(HypercheckError, match=message):
        api.verify(api.loads(text), chance=True)


@pytest.mark.parametrize("args, message", [
    (["--prob-at-least", "0.5"], "add --chance"),
    (["--width", "0.02"], "add --chance"),
    (["--confidence", "0.9"], "add --chance"),
    (["--chance", "--prob-at-least", "0.5", "--samples", "100"], "--samples does nothing with --prob-at-least"),
    (["--chance", "--indifference", "0.02"], "--indifference does nothing without --prob-at-least"),
])
def test_options_that_would_do_nothing_are_refused(capsys, args, message):
    assert cli(["verify", "specs/examples/drift_walk.hstl", *args]) == 2
    assert message in capsys.readouterr().err


def test_a_run_cut_before_any_sample_is_unknown():
    from hypercheck.solve.outcome import Probability
    from hypercheck.solve.verdict import probability_words

    words = probability_words(Probability(0, 0, 0, float("nan"), 0.99, 0.0, 1.0))
    assert words.verdict == "unknown" and "no sample" in words.message


def test_the_docking_estimate_agrees_with_a_simulation_written_apart():
    # The shipped spec's probability, by numpy from the equations as written there.
    rng = np.random.default_rng(lanes.seed() + 2)
    n = 20_000

    def runs():
        x = np.empty((n, 21, 2))
        x[:, 0] = 1.0
        for t in range(20):
            x[:, t + 1] = x[:, t] + 0.25 * (8 - x[:, t]) + rng.normal(0, 0.1, size=(n, 2))
        return x

    a, b = runs(), runs()

    def in_box(p, lo, hi):
        return np.all((p >= lo) & (p <= hi), axis=-1)

    post = lambda p: in_box(p, np.array([2, 4.2]), np.array([4, 6]))  # noqa: E731
    dock = lambda p: in_box(p, np.array([7, 7]), np.array([9, 9]))  # noqa: E731
    bounds = in_box(a, -5, 15).all(axis=1) & in_box(b, -5, 15).all(axis=1)
    ok = (~post(a) & ~post(b)).all(axis=1) & (dock(a[:, 15:]) & dock(b[:, 15:])
                                             & (np.abs(a[:, 15:, 0] - b[:, 15:, 0]) <= 0.5)).all(axis=1) & bounds
    lo, hi = clopper_pearson(int(ok.sum()), n, 0.999)
    p = api.verify(api.load(lanes_root() / "specs/examples/drift_walk.hstl"), chance=True, samples=20_000,
                   confidence=0.999).probability
    # Two independent estimates of one probability: their 99.9% intervals overlap.
    assert p.lower <= hi and lo <= p.upper, (p, lo, hi)


def lanes_root():
    from systems import ROOT
    return ROOT


def test_a_time_limit_ends_the_sampling_and_says_so():
    spec = _walk("forall a. F[4, 4] (a.x <= 1)")
    out = api.verify(spec, chance=True, samples=10_000_000, time_limit=0.2)
    p = out.probability
    assert 0 < p.samples < 10_000_000 and out.reasons and "stopped after" in out.reasons[0]
    assert p.lower <= p.estimate <= p.upper
