"""Statistical model checking: ``verify --chance`` (issue 35).

The probability asked about is that of the body on independently sampled traces: each sample
draws, for every trace of the (``forall``) prefix, a disturbance sequence from the laws
(``w ~ normal(m, s)``, ``w ~ uniform(a, b)``), simulates it from the start, and asks the monitor
whether the body holds of the tuple at step 0. A sampled run that leaves the state bounds is no
trace of the system, so the probability measured is that of the runs staying within the bounds
and satisfying the body: such a sample counts as a failure (and is reported apart). Every input must be random and the start one point:
otherwise the probability is not defined (a control or a start set has no distribution).

* **Estimate** (``verify --chance``): ``n`` samples, ``k`` where the body holds, the estimate
  ``k / n`` and the exact two-sided Clopper-Pearson interval at the confidence asked. Without
  ``--samples``, ``n`` is the Okamoto (Chernoff-Hoeffding) bound ``ln(2 / alpha) / (2 w^2)`` for a
  half-width ``w`` (the interval reported is the exact one, no wider than about ``w``).
* **Sequential test** (``verify --chance --prob-at-least p``): Wald's SPRT of ``H0: P >= p + d``
  against ``H1: P <= p - d`` (``d`` the indifference half-width), with the bounds ``1 / e`` and
  ``e`` (``e = 1 - confidence``), so that each error probability is at most ``e``: "holds" accepts
  H0 (wrong with probability at most ``e`` when ``P <= p - d``), "violated" accepts H1 (likewise
  when ``P >= p + d``); in the indifference region either may come. Samples are drawn in batches and the test
  stops at the first sample that crosses a bound.

Neither is a proof: the certainty is ``certified``.
"""

from __future__ import annotations

import math
import numpy as np
from scipy.stats import beta as beta_dist

from .. import core as C
from ..errors import UnsupportedSpec
from ..semantics.monitor import satisfaction
from ..semantics.simulate import simulate
from ..semantics.traces import outside_state_bounds
from .chance import refuse_lawless, sample_disturbances
from .outcome import Probability

BATCH = 4096  # sampled tuples simulated and monitored at once
SAMPLES_MAX = 10_000_000  # a sequential test that has not decided by then ends undecided
SPRT_BATCH = 256  # the sequential test's batch (it stops inside a batch, at the crossing sample)


def clopper_pearson(k: int, n: int, confidence: float) -> tuple[float, float]:
    """The exact two-sided Clopper-Pearson interval of a proportion from ``k`` successes in ``n`` trials."""
    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(beta_dist.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta_dist.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def okamoto_samples(width: float, confidence: float) -> int:
    """Samples for ``P(|estimate - p| > width) <= 1 - confidence`` by the Chernoff-Hoeffding bound."""
    return math.ceil(math.log(2.0 / (1.0 - confidence)) / (2.0 * width * width))


def refuse_unless_sampleable(spec: C.Spec) -> None:
    """The probability is defined: a forall prefix, every input random, one start."""
    sysm = spec.system
    if any(q.kind is not C.QuantifierKind.FORALL for q in spec.prefix):
        raise UnsupportedSpec(
            "verify --chance estimates the probability of a forall-prefixed formula; this prefix has an"
            " 'exists', and each sample would need it decided", None,
            "for a plan that holds with a probability, use 'hypercheck synth --chance P'")
    if sysm.is_black_box:
        raise UnsupportedSpec("verify --chance samples the system's equations, and this system is a black box",
                              None, "give the system 'next' equations")
    controls = [sysm.inputs[k].name for k in sysm.controls]
    if controls:
        raise UnsupportedSpec(
            f"verify --chance samples every input, and {', '.join(repr(c) for c in controls)}"
            f" {'is' if len(controls) == 1 else 'are'} chosen, not random: the probability is not defined",
            None, f"declare it as a random disturbance, e.g. 'disturbance {controls[0]} ~ uniform(lo, hi)',"
                  " or verify for every choice without --chance")
    refuse_lawless(sysm, "verify --chance")
    if not sysm.init.is_point:
        raise UnsupportedSpec("verify --chance samples runs from one start, and the initial set is not a point",
                              None, "give every state one initial value")


def _batch(spec: C.Spec, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``n`` sampled tuples: whether the body holds of each, and whether one of its runs left the bounds."""
    sysm = spec.system
    x0 = np.array(sysm.init.lo, dtype=float)
    signals, out = [], np.zeros(n, dtype=bool)
    for _ in spec.prefix:
        u = np.zeros((n, spec.horizon, len(sysm.inputs)))
        u[:, :, list(sysm.disturbances)] = sample_disturbances(sysm, sysm.disturbances, (n, spec.horizon), rng)
        x = simulate(sysm, x0, u)
        out |= outside_state_bounds(sysm, x).any(axis=(1, 2))
        signals.append(x)
    assert spec.body is not None  # verify refuses a spec without a formula first
    ok = satisfaction(spec.body, signals)[..., 0] & ~out
    return ok, out


def estimate(spec: C.Spec, samples: int, confidence: float, seed: int, stop=lambda: None) -> Probability:
    """The Monte Carlo estimate over ``samples`` tuples, with its Clopper-Pearson interval."""
    rng = np.random.default_rng(seed)
    k = oob = done = 0
    while done < samples and stop() is None:
        ok, out = _batch(spec, min(BATCH, samples - done), rng)
        k, oob, done = k + int(ok.sum()), oob + int(out.sum()), done + len(ok)
    lo, hi = clopper_pearson(k, done, confidence) if done else (0.0, 1.0)
    return Probability(done, k, oob, k / done if done else float("nan"), confidence, lo, hi, seed=seed)


def sprt(spec: C.Spec, p: float, indifference: float, confidence: float, seed: int,
         stop=lambda: None) -> Probability:
    """Wald's sequential test of ``P >= p + d`` against ``P <= p - d``, each error at most ``1 - confidence``."""
    p_hi, p_lo = p + indifference, p - indifference
    if not 0.0 < p_lo < p_hi < 1.0:
        raise UnsupportedSpec(f"--prob-at-least {p:g} with --indifference {indifference:g} leaves no test:"
                              f" p - d and p + d must lie strictly between 0 and 1", None,
                              "ask a smaller --indifference")
    err = 1.0 - confidence
    # Wald's bounds A = 1 / err and B = err: each error probability is then at most err (Wald's
    # inequalities, alpha <= 1 / A and beta <= B), not only about it.
    accept_h1, accept_h0 = math.log(1.0 / err), math.log(err)
    step_hold, step_fail = math.log(p_lo / p_hi), math.log((1 - p_lo) / (1 - p_hi))
    rng = np.random.default_rng(seed)
    llr, k, oob, done = 0.0, 0, 0, 0
    decision = None
    while done < SAMPLES_MAX and stop() is None:
        ok, out = _batch(spec, SPRT_BATCH, rng)
        path = llr + np.cumsum(np.where(ok, step_hold, step_fail))
        crossed = np.nonzero((path >= accept_h1) | (path <= accept_h0))[0]
        m = int(crossed[0]) + 1 if len(crossed) else len(ok)
        k, oob, done, llr = k + int(ok[:m].sum()), oob + int(out[:m].sum()), done + m, float(path[m - 1])
        if len(crossed):
            decision = "below" if llr >= accept_h1 else "at least"
            break
    return Probability(done, k, oob, k / done if done else float("nan"), confidence, asked=p,
                       indifference=indifference, decision=decision, seed=seed)
