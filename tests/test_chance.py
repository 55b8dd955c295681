"""Chance plans (issue 35): the Clopper-Pearson bound against an exact binomial computation, its coverage by
simulation, and certified plans whose true violation rate, estimated apart, is within their bound."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import binom

from hypercheck import api
from hypercheck.errors import HypercheckError
from hypercheck.semantics.monitor import satisfaction
from hypercheck.semantics.simulate import simulate
from hypercheck.semantics.traces import outside_state_bounds
from hypercheck.solve.chance import clopper_pearson_upper

import lanes
from systems import ROOT


def _upper_by_bisection(k: int, m: int, beta: float) -> float:
    """The p with P(Binomial(m, p) <= k) = beta, by bisection on the binomial distribution itself."""
    lo, hi = 0.0, 1.0
    for _ in range(200):
        mid = (lo + hi) / 2
        if binom.cdf(k, m, mid) > beta:
            lo = mid
        else:
            hi = mid
    return (lo + hi) / 2


@pytest.mark.parametrize("k, m, beta", [(0, 10, 0.05), (0, 135, 0.001), (3, 100, 0.05), (10, 50, 0.01),
                                        (49, 50, 0.2), (0, 1, 0.5), (7, 1659, 0.00025)])
def test_the_upper_bound_is_the_exact_binomial_one(k, m, beta):
    u = clopper_pearson_upper(k, m, beta)
    assert u == pytest.approx(_upper_by_bisection(k, m, beta), rel=1e-9, abs=1e-12)
    assert binom.cdf(k, m, u) == pytest.approx(beta, rel=1e-6)
    if k == 0:  # the closed form: (1 - u)^m = beta
        assert u == pytest.approx(1 - beta ** (1 / m), rel=1e-9)


def test_the_bound_of_all_failures_is_one_and_bad_counts_are_refused():
    assert clopper_pearson_upper(5, 5, 0.01) == 1.0
    for k, m in [(-1, 5), (6, 5), (0, 0)]:
        with pytest.raises(ValueError):
            clopper_pearson_upper(k, m, 0.05)


@pytest.mark.parametrize("p", [0.01, 0.05, 0.3])
def test_the_bound_covers_the_true_probability_at_the_stated_confidence(p):
    # 4000 experiments of 200 trials each: the bound at beta = 0.05 is below p in at most about 5% of them.
    rng = np.random.default_rng(lanes.seed())
    ks = rng.binomial(200, p, size=4000)
    bounds = {k: clopper_pearson_upper(int(k), 200, 0.05) for k in np.unique(ks)}
    missed = np.mean([bounds[k] < p for k in ks])
    assert missed <= 0.05 + 3 * np.sqrt(0.05 * 0.95 / 4000)


WALK = """
system drift
  state x in [-5, 5]
  input u in [-1, 1]
  disturbance w ~ normal(0, 0.1)
  next x = x + u + w
  init x = 0
end
horizon 3
formula exists a. F[2, 3] (a.x >= 1.5) & G[0, 3] (a.x <= 2.5)
"""


def _violation_rate(spec, out, n: int, seed: int) -> float:
    """The plan's violation rate estimated on n fresh sequences drawn here (numpy, not the code under test)."""
    sysm = spec.system
    rng = np.random.default_rng(seed)
    u = np.repeat(out.inputs[0][None], n, axis=0)
    for k in sysm.disturbances:
        _, mean, sd = sysm.inputs[k].law
        u[:, :, k] = rng.normal(mean, sd, size=(n, spec.horizon))
    tr = simulate(sysm, np.array(sysm.init.lo), u)
    ok = satisfaction(spec.body, [tr])[:, 0] & ~outside_state_bounds(sysm, tr).any(axis=(1, 2))
    return float(1 - ok.mean())


def test_a_chance_plan_is_certified_never_proved_and_its_true_rate_is_within_the_bound():
    spec = api.loads(WALK, "walk.hstl")
    out = api.synth(spec, chance=0.9, confidence=0.99)
    assert out.status == "plan" and out.how == "certified" and out.certainty == "certified", out.message
    c = out.chance
    assert c.epsilon <= 0.1 and c.confidence == 0.99 and c.chance == 0.9
    assert c.epsilon == pytest.approx(clopper_pearson_upper(c.violations, c.samples, 0.01 / 4))
    assert _violation_rate(spec, out, 20_000, lanes.seed()) <= c.epsilon
    assert out.optimal is None  # no objective; with one, a chance plan's optimum is never claimed
    # The JSON carries the certificate under the names the checks read.
    from hypercheck.present.results import document

    doc = document(out)
    assert {"samples", "violations", "epsilon", "confidence"} <= set(doc["chance"]) and doc["how"] == "certified"


@pytest.mark.slow
def test_the_certificate_holds_over_many_plans():
    # Plans from 12 seeds: each one's true violation rate (20,000 fresh samples) is within its bound, as the
    # confidence 0.99 says it will be but for about one plan in a hundred.
    spec = api.loads(WALK, "walk.hstl")
    misses = 0
    for seed in range(12):
        out = api.synth(api.loads(WALK + f"option seed = {seed}\n",
                                  "walk.hstl"), chance=0.8, confidence=0.99)
        assert out.status == "plan", out.message
        misses += _violation_rate(spec, out, 20_000, lanes.seed() + seed) > out.chance.epsilon
    assert misses <= 1


# The shipped robust spec with normal disturbances of the sigma instead of its bounds.
DI = (ROOT / "specs/examples/robust_reach_avoid.hstl").read_text().replace("expect sat\n", "").replace(
    "disturbance wx in [-0.01, 0.01], wy in [-0.01, 0.01]", "disturbance wx ~ normal(0, 0.01), wy ~ normal(0, 0.01)")


@pytest.mark.slow
def test_the_double_integrator_with_normal_disturbances_is_certified_at_95_percent():
    # The target: sigma = 0.01 on each velocity update, --chance 0.95 --confidence 0.999.
    spec = api.loads(DI, "di.hstl")
    out = api.synth(spec, chance=0.95, confidence=0.999)
    assert out.status == "plan" and out.how == "certified", out.message
    assert out.chance.epsilon <= 0.05
    assert _violation_rate(spec, out, 20_000, lanes.seed()) <= out.chance.epsilon


@pytest.mark.parametrize("text, message", [
    (WALK, "is normal, with no bounds: synth would range over every real value"),
    (WALK.replace("exists a.", "exists a. exists b.").replace("(a.x <= 2.5)", "(a.x <= 2.5) & F[0, 3] (b.x >= 0)"),
     "certifies plan-only formulas"),
    (WALK.replace("~ normal(0, 0.1)", "in [-0.2, 0.2]"), "has bounds but no distribution"),
])
def test_what_chance_mode_cannot_do_is_refused_with_a_reason(text, message):
    spec = api.loads(text, "walk.hstl")
    with pytest.raises(HypercheckError) as e:
        api.synth(spec, chance=0.9) if "no bounds" not in message else api.synth(spec)
    assert message in str(e.value)
    if "no bounds" in message:
        with pytest.raises(HypercheckError) as e:
            api.verify(spec)
        assert "verify would range over every real value" in str(e.value)
