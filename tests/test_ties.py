"""Ties: a trace that shares its leader's MILP columns up to a step is a restriction of the untied MILP.

* with no ties the MILP is the one encoded before ties existed (digests taken at
  commit 38f193c, values rounded to 9 significant digits);
* a tied plan's prefix decodes to the leader's, and its traces are true rollouts;
* on linear systems the tied optimum is never better than the untied exact optimum,
  and it is reached by a plan of the untied problem (brute force confirms it).
"""

from __future__ import annotations

import dataclasses
import hashlib
import random

import numpy as np
import pytest

from hypercheck import api
from hypercheck.semantics.monitor import evaluate_trace_set, robustness
from hypercheck.semantics.simulate import simulate
from hypercheck.solve import backends
from hypercheck.solve.encode import Formulation, Margins, encode
from hypercheck.solve.limits import Limits
from hypercheck.solve.plan import Planner, instances_of
from hypercheck.solve.strategies.exact import linear
from hypercheck.solve.problem import Problem, Tie
from hypercheck.solve.verdict import Truth
from systems import SYSTEMS, FormulaGen, all_traces, double_integrator
import lanes


def _digest(m) -> str:
    h = hashlib.sha256()
    A = m.A.tocsr()
    A.sort_indices()
    for arr in (m.c, A.data, m.row_lo, m.row_hi, m.lb, m.ub):
        h.update(np.array2string(np.asarray(arr, dtype=float), precision=9, threshold=10**9,
                                 floatmode="maxprec").encode())
    for arr in (A.indices, A.indptr, m.integrality):
        h.update(np.asarray(arr, dtype=np.int64).tobytes())
    return h.hexdigest()[:16]


def _digest_specs() -> list[str]:
    rng = random.Random(5)
    out = []
    for _ in range(6):
        text, states, dim = SYSTEMS[rng.choice(["walk", "jumpy", "plane"])]
        body = FormulaGen(rng, ["a", "b"], states, dim, 3).formula(3, rng.randint(2, 6))
        out.append(text + f"horizon 3\ntolerance 0.5\nformula exists a. exists b. {body}\nmaximize robustness\n")
    out.append(double_integrator() + "horizon 8\nregion G = box(pos: [7, 8] x [8, 9])\nformula exists a. exists b."
               " F[0, 8] (a.pos in G) & G[0, 8] (b.pos not in G) & F[2, 3] (a.pos == b.pos)\ntolerance 0.1\n"
               "minimize pathlength(a.pos) - 0.1 * robustness\n")
    return out


# (phase one with a shared margin, objective with split margins) per spec of _digest_specs(), at 38f193c.
BEFORE_TIES = [
    ("c2f420f2028078a1", "d49de9ebae68007a"), ("4ce9213ce019a82f", "a78d8e68920864cb"),
    ("347ded01a6a22b73", "07017476ce26a96d"), ("1034605734303b5b", "16dd78aba7130d45"),
    ("1a99572302670c2d", "5aa2651491aad4fa"), ("914dd476c6703f44", "64448842ca3e7613"),
    ("aa2c9ac744430ecc", "294e2fbedf6ff91b"),
]


def _problem(spec, ties=()):
    n, inst = instances_of(spec, {})
    return Problem(spec, spec.body, n, inst, spec.objective, ties=tuple(ties))


def test_without_ties_the_milp_is_the_one_encoded_before_ties_existed():
    # The digests are of F as choice binaries, the only form of F when ties came (issue 14 made
    # the hull form and exactly-one choices the defaults): the formulation is given, so that this stays a
    # test of ties.
    old = Formulation(eventually="free", choices="any")
    for text, (one, two) in zip(_digest_specs(), BEFORE_TIES, strict=True):
        p = _problem(api.loads(text))
        assert _digest(encode(p, margins=Margins("shared", 0.0), formulation=old).milp) == one
        assert _digest(encode(p, margins=Margins("split", 0.1, 0.05), phase_one=False, formulation=old).milp) == two


def test_a_tied_prefix_decodes_to_the_leaders_and_the_rest_follows_the_dynamics(solver):
    # b must be far from a at the end, so the tie is all that makes their starts equal.
    spec = api.loads(double_integrator() + "horizon 8\nregion G = box(pos: [6, 8] x [6, 8])\n"
                     "region H = box(pos: [0, 2] x [0, 2])\nformula exists a. exists b."
                     " F[6, 8] (a.pos in G) & F[6, 8] (b.pos in H)\nmaximize robustness\n")
    untied = encode(_problem(spec), margins=Margins("shared", 0.0)).milp
    tied_enc = encode(_problem(spec, [Tie(1, 0, 3)]), margins=Margins("shared", 0.0))
    nx, nu = len(spec.system.states), len(spec.system.inputs)
    # The tie removes b's states 0..3 and inputs 0..2 and the dynamics rows of steps 0..2.
    assert tied_enc.milp.n_vars == untied.n_vars - 4 * nx - 3 * nu
    assert tied_enc.milp.n_rows < untied.n_rows
    res = backends.get(solver).solve(tied_enc.milp, Limits.of(spec.options, solver=solver))
    assert res.status.value == "optimal"
    u, x0 = tied_enc.decode(res.x)
    assert np.array_equal(u[1, :3], u[0, :3]) and np.array_equal(x0[1], x0[0])
    xs = simulate(spec.system, x0, u)
    assert np.array_equal(xs[1, :4], xs[0, :4])
    # The MILP's own states are the rollouts (linear dynamics), tied columns included.
    g = tied_enc.milp.groups
    for d in range(2):
        assert np.allclose(res.x[g[f"x{d}"]], xs[d], atol=1e-6)
    assert not np.allclose(xs[1, -1], xs[0, -1])  # and b did branch off


def _tie_cases(n: int, seed: int):
    rng = random.Random(seed)
    out = []
    for i in range(n):
        name = rng.choice(["walk", "jumpy", "plane"])
        text, states, dim = SYSTEMS[name]
        horizon = 3
        body = FormulaGen(rng, ["a", "b"], states, dim, horizon).formula(horizon, rng.randint(2, 6))
        until = rng.randint(0, horizon)
        out.append(pytest.param(text + f"horizon {horizon}\ntolerance 0.5\nformula exists a. exists b. {body}\n"
                                "maximize robustness\n", until, id=f"{i}-{name}-until{until}"))
    return out


@pytest.mark.family
@pytest.mark.parametrize("text,until", lanes.family(_tie_cases(24, 11), "test_the_tied_optimum_is_never_better_than_the_untied_one"))
def test_the_tied_optimum_is_never_better_than_the_untied_one(text, until, solver):
    spec = api.loads(text)
    limits = Limits.of(spec.options, solver=solver)
    backend = backends.get(solver)
    free = linear(Planner(_problem(spec), limits, backend))
    tied = linear(Planner(_problem(spec, [Tie(1, 0, until)]), limits, backend))
    traces = all_traces(spec)
    best = evaluate_trace_set(spec.prefix, spec.body, traces).robustness  # brute force, untied
    if tied.truth is Truth.SAT:
        c = tied.judged
        assert c.satisfied
        # It is a plan of the untied problem: a true pair of traces, b a copy of a up to the tie.
        assert np.array_equal(c.states[1][:until + 1], c.states[0][:until + 1])
        assert np.array_equal(c.inputs[1][:until], c.inputs[0][:until])
        assert c.robustness <= best + 1e-6
        assert free.truth is Truth.SAT and c.robustness <= free.judged.robustness + 1e-6
    if free.truth is Truth.UNSAT:
        assert tied.truth is Truth.UNSAT
    # Brute force over the tied pairs (b a copy of a up to the tie): the tied MILP's answer is their optimum.
    # (Every pair evaluated by broadcasting, the untied ones masked out: no copies of the pairs.)
    prefix = traces[:, :until + 1].reshape(len(traces), -1)
    same = (prefix[:, None, :] == prefix[None, :, :]).all(axis=2)
    every = robustness(spec.body, [traces[:, None], traces[None, :]])[..., 0]
    tied_best = float(np.where(same, every, -np.inf).max())
    if tied_best > 1e-9:
        assert tied.truth is Truth.SAT and tied.judged.robustness == pytest.approx(tied_best, abs=1e-6)
    elif tied_best < -1e-9:
        assert tied.truth is Truth.UNSAT


def test_a_tie_must_point_to_an_earlier_untied_trace():
    spec = api.loads(SYSTEMS["walk"][0] + "horizon 2\nformula exists a. exists b. exists c. a.x <= b.x\n")
    for bad in ([Tie(0, 1, 1)], [Tie(1, 0, 1), Tie(2, 1, 1)], [Tie(1, 0, 3)]):
        with pytest.raises(ValueError):
            encode(dataclasses.replace(_problem(spec), ties=tuple(bad)))
