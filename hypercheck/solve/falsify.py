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
# INTERPOLATIONS: the command's words, which the engine checks from here.
from ..options import FALSIFY_CONTROL_POINTS, FALSIFY_INTERPOLATION, INTERPOLATIONS  # noqa: F401
from ..errors import SolverError
from ..semantics.blackbox import Interrupted, guarded, worker_signals
from ..semantics.monitor import robustness as monitor_robustness
from ..semantics.monitor import satisfaction as monitor_satisfaction
from ..semantics.simulate import rollout, simulate, simulate_each
from ..semantics.traces import TOLERANCE, Trace, are_traces, init_violations, snap_inputs
from .backends.scipy_de import minimise_de
from .problem import Judged

POPULATION = 30
GENERATIONS = 40


@dataclass(frozen=True)
class Falsification:
    """What a search found: a confirmed counterexample (None if none) and how many simulations it took."""

    counterexample: Judged | None
    evaluations: int


class _Param:
    """Decision vector <-> input sequences and initial states of the free traces."""

    def __init__(self, system: C.System, N: int, n_free: int, control_points: int = FALSIFY_CONTROL_POINTS,
                 interpolation: str = FALSIFY_INTERPOLATION):
        self.sys, self.N, self.n_free = system, N, n_free
        self.nu, self.nx = len(system.inputs), len(system.states)
        self.K = max(1, min(N, control_points))
        knots = np.linspace(0, max(N - 1, 0), self.K)
        t = np.arange(N)
        W = np.zeros((N, self.K))
        for i in range(N):
            if self.K == 1:
                W[i, 0] = 1.0
            elif interpolation == "constant":  # K equal segments of the horizon, one value each
                W[i, min(self.K - 1, i * self.K // N)] = 1.0
            else:  # linear interpolation weights between neighbouring knots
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


FAR = 1e6  # what a non-finite state reads as to the monitor, and the penalty of a non-finite distance


def _trace_penalty(system: C.System, traces: np.ndarray, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(states the monitor can read, penalty)`` of candidates: states ``(S, m, N+1, nx)``, initial states ``(S, m, nx)``.

    The penalty is how far each candidate is from being traces of the system, beyond the
    tolerance that decides it (so what a search finds is what ``is_trace`` accepts): 0 for
    traces of the system, :data:`FAR` where the distance is not finite. Non-finite states read
    as +-``FAR``, which the monitor evaluates without nan.
    """
    with np.errstate(all="ignore"):
        clean = np.nan_to_num(traces, nan=FAR, posinf=FAR, neginf=-FAR)
        lo = np.array([s.lo for s in system.states])
        hi = np.array([s.hi for s in system.states])
        out = np.maximum(lo - traces, 0) + np.maximum(traces - hi, 0)
        penalty = np.maximum(out - TOLERANCE, 0.0).sum(axis=(1, 2, 3))
        penalty = penalty + np.maximum(init_violations(system, x0) - TOLERANCE, 0.0).sum(axis=(1, 2))
    return clean, np.where(np.isfinite(penalty), penalty, FAR)


def first_counterexample(spec: C.Spec, body: C.Formula, fixed: dict[int, np.ndarray], free: list[int], *,
                         seed: int = 0, generations: int = GENERATIONS,
                         stop: Callable[[], object] | None = None, pinned: dict | None = None) -> Falsification:
    """A search for an assignment of the ``free`` positions that makes ``body`` false.

    ``fixed`` maps the other prefix positions to their state trajectories; the search ends
    early when ``stop()`` is truthy (the run's budget is spent).  A counterexample
    is only returned confirmed: its traces (the free positions', in the order of ``free``) are
    traces of the system and the body is false on them on the true dynamics.
    ``pinned`` maps an index into ``free`` to ``(columns, values (N, k), x0)``: those input
    columns and the start are given, the rest searched (nature's disturbances of a plan).
    """
    sysm, N = spec.system, spec.horizon
    n_pos = len(spec.prefix)
    par = _Param(sysm, N, len(free))
    if par.D == 0:
        return Falsification(None, 0)
    pinned = pinned or {}

    def decode(X):
        u, x0 = par.decode(X)
        for f, (cols, values, start) in pinned.items():
            u[:, f][:, :, list(cols)] = values
            x0[:, f] = start
        return u, x0

    def rollout_population(X):
        u, x0 = decode(X)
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

    evaluations = 0  # simulations run (scipy's nfev counts the vectorised calls instead)

    bounded = [f for f in range(len(free)) if f not in pinned]  # a pinned run may leave the bounds

    def value(X):
        nonlocal evaluations
        evaluations += X.shape[1]
        _, x0, tr = rollout_population(X)
        clean, viol = _trace_penalty(sysm, tr, x0)
        if pinned:  # only the traces that must stay within the bounds are penalised for leaving them
            _, viol = _trace_penalty(sysm, tr[:, bounded], x0[:, bounded])
        with np.errstate(all="ignore"):
            r = monitor_robustness(body, signals(clean))[:, 0]
        return np.where(viol > 0, np.maximum(r, 0.0) + 1.0 + viol, r)

    rng = np.random.default_rng(seed)
    bounds = par.bounds()
    S = int(min(max(POPULATION, 2 * par.D), 80))
    init = bounds[:, 0] + rng.random((S, par.D)) * (bounds[:, 1] - bounds[:, 0])
    # Integer and set inputs are rounded in decode(); DE itself searches a box.
    x_best, _, _ = minimise_de(value, bounds, init=init, maxiter=generations, seed=seed, stop_below=0.0,
                                  stop=stop)
    u, x0 = decode(x_best[:, None])
    traces = rollout(sysm, x0[0], u[0])
    sig = signals(np.stack([t.states for t in traces])[None])
    r = float(monitor_robustness(body, sig)[0, 0])
    holds = bool(monitor_satisfaction(body, sig)[0, 0])
    if holds or not are_traces(sysm, traces, unbounded=tuple(pinned)):
        return Falsification(None, evaluations)
    return Falsification(Judged(traces, r, False), evaluations)


# ---------------------------------------------------------------------------- the falsify command

RESTART_SEED_STEP = 7919  # restart k of an optimiser that ended by itself runs with seed + k * this


@dataclass(frozen=True)
class Search:
    """What ``hypercheck falsify``'s search gives back (``solve.engine.falsification`` turns it into an outcome).

    ``counterexample``: confirmed (re-simulated, re-monitored: the Boolean semantics is false and
    its traces are traces of the system), or None. ``closest``: without one, the traces of the
    system of lowest robustness the search reached (None if it reached none). ``lowest``: their
    robustness (the counterexample's when there is one). ``simulations``: trace rollouts run,
    the confirmation's included, never more than the budget; ``simulations_to_falsify``: the
    rollouts run up to and including the candidate that was confirmed. ``progress``: (rollouts,
    lowest robustness) at each improvement.
    """

    counterexample: Judged | None
    closest: tuple | None
    lowest: float | None
    simulations: int
    simulations_to_falsify: int | None
    progress: tuple[tuple[int, float], ...]
    reasons: tuple[str, ...]
    warnings: tuple[str, ...]


def _score(system: C.System, body: C.Formula, u: np.ndarray, x0: np.ndarray):
    """``(robustness, penalty, violated, states, problems)`` of candidates: inputs ``(S, m, N, nu)``, initial states ``(S, m, nx)``.

    ``penalty`` is how far a candidate is from being traces of the system (0: it is, within the
    tolerance ``is_trace`` uses); ``violated``: a trace of the system on which the body is false;
    ``problems``: the messages of the traces the simulator got wrong (they get the largest penalty).
    """
    S, m, N = u.shape[:3]
    with np.errstate(all="ignore"):
        # A trace a Python simulator got wrong (it raised, or returned nan, inf or a wrong shape)
        # comes back all nan with its message: it is no trace of the system, and the search goes on.
        run = simulate_each(system, x0.reshape(S * m, -1), u.reshape(S * m, N, -1))
        tr = run.traces.reshape(S, m, N + 1, -1)
        clean, viol = _trace_penalty(system, tr, x0)
        r = monitor_robustness(body, [clean[:, q] for q in range(m)])[:, 0]
    violated = (viol == 0) & (r <= 0)
    if violated.any():  # robustness 0 decides nothing: the Boolean semantics does
        idx = np.nonzero(violated)[0]
        sat = monitor_satisfaction(body, [tr[idx, q] for q in range(m)])[:, 0]
        violated[idx] = ~sat.astype(bool)
    return r, viol, violated, tr, run.problems


_WORKER: dict[str, tuple[C.System, C.Formula]] = {}


def _init_worker(system: C.System, body: C.Formula, parent: int) -> None:
    worker_signals(parent)  # search() ends its workers (SIGKILL); they end with it
    _WORKER["ctx"] = (system, body)


def _score_chunk(u: np.ndarray, x0: np.ndarray):
    return _score(*_WORKER["ctx"], u, x0)


class _Objective:
    """The optimiser's objective: counts rollouts against the budget, keeps the lowest and the first violation."""

    def __init__(self, spec: C.Spec, par: _Param, budget: int, stop: Callable[[], str | None], pool, jobs: int,
                 on_progress: Callable[[int, float | None], None]):
        self.spec, self.par, self.budget, self.stop, self.pool, self.jobs = spec, par, budget, stop, pool, jobs
        self.m = len(spec.prefix)
        self.on_progress = on_progress
        self.simulations = 0
        self.lowest: float | None = None
        self.closest: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # (u, x0, states) of the lowest, each (m, ...)
        self.found: tuple[np.ndarray, np.ndarray, int] | None = None  # (u, x0, simulations) of the first violating candidate
        self.progress: list[tuple[int, float]] = []
        self.reason: str | None = None
        self.failed = 0  # rollouts the simulator got wrong (skipped: not traces)
        self.first_problem: str | None = None
        self.first_outside: str | None = None  # where the first rollout that left the state bounds left them

    def _room(self) -> int:
        """Candidates the budget still allows, keeping one candidate's rollouts for the confirmation."""
        return max(0, (self.budget - self.m - self.simulations) // self.m)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """The values of the candidates ``X`` (S, D). The first population is rolled out in batches
        of 1, 2, 4, ... candidates, each after the last found nothing: an easy requirement (one
        that most inputs violate) ends after a simulation or two, as a sequential search would,
        instead of the whole population; the later populations go to the simulator whole."""
        if self.simulations == 0 and len(X) > 1:
            out, a, k = [], 0, 1
            while a < len(X):
                out.append(self._batch(X[a:a + k]))
                a, k = a + k, 2 * k
            return np.concatenate(out)
        return self._batch(X)

    def _batch(self, X: np.ndarray) -> np.ndarray:
        from .backends.optimizers import Halt

        room = self._room()
        if room == 0 or self.found is not None:
            self.reason = self.reason or f"the budget of {self.budget} simulations was spent"
            raise Halt
        S = len(X)
        take = min(S, room)
        u, x0 = self.par.decode(X[:take].T)
        try:
            r, viol, violated, tr, problems = self._evaluate(u, x0)
        except Interrupted as e:  # a signal or the time limit, inside a simulator call: its batch is lost
            self.reason = self.stop() or e.reason
            raise Halt from None
        self.simulations += take * self.m
        if problems:
            self.failed += len(problems)
            self.first_problem = self.first_problem or problems[0]
        values = np.full(S, np.inf)
        values[:take] = np.where(viol > 0, np.maximum(r, 0.0) + 1.0 + viol, r)
        ok = np.nonzero(viol == 0)[0]
        if self.first_outside is None and self.lowest is None and not len(ok):
            self.first_outside = _first_outside(self.spec.system, tr[:take], self.spec.prefix)
        if len(ok):
            i = int(ok[np.argmin(r[ok])])
            if self.lowest is None or r[i] < self.lowest:
                self.lowest = float(r[i])
                self.closest = (u[i].copy(), x0[i].copy(), tr[i].copy())
                self.progress.append((self.simulations, self.lowest))
        if violated.any():
            i = int(np.nonzero(violated)[0][0])
            # The rollouts up to this candidate: those of the batch after it were run too, but they
            # are counted in ``simulations``; a sequential search would have stopped here.
            self.found = (u[i].copy(), x0[i].copy(), self.simulations - (take - 1 - i) * self.m)
        self.on_progress(self.simulations, self.lowest)
        if self.found is not None:
            raise Halt
        if take < S:
            self.reason = f"the budget of {self.budget} simulations was spent"
            raise Halt
        why = self.stop()
        if why is not None:
            self.reason = why
            raise Halt
        return values

    def _evaluate(self, u, x0):
        if self.pool is None:
            assert self.spec.body is not None  # search() is only given a spec with a formula
            return _score(self.spec.system, self.spec.body, u, x0)
        chunks = [c for c in np.array_split(np.arange(len(u)), self.jobs) if len(c)]
        # The wait for the workers is guarded as a simulator call is: a signal or the time limit
        # ends it (and search() then ends the workers, which may be inside a call that hangs).
        from concurrent.futures.process import BrokenProcessPool

        try:
            with guarded(redirect=False):
                parts = list(self.pool.map(_score_chunk, [u[c] for c in chunks], [x0[c] for c in chunks]))
        except BrokenProcessPool:
            system = self.spec.system
            cause = (f'its simulator "{system.simulator}" runs in-process there, and a simulator that ends its'
                     " process or crashes ends the worker (without --in-process a crash fails only its rollouts)"
                     if system.simulator is not None else "it ran out of memory or was killed")
            raise SolverError(f"a worker process of the parallel search (-j {self.jobs}) ended during a batch:"
                              f" {cause}") from None
        return (*(np.concatenate([p[k] for p in parts]) for k in range(4)), tuple(q for p in parts for q in p[4]))


def _first_outside(system: C.System, tr: np.ndarray, prefix) -> str | None:
    """Where the first of ``tr`` (candidates ``(S, m, N + 1, nx)``) that leaves a state bound leaves it first."""
    from ..semantics.traces import first_bound_violation

    names = [q.name for q in prefix]
    return next((w for c in range(len(tr)) if (w := first_bound_violation(system, tr[c], names))), None)


def search(spec: C.Spec, *, budget: int, optimizer: str, control_points: int, interpolation: str, seed: int,
           stop: Callable[[], str | None], jobs: int = 1,
           on_progress: Callable[[int, float | None], None] = lambda n, r: None) -> Search:
    """A search for universal traces of ``spec`` (a forall-only prefix) that violate its body, within ``budget`` rollouts.

    The inputs of every trace are ``control_points`` values per input, held (``constant``) or
    interpolated (``linear``) over the horizon; a box initial set is searched too. ``stop()``
    returns why the run must end now (time limit, a signal), or None.
    """
    from .backends.optimizers import minimise

    assert spec.body is not None  # engine.falsification refuses a spec without a formula first
    sysm, N, m = spec.system, spec.horizon, len(spec.prefix)
    par = _Param(sysm, N, m, control_points, interpolation)
    pool = None
    if jobs > 1:
        import multiprocessing
        import os
        from concurrent.futures import ProcessPoolExecutor

        earlier_children = set(multiprocessing.active_children())
        pool = ProcessPoolExecutor(max_workers=jobs, initializer=_init_worker, initargs=(sysm, spec.body, os.getpid()))
    obj = _Objective(spec, par, budget, stop, pool, jobs, on_progress)
    # Small populations: with budgets of hundreds of simulations, more generations beat a wider
    # spread (measured on the known-answer walkers of tests/test_falsify_cmd.py).
    population = int(min(max(10, par.D), 40))
    warnings: list[str] = []
    counterexample = None
    try:
        k = 0
        while True:
            before = obj.simulations
            minimise(optimizer, obj, par.bounds(), seed=seed + k * RESTART_SEED_STEP, population=population)
            k += 1
            if obj.found is not None:
                u, x0, at = obj.found
                obj.simulations += m  # the confirmation's rollouts (kept free by _room)
                try:
                    traces = rollout(sysm, x0, u)
                except Interrupted as e:
                    obj.reason = stop() or e.reason
                    warnings.append(f"a candidate found after {at} simulations could not be confirmed: the run"
                                    f" was stopped during its re-simulation ({obj.reason})")
                    obj.found = None
                    break
                sig = [t.states[None] for t in traces]
                r = float(monitor_robustness(spec.body, sig)[0, 0])
                holds = bool(monitor_satisfaction(spec.body, sig)[0, 0])
                if not holds and are_traces(sysm, traces):
                    counterexample = (Judged(traces, r, False), at)
                    break
                warnings.append(f"a candidate found after {at} simulations did not violate the formula when"
                                " re-simulated (a simulator that is not deterministic?): the search went on")
                obj.found = None
                continue
            if par.D == 0 and obj.reason is None:
                obj.reason = "nothing to search: no inputs and a point initial set (the one behaviour was checked)"
            if obj.reason is not None or obj.simulations == before:
                break  # halted, or an optimiser that ends without evaluating anything
    finally:
        if pool is not None:
            # Nothing is pending; after a stop a worker may be inside a call that never returns, and
            # the workers ignore the stop signals (the parent answers them): they are killed.
            for p in set(multiprocessing.active_children()) - earlier_children:
                p.kill()
            pool.shutdown(wait=True, cancel_futures=True)
    if obj.lowest is None and obj.simulations and obj.first_outside is not None:
        warnings.append(f"none of the {obj.simulations} rollout(s) stayed in the state bounds, so none is a trace of"
                        f" the system and nothing was falsified (the first to leave: {obj.first_outside}); widen"
                        " the bounds if the system may go there")
    if obj.failed:
        warnings.append(f"{obj.failed} of {obj.simulations} rollout(s) could not be simulated (the simulator got them"
                        f" wrong, or the dynamics overflow); they are not traces and were skipped (the first:"
                        f" {obj.first_problem})")
    if counterexample is not None:
        cand, at = counterexample
        return Search(cand, None, cand.robustness, obj.simulations, at, tuple(obj.progress), (), tuple(warnings))
    closest = None
    if obj.closest is not None:
        u, x0, tr = obj.closest
        closest = tuple(Trace(u[q], x0[q], tr[q]) for q in range(m))
    reasons = (obj.reason,) if obj.reason else ()
    return Search(None, closest, obj.lowest, obj.simulations, None, tuple(obj.progress), reasons, tuple(warnings))
