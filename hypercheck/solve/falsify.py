"""Falsification by differential evolution: the cheap first try at a counterexample.

The universally quantified traces' inputs are parametrised by a few control
points per input (linear interpolation over the horizon; integer and
finite-set inputs are rounded to their domain), plus their initial state when
the initial set is a box.  Differential evolution minimises the body's true
robustness (simulated on the true dynamics, computed by the monitor) over the
whole population in one vectorised call.  Traces that leave the state bounds
or start outside the initial set are not traces of the system: they get a
positive penalty and never count.

A result is only returned after the monitor confirms it on the true dynamics:
the Boolean semantics is false and the traces are traces of the system
(``semantics.traces.is_trace``, the same test a plan passes).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .. import core as C
from ..semantics.monitor import robustness as monitor_robustness
from ..semantics.monitor import satisfaction as monitor_satisfaction
from ..semantics.simulate import rollout, simulate
from ..semantics.traces import TOLERANCE, are_traces, init_violations, snap_inputs
from .backends.scipy_de import minimise_de
from .problem import Candidate

CONTROL_POINTS = 6
POPULATION = 30
GENERATIONS = 40


@dataclass(frozen=True)
class Falsification:
    """What a search found: a confirmed counterexample (None if none) and how many simulations it took."""

    counterexample: Candidate | None
    evaluations: int


class _Param:
    """Decision vector <-> input sequences and initial states of the free traces."""

    def __init__(self, system: C.System, N: int, n_free: int):
        self.sys, self.N, self.n_free = system, N, n_free
        self.nu, self.nx = len(system.inputs), len(system.states)
        self.K = max(1, min(N, CONTROL_POINTS))
        knots = np.linspace(0, max(N - 1, 0), self.K)
        t = np.arange(N)
        W = np.zeros((N, self.K))
        for i in range(N):  # linear interpolation weights between neighbouring knots
            if self.K == 1:
                W[i, 0] = 1.0
                continue
            j = min(int(np.searchsorted(knots, t[i], side="right")) - 1, self.K - 2)
            w = (t[i] - knots[j]) / (knots[j + 1] - knots[j])
            W[i, j], W[i, j + 1] = 1 - w, w
        self.W, self.knots = W, knots
        init = system.init
        # Initial states inside the box are searched; a polytope's rows are a penalty (see value()).
        self.free_x0 = [i for i in range(self.nx) if init.hi[i] > init.lo[i]]
        self.per = self.K * self.nu + len(self.free_x0)
        self.D = n_free * self.per

    def bounds(self) -> np.ndarray:
        lo = np.array([u.lo for u in self.sys.inputs])
        hi = np.array([u.hi for u in self.sys.inputs])
        one = np.concatenate([np.repeat(lo, self.K), np.array(self.sys.init.lo)[self.free_x0]])
        two = np.concatenate([np.repeat(hi, self.K), np.array(self.sys.init.hi)[self.free_x0]])
        return np.stack([np.tile(one, self.n_free), np.tile(two, self.n_free)], axis=1)

    def decode(self, X: np.ndarray):
        """Inputs (S, n_free, N, nu) and initial states (S, n_free, nx) of a population X (D, S)."""
        S = X.shape[1]
        Z = X.T.reshape(S, self.n_free, self.per)
        ctrl = Z[:, :, : self.K * self.nu].reshape(S, self.n_free, self.nu, self.K)
        u = snap_inputs(self.sys, np.einsum("tk,sfik->sfti", self.W, ctrl))
        x0 = np.broadcast_to(np.array(self.sys.init.lo, dtype=float), (S, self.n_free, self.nx)).copy()
        if self.free_x0:
            x0[:, :, self.free_x0] = Z[:, :, self.K * self.nu:]
        return u, x0


def falsify(spec: C.Spec, body: C.Formula, fixed: dict[int, np.ndarray], free: list[int], *, seed: int = 0,
            generations: int = GENERATIONS, stop: Callable[[], object] | None = None) -> Falsification:
    """A search for an assignment of the ``free`` positions that makes ``body`` false.

    ``fixed`` maps the other prefix positions to their state trajectories; the search ends
    early when ``stop()`` is truthy (the run's budget is spent).  A counterexample
    is only returned confirmed: its traces (the free positions', in the order of ``free``) are
    traces of the system and the body is false on them on the true dynamics.
    """
    sysm, N = spec.system, spec.horizon
    n_pos = len(spec.prefix)
    par = _Param(sysm, N, len(free))
    if par.D == 0:
        return Falsification(None, 0)

    def rollout_population(X):
        u, x0 = par.decode(X)
        S = u.shape[0]
        tr = simulate(sysm, x0.reshape(S * len(free), -1), u.reshape(S * len(free), N, -1))
        return u, x0, tr.reshape(S, len(free), N + 1, -1)

    def signals(traces):
        out = []
        for q in range(n_pos):
            if q in fixed:
                out.append(np.asarray(fixed[q], dtype=float)[None])
            else:
                out.append(traces[:, free.index(q)])
        return out

    lo_s = np.array([s.lo for s in sysm.states])
    hi_s = np.array([s.hi for s in sysm.states])

    evaluations = 0  # simulations run (scipy's nfev counts the vectorised calls instead)

    def value(X):
        nonlocal evaluations
        evaluations += X.shape[1]
        _, x0, tr = rollout_population(X)
        with np.errstate(all="ignore"):
            r = monitor_robustness(body, signals(np.nan_to_num(tr, nan=1e6, posinf=1e6, neginf=-1e6)))[:, 0]
            # How far each candidate is from being a trace of the system: beyond the tolerance that
            # decides it, so that what the search finds is what is_trace accepts.
            out = np.maximum(lo_s - tr, 0) + np.maximum(tr - hi_s, 0)
            viol = np.maximum(out - TOLERANCE, 0.0).sum(axis=(1, 2, 3))
            viol = viol + np.maximum(init_violations(sysm, x0) - TOLERANCE, 0.0).sum(axis=(1, 2))
        viol = np.where(np.isfinite(viol), viol, 1e6)
        return np.where(viol > 0, np.maximum(r, 0.0) + 1.0 + viol, r)

    rng = np.random.default_rng(seed)
    bounds = par.bounds()
    S = int(min(max(POPULATION, 2 * par.D), 80))
    init = bounds[:, 0] + rng.random((S, par.D)) * (bounds[:, 1] - bounds[:, 0])
    # Integer and set inputs are rounded in decode(); DE itself searches a box.
    x_best, _, _ = minimise_de(value, bounds, init=init, maxiter=generations, seed=seed, stop_below=0.0,
                                  stop=stop)
    u, x0 = par.decode(x_best[:, None])
    traces = rollout(sysm, x0[0], u[0])
    sig = signals(np.stack([t.states for t in traces])[None])
    r = float(monitor_robustness(body, sig)[0, 0])
    holds = bool(monitor_satisfaction(body, sig)[0, 0])
    if holds or not are_traces(sysm, traces):
        return Falsification(None, evaluations)
    return Falsification(Candidate(traces, r, False), evaluations)
