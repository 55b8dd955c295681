"""Polishing on the true dynamics: a smooth local ascent of a candidate that the linearisation left short of a plan.

The linearisation's MILP steps see the dynamics to first order only. Where the first-order
model is flat, they stall a hair below a plan: a unicycle standing still on a region's
edge, heading along it, must turn *and* move to enter it (``docs/encoding.md``, "a saddle
of the dynamics"), and a vertex solution of each linearised step puts its speed back at 0.

This strategy fixes the candidate's choices (at every ``max`` of the robustness, an
``Or``, an ``Eventually``, an ``Until``: the branch that gives it its value) and so gets a
smooth lower bound of the robustness: the least of the atom rows those choices rest on
(:func:`critical`). It raises that bound with SLSQP (scipy) over the inputs of the true
dynamics, with exact gradients (forward sensitivities of the rollout,
:func:`~hypercheck.semantics.linearise.step_jacobians`), inside a box around the
candidate's inputs and the state bounds, then reads the choices again at the result.

It proves nothing and decides nothing itself: what it returns is a candidate, re-simulated
and judged by the monitor on the whole body like every other (``evaluate_plan``), and it
only counts as a plan if :meth:`Planner.good` says so.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from ... import core as C
from ...core.expr import Expr, derivative, evaluate, variables
from ...core.normal import nnf
from ...semantics.linearise import step_jacobians
from ...semantics.traces import outside_state_bounds
from ..backends.nlp import raise_least
from ..plan import Planner, evaluate_plan
from ..problem import Decision, Judged

ROUNDS = 4  # choices read again at most this often (a round that does not raise the true robustness ends it)
BOX = 0.1  # each round moves every input at most this fraction of its range
NLP_ITERATIONS = 60  # SLSQP iterations per round
AT_ZERO = 1e-12  # a robustness this close to 0 is 0 up to rounding
HELD_AT_ZERO = 1e-9  # a round whose smooth bound ends this close to 0 is held there (SLSQP's precision)
INSIDE = 0.01  # a round that cannot leave its start tries again this fraction of its box inside (see _starts)


class _OutOfBudget(Exception):
    pass


def critical(f: C.Formula, sigs: list[np.ndarray], T: int) -> tuple[float, list[tuple[Expr, int]]]:
    """The robustness of ``f`` (negation normal form) at time 0 and the atom rows, with times, it rests on.

    ``sigs`` are the states ``(T, nx)`` of each prefix position. At each ``max`` (``Or``,
    ``Eventually``, ``Until``) the branch of the greatest value is kept, at each ``min``
    every branch; the least of the returned rows, as a function of the traces, is then a
    lower bound of the robustness everywhere and equal to it on ``sigs``.
    """
    rows: dict[Expr, np.ndarray] = {}
    memo: dict[tuple[int, int], tuple[float, list]] = {}

    def lookup(x: C.Var) -> np.ndarray:
        assert x.trace is not None  # a formula's variables name their trace
        return sigs[x.trace][:, x.index]

    def signal(row: Expr) -> np.ndarray:
        if row not in rows:
            with np.errstate(all="ignore"):
                v = np.asarray(evaluate(row, lookup), dtype=np.float64)
            rows[row] = np.broadcast_to(v, (T,)) if v.ndim == 0 else v
        return rows[row]

    def least(kids):
        return min((k[0] for k in kids), default=np.inf), [leaf for k in kids for leaf in k[1]]

    def greatest(kids):
        return max(kids, key=lambda k: k[0]) if kids else (-np.inf, [])

    def go(g: C.Formula, t: int) -> tuple[float, list]:
        key = (id(g), t)
        if key in memo:
            return memo[key]
        out: tuple[float, list]
        match g:
            case C.BoolConst(value):
                out = (np.inf if value else -np.inf, [])
            case C.Atom(_, rs, _):
                out = (min((float(signal(r)[t]) for r in rs), default=np.inf), [(r, t) for r in rs])
            case C.And(args):
                out = least([go(a, t) for a in args])
            case C.Or(args):
                out = greatest([go(a, t) for a in args])
            case C.Eventually(lo, hi, arg):
                out = greatest([go(arg, s) for s in range(t + lo, min(t + hi, T - 1) + 1)])
            case C.Always(lo, hi, arg):
                out = least([go(arg, s) for s in range(t + lo, min(t + hi, T - 1) + 1)])
            case C.Until(lo, hi, left, right):
                out = greatest([least([go(right, s)] + [go(left, r) for r in range(t + lo, s + 1)])
                                for s in range(t + lo, min(t + hi, T - 1) + 1)])
            case _:
                raise TypeError(f"not a core formula in negation normal form: {g!r}")
        memo[key] = out
        return out

    return go(f, 0)


def accepts(pl: Planner) -> bool:
    """Real inputs only (an integer or a set's value is the MILP's to choose, not a smooth ascent's)."""
    return all(u.domain == "real" for u in pl.problem.spec.system.inputs)


def polish(pl: Planner, cand: Judged) -> tuple[Judged, int] | None:
    """A better candidate near ``cand`` (with the SLSQP iterations it took), or None if none was found."""
    if not accepts(pl) or not np.isfinite(cand.robustness) or abs(cand.robustness) <= AT_ZERO:
        # At 0 within rounding, the candidate is held there by the formula (two rows that cancel,
        # as in a restriction's "not P" against P), not by the dynamics: nothing to polish.
        return None
    problem = pl.problem
    sysm = problem.spec.system
    body = nnf(problem.body)
    n_dec, N, nu = cand.inputs.shape
    nx = len(sysm.states)
    x0 = cand.x0
    lo = np.array([u.lo for u in sysm.inputs])
    hi = np.array([u.hi for u in sysm.inputs])
    # The free inputs: a tied trace's steps before its tie ends are its leader's.
    owner = np.arange(n_dec * N).reshape(n_dec, N)
    for tie in problem.ties:
        owner[tie.trace, :tie.until] = owner[tie.leader, :tie.until]
    free = np.unique(owner)
    slot = np.searchsorted(free, owner)  # (n_dec, N): which free step each step is
    n_free = len(free) * nu
    s_lo = np.array([s.lo for s in sysm.states])
    s_hi = np.array([s.hi for s in sysm.states])
    bounded = [(j, s_lo[j], 1.0) for j in range(nx) if np.isfinite(s_lo[j])] \
        + [(j, s_hi[j], -1.0) for j in range(nx) if np.isfinite(s_hi[j])]

    def expand(z: np.ndarray) -> np.ndarray:
        return z.reshape(-1, nu)[slot]

    def rollout(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The states ``(n_dec, N+1, nx)`` and their derivatives in ``z``, ``(n_dec, N+1, nx, n_free)``."""
        u = expand(z)
        xs = np.empty((n_dec, N + 1, nx))
        S = np.zeros((n_dec, N + 1, nx, n_free))
        xs[:, 0] = x0
        for t in range(N):
            F, A, B = step_jacobians(sysm, xs[:, t], u[:, t])
            xs[:, t + 1] = F
            S[:, t + 1] = np.einsum("dij,djk->dik", A, S[:, t])
            for d in range(n_dec):
                k = slot[d, t] * nu
                S[d, t + 1, :, k:k + nu] += B[d]
        return xs, S

    partials: dict[Expr, list[tuple[C.Var, Expr]]] = {}

    def rows_of(row: Expr) -> list[tuple[C.Var, Expr]]:
        if row not in partials:
            partials[row] = [(v, derivative(row, v)) for v in sorted(variables(row), key=lambda v: (v.trace, v.index))]
        return partials[row]

    fixed = np.zeros((len(free), nu), dtype=bool)
    fixed[np.isin(free % N, np.arange(min(pl.frozen, N)))] = True  # a branch's shared prefix stays as it is
    width = np.where(hi > lo, hi - lo, 0.0)
    z = cand.inputs[free // N, free % N].ravel()  # free step f is trace f // N's step f % N
    best, iterations = cand, 0
    for _ in range(ROUNDS):
        if pl.limits.stop_reason() is not None:
            break
        times: dict[tuple[int, Expr], list[int]] = defaultdict(list)
        for k, inst in enumerate(problem.instances):
            _value, leaves = critical(body, inst.signals(best.states), N + 1)
            for row, t in leaves:
                times[(k, row)].append(t)
        groups: dict[tuple[int, Expr], np.ndarray] = {key: np.unique(ts) for key, ts in times.items()}
        memo: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

        def constraints(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            """The critical rows (first) and the state bounds at inputs ``w``, with their Jacobian."""
            key = w.tobytes()
            if key in memo:
                return memo[key]
            if pl.limits.stop_reason() is not None:
                raise _OutOfBudget
            xs, S = rollout(w)
            vals, jac = [], []
            for (k, row), ts in groups.items():
                sigs = problem.instances[k].signals(xs)
                sources = problem.instances[k].sources

                def at(v: C.Var, sigs=sigs, ts=ts) -> np.ndarray:
                    assert v.trace is not None  # a formula's variables name their trace
                    return sigs[v.trace][ts, v.index]

                with np.errstate(all="ignore"):
                    v = np.broadcast_to(np.asarray(evaluate(row, at), dtype=np.float64), ts.shape)
                g = np.zeros((len(ts), n_free))
                for var, dv in rows_of(row):
                    assert var.trace is not None  # a formula's variables name their trace
                    src = sources[var.trace]
                    if isinstance(src, Decision):
                        with np.errstate(all="ignore"):
                            c = np.broadcast_to(np.asarray(evaluate(dv, at), dtype=np.float64), ts.shape)
                        g += c[:, None] * S[src.index, ts, var.index]
                vals.append(v)
                jac.append(g)
            for j, bound, sign in bounded:  # every trace inside the state bounds
                vals.append(sign * (xs[:, 1:, j].ravel() - bound))
                jac.append(sign * S[:, 1:, j].reshape(-1, n_free))
            out = np.concatenate(vals), np.vstack(jac)
            if not np.all(np.isfinite(out[0])) or not np.all(np.isfinite(out[1])):
                raise _OutOfBudget  # out of a predicate's or the dynamics' domain: no smooth ascent here
            memo.clear()
            memo[key] = out
            return out

        step = (BOX * np.tile(width, len(free))).reshape(-1, nu)
        step[fixed] = 0.0
        zl = np.maximum(np.tile(lo, len(free)), z - step.ravel())
        zh = np.minimum(np.tile(hi, len(free)), z + step.ravel())
        n_leaves = sum(len(ts) for ts in groups.values())
        new = None
        # The nudged starts only while nothing has improved: once a round has moved the candidate,
        # its gradient no longer vanishes where it stands, and a round that cannot improve ends it.
        starts = _starts(z, zl, zh, step.ravel()) if best is cand else [z]
        for first in starts:
            try:
                z_try, least, nit = raise_least(constraints, n_leaves, first, zl, zh, iterations=NLP_ITERATIONS)
            except _OutOfBudget:
                break
            iterations += nit
            tried = evaluate_plan(problem, expand(z_try), x0)
            # SLSQP may end a hair outside a state bound it was held to: such a rollout is no trace
            # of the system, and no better than the one in hand.
            if tried.robustness > best.robustness and not outside_state_bounds(sysm, tried.states).any():
                new = tried
                break
        if new is None:
            break
        best, z = new, z_try
        if pl.good(best) or abs(least) <= HELD_AT_ZERO:
            break  # a plan; or these choices rose to 0 and no further (held there by the formula)
    return (best, iterations) if best is not cand else None


def _starts(z: np.ndarray, zl: np.ndarray, zh: np.ndarray, step: np.ndarray) -> list[np.ndarray]:
    """Where each round's ascent starts: at the candidate, then a little inside its box.

    At the candidate itself the gradient may vanish exactly (a unicycle at speed 0, the
    input on its bound, cannot turn towards a region to first order), and SLSQP stops where
    it starts. An input on a bound of its box is moved a hundredth of its box inward, the
    others a hundredth of it in a fixed pseudo-random direction (seeded: every run the same).
    """
    nudge = INSIDE * step
    inward = np.where(z <= zl, z + nudge, np.where(z >= zh, z - nudge, z))
    wiggle = np.random.default_rng(0).uniform(-1.0, 1.0, z.shape) * nudge
    return [z, np.clip(inward, zl, zh), np.clip(inward + wiggle, zl, zh)]
