"""Chance-constrained plans (issue 35): random disturbances, the scenario approach, an a posteriori certificate.

``synth --chance p [--confidence c]`` asks for a plan whose body holds with probability at
least ``p`` over the plan's random disturbances (``w ~ normal(m, s)``, ``w ~ uniform(a, b)``).

* **Planning** is the scenario approach: the plan is solved against ``N`` sampled disturbance
  sequences at once (every one required to hold, one copy of the plan's run per sequence,
  sharing its controls and start: the robust machinery of ``solve.cegis``, with sampled
  scenarios instead of nature's counterexamples). No a priori scenario bound is used: the
  problem is a MILP, not convex, so the classic bounds do not apply to it.
* **The certificate** is a posteriori and independent of how the plan was found: ``M`` fresh
  sequences are drawn, the plan's run under each is simulated and checked by the monitor
  (the body, and the state bounds), and ``k`` violations give the exact Clopper-Pearson upper
  bound ``eps`` on the violation probability. A plan is reported when ``eps <= 1 - p``;
  otherwise the violating sequences join the scenarios (with as many fresh ones) and the plan
  is solved again, up to :data:`ROUNDS` times. Each round's certificate is taken at
  ``beta / ROUNDS`` (a union bound over the rounds), so the plan reported holds with
  probability at least ``1 - eps`` with confidence at least ``1 - beta`` overall.

A chance plan is never ``proved``. Only a plan-only prefix (``exists a. ...``) is certified
so far: with further quantifiers, each sample would need the rest of the prefix decided.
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
from .answer import Answer
from .outcome import ChanceNote
from .verdict import Truth

ROUNDS = 4  # plans certified at most (each certificate at beta / ROUNDS)
SCENARIOS_MAX = 400  # sampled sequences a scenario program holds at most
SAMPLES_MAX = 200_000  # certificate samples at most


def clopper_pearson_upper(k: int, m: int, beta: float) -> float:
    """The exact (Clopper-Pearson) one-sided upper bound on a probability from ``k`` successes in ``m`` trials.

    The bound ``u`` solves ``P(Binomial(m, u) <= k) = beta``; it covers the true probability
    with confidence at least ``1 - beta``. 1 when ``k == m``.
    """
    if not 0 <= k <= m or m < 1:
        raise ValueError(f"need 0 <= k <= m and m >= 1, not k={k}, m={m}")
    if k == m:
        return 1.0
    return float(beta_dist.ppf(1.0 - beta, k + 1, m - k))


def sample_disturbances(system: C.System, columns: tuple[int, ...], shape: tuple[int, int],
                        rng: np.random.Generator) -> np.ndarray:
    """Draws ``shape + (len(columns),)`` of the disturbances ``columns`` from their laws."""
    out = np.empty(shape + (len(columns),))
    for j, k in enumerate(columns):
        law = system.inputs[k].law
        assert law is not None  # refused before: chance mode needs every disturbance's law
        name, a, b = law
        out[..., j] = rng.normal(a, b, size=shape) if name == "normal" else rng.uniform(a, b, size=shape)
    return out


def refuse_unless_certifiable(spec: C.Spec) -> None:
    """Chance mode's requirements: a plan-only prefix, disturbances on the plan, a law for each."""
    sysm = spec.system
    if len(spec.prefix) != 1:
        raise UnsupportedSpec(
            "synth --chance certifies plan-only formulas ('exists a. ...') so far; this prefix has"
            f" {len(spec.prefix)} quantifiers, and each sample would need the rest of it decided", None,
            "plan robustly over bounded disturbances without --chance")
    if not sysm.disturbances:
        raise UnsupportedSpec("synth --chance needs random disturbances, and the system declares none", None,
                              "declare e.g. 'disturbance w ~ normal(0, 0.01)' and use it in a 'next' equation")
    refuse_lawless(sysm, "synth --chance")


def refuse_lawless(sysm: C.System, command: str) -> None:
    """Sampling needs a law for every disturbance: a bounded one without it is refused, with the law to write."""
    for k in sysm.disturbances:
        u = sysm.inputs[k]
        if u.law is None:
            raise UnsupportedSpec(
                f"{command} samples the disturbances, and '{u.name}' has bounds but no distribution", None,
                f"write e.g. 'disturbance {u.name} ~ uniform({u.lo:g}, {u.hi:g})'")


def plan(eng, chance: float, confidence: float, objective: C.Objective | None,
         min_robustness: float) -> tuple[Answer, ChanceNote | None]:
    """The chance plan of ``eng``'s spec (a :class:`~.cegis.Cegis`), and its certificate."""
    from .cegis import PLAN, Driven

    spec, limits = eng.spec, eng.limits
    sysm, N = spec.system, spec.horizon
    eps, beta = 1.0 - chance, 1.0 - confidence
    beta_r = beta / ROUNDS
    samples = min(SAMPLES_MAX, math.ceil(10.0 * math.log(1.0 / beta_r) / eps))
    n = min(SCENARIOS_MAX, max(10, math.ceil(1.0 / eps)))
    rng = np.random.default_rng(limits.seed)
    scenarios = sample_disturbances(sysm, eng.nature, (n, N), rng)
    # Every scenario keeps the body and the state bounds (what the certificate checks) with one
    # margin, maximised up to what a disturbance of SPREAD standard deviations (or a uniform one's
    # half-width) can move a row: more margin buys little, and proving it costs the most.
    assert spec.body is not None  # synth refuses a spec without a formula first
    body = C.And((spec.body, eng._stays(PLAN)))
    cap = eng._tube(body, spread=np.array([_spread(sysm.inputs[k]) for k in eng.nature]))
    note, cand = None, None
    for r in range(1, ROUNDS + 1):
        instances = [{PLAN: Driven(PLAN, w)} for w in [eng._nominal_w(), *scenarios]]
        solved = eng._solve(body, [PLAN], instances, objective, robust=True, min_robustness=min_robustness,
                            margin_cap=cap)
        out = solved[0]
        if out.truth is not Truth.SAT:
            why = ("no plan satisfies every sampled scenario (this says nothing of the chance: a rarer scenario"
                   " may be the one no plan meets)" if out.truth is Truth.UNSAT else "; ".join(out.reasons))
            reasons = (f"round {r}: the scenario program over {len(instances)} sequences found no plan: {why}",)
            return Answer(truth=Truth.UNKNOWN, exact=False, traces={} if cand is None else {PLAN: cand},
                          reasons=reasons), note
        cand = eng._traces(solved, [PLAN])[PLAN]  # the nominal run (the first instance)
        W = sample_disturbances(sysm, eng.nature, (samples, N), rng)  # fresh: independent of the plan
        bad = _violating(spec, eng, cand, W)
        k = int(bad.sum())
        ub = clopper_pearson_upper(k, samples, beta_r)
        note = ChanceNote(chance, confidence, samples, k, ub, len(instances), r)
        if ub <= eps:
            return Answer(truth=Truth.SAT, exact=False, traces={PLAN: cand}), note
        stop = limits.stop_reason()
        if stop is not None or r == ROUNDS or len(instances) >= SCENARIOS_MAX:
            break
        # The sequences that broke this plan, and as many fresh ones, join the scenarios.
        grow = min(len(scenarios), SCENARIOS_MAX - len(instances))
        scenarios = np.concatenate([scenarios, W[bad][:grow // 2 or 1],
                                    sample_disturbances(sysm, eng.nature, (grow - grow // 2, N), rng)])
    assert note is not None and cand is not None  # every round that gets here found a plan and checked it
    return Answer(truth=Truth.UNKNOWN, exact=False, traces={PLAN: cand},
                  reasons=(f"no certified plan: the last plan's violation probability is at most {note.epsilon:.4g}"
                           f" ({note.violations} violations in {note.samples} samples), above the {eps:.4g} asked,"
                           f" after {note.rounds} round(s) of at most {ROUNDS}",)), note


SPREAD = 1.0  # standard deviations of a normal disturbance the scenario program's margin aims to cover


def _spread(u: C.InputDecl) -> float:
    """How far a random disturbance strays from its nominal value, for the margin's cap."""
    assert u.law is not None  # refused before
    name, a, b = u.law
    return SPREAD * b if name == "normal" else (b - a) / 2


def _violating(spec: C.Spec, eng, cand, W: np.ndarray) -> np.ndarray:
    """Which of the disturbance sequences ``W (M, N, k)`` make the plan's run break the body or a state bound."""
    sysm = spec.system
    u = np.repeat(cand.inputs[None], len(W), axis=0)
    u[:, :, list(eng.nature)] = W
    tr = simulate(sysm, cand.states[0], u)
    assert spec.body is not None  # synth refuses a spec without a formula first
    ok = satisfaction(spec.body, [tr])[:, 0] & ~outside_state_bounds(sysm, tr).any(axis=(1, 2))
    return ~ok
