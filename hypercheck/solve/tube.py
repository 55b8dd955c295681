"""Shared drift: robust plans with companions over dynamics whose disturbances move the run affinely.

A robust plan of an exists-prefixed formula (``exists a. exists b. ...``) must work whatever
disturbance nature gives the plan, with companions chosen after it (docs/language.md, section 9).
When the companions are traces of the same system, one choice always exists: a companion may
take the plan's own disturbance sequence. This module proves plans by that choice.

**The drift model** (:func:`drift_of`). The states a disturbance reaches (directly, or through
another such state) are *drifting*. When every drifting state's update is affine in the drifting
states and the disturbances with constant coefficients (``next px = px + dt*v*cos(th) + wx``:
``th`` does not drift, so ``cos(th)`` is a known function of the run's own inputs), the
deviation of a run from its nominal run (the same controls and start, nominal disturbances) is
exactly ``dev_t = sum_(j < t) A^(t-1-j) E (w_j - nominal)``, whatever the controls: the same
linear function of the disturbance for every trace of the system. For affine dynamics ``A`` and
``E`` are the model's own.

**The tightened body** (:func:`tighten`). Companions that take the plan's disturbance drift
exactly as the plan does, so a row ``sum_q c_q . x_q + c`` over the plan and its companions
moves by ``(sum_q c_q) . dev_t``: at most ``sum_(j < t) |(sum_q c_q) A^j E| r`` by step ``t``
(``r`` each disturbance's largest deviation). A row of the distance between the plan and a
companion (``a.pos == b.pos``) does not move at all. In negation normal form every atom row
must be ``>= 0`` (or ``> 0``) where it is needed, and truth is monotone in the rows; so when the
nominal runs satisfy the body with every row lowered by its move, every disturbed run (with its
companions drifting alike) satisfies the body itself. Each occurrence of a row is lowered by its
move at the last step the formula reads it at (a row's moves only grow with time).

That is a proof of ``exists a. forall w. exists b.`` for the plan found (the companions' own
disturbances held at their nominal values in the nominal runs, so that taking the plan's is
allowed). It is a restriction: a plan may need companions that react otherwise, and then this
finds none, and the general loop runs.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .. import core as C
from ..core.expr import Binary, Const, Piecewise, Var, derivative, evaluate_const, piecewise_form, variables
from ..semantics.monitor import satisfaction
from ..semantics.simulate import discrete_affine_model, simulate
from ..semantics.traces import Trace, outside_state_bounds

MOVE_SLACK = 1e-9  # relative reserve on each move, for the rounding of its sums


@dataclass(frozen=True)
class Drift:
    """``dev_(t+1) = A dev_t + E (w_t - nominal)``, exactly, for every trace of the system; ``spread``: each
    disturbance's largest deviation from its nominal value; ``reach[j] = A^j E`` for ``j < horizon``."""

    A: np.ndarray
    E: np.ndarray
    spread: np.ndarray
    reach: np.ndarray  # (horizon, nx, nd)

    def move(self, coefs: np.ndarray, t: int) -> float:
        """The largest change of ``coefs . x_s`` at any step ``s <= t``: ``sum_(j < t) sum_k |coefs A^j E_k| r_k``
        (the terms are non-negative, so the sum over ``j < s`` only grows with ``s``)."""
        t = min(t, len(self.reach))
        m = float(np.abs(np.einsum("n,jnd->jd", coefs, self.reach[:t])).sum(axis=0) @ self.spread)
        return m + MOVE_SLACK * (1.0 + m) if m > 0 else 0.0

    @cached_property
    def drifting(self) -> frozenset[int]:
        """The states a disturbance reaches (the others run exactly as in the nominal run)."""
        return frozenset(int(i) for i in np.nonzero(np.abs(self.reach).sum(axis=(0, 2)) > 0)[0])


def drift_of(system: C.System, nature: tuple[int, ...], nominal: np.ndarray, horizon: int) -> Drift | None:
    """The drift model of ``system`` under the disturbance columns ``nature`` (None: its deviation is not affine)."""
    if not nature or system.is_black_box:
        return None
    lo = np.array([system.inputs[k].lo for k in nature])
    hi = np.array([system.inputs[k].hi for k in nature])
    spread = np.maximum(hi - nominal, nominal - lo)
    if not np.isfinite(spread).all():
        return None
    model = discrete_affine_model(system)
    if model is not None:
        A, B, _ = model
        E = B[:, list(nature)]
    elif system.time == "discrete":
        found = _affine_part(system, nature)
        if found is None:
            return None
        A, E = found
    else:  # continuous and nonlinear: the integration scheme mixes the states
        return None
    reach = np.empty((horizon,) + E.shape)
    P = E.copy()
    for j in range(horizon):
        reach[j] = P
        P = A @ P
    return Drift(A, E, spread, reach)


def _affine_part(system: C.System, nature: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray] | None:
    """``(A, E)`` of the drifting states' updates, when they are affine with constant coefficients in the
    drifting states and the disturbances (the other states' updates use neither); else None."""
    n = len(system.states)
    w_vars = [Var("u", k) for k in nature]
    drifting: set[int] = set()
    while True:
        more = {i for i, f in enumerate(system.update)
                if i not in drifting and any(v in w_vars or (v.kind == "x" and v.index in drifting)
                                             for v in variables(f))}
        if not more:
            break
        drifting |= more
    A = np.zeros((n, n))
    E = np.zeros((n, len(nature)))
    for i in drifting:
        f = system.update[i]
        for j in drifting:
            c = _constant(derivative(f, Var("x", j)))
            if c is None:
                return None
            A[i, j] = c
        for k, w in enumerate(w_vars):
            c = _constant(derivative(f, w))
            if c is None:
                return None
            E[i, k] = c
    return A, E


def _constant(e: C.Expr) -> float | None:
    """The value of ``e`` when it uses no variable and is finite, else None."""
    if variables(e):
        return None
    v = evaluate_const(e)
    return v if np.isfinite(v) else None


def _row_move(pw: Piecewise, drift: Drift, sharing: frozenset[int], nx: int, t: int) -> float:
    """How far ``pw``'s value can move by step ``t`` when the traces ``sharing`` drift alike (``abs`` terms by
    the triangle rule)."""
    coefs = np.zeros(nx)
    touched = False  # a drifting state of some trace is read (its drift may cancel in the sum)
    for v, c in pw.coefs.items():
        if v.kind == "x" and v.trace in sharing:
            coefs[v.index] += c
            touched = touched or (c != 0 and v.index in drift.drifting)
    m = drift.move(coefs, t) if coefs.any() else 0.0
    if touched and m == 0 and t > 0:
        m = MOVE_SLACK  # the same drift on two runs, each rounded in its own simulation
    return m + sum(abs(c) * _row_move(arg, drift, sharing, nx, t) for c, arg in pw.abs_terms)


EXPAND = 64  # an F or G over a non-temporal formula is written out step by step below this many steps


def _flat(f: C.Formula) -> bool:
    """Whether ``f`` has no temporal operator."""
    match f:
        case C.Eventually() | C.Always() | C.Until():
            return False
        case C.Not(arg):
            return _flat(arg)
        case C.And(args) | C.Or(args):
            return all(_flat(g) for g in args)
    return True


def tighten(body: C.Formula, drift: Drift, sharing: frozenset[int], nx: int) -> C.Formula | None:
    """``body`` with every atom row moved against it by its move (None: a row is not piecewise affine, so
    its move is not known). See the module's docstring for why it is sound.

    An atom read positively has its rows lowered, one under a negation raised (its negation's rows,
    ``-e > 0``, are then lowered): the same as lowering every row of the negation normal form, with
    the body's shape kept (the planner's strategies read implications and equalities off it). Each
    occurrence is moved by the move at the last step it can be read at: the body is read at step
    0, and ``F[a, b]``, ``G[a, b]`` and ``U[a, b]`` read their operands up to ``b`` steps later. An
    ``F`` or ``G`` over a formula without temporal operators (``F[0, 10] (a.pos in G)``) is written
    out one step at a time (a disjunction or conjunction of ``F[k, k]``), so each step's read is
    moved by that step's move, when no temporal operator encloses it; a window of :data:`EXPAND`
    steps or more, one over a temporal formula or inside one (shapes the planner's strategies
    read: an implication's premise and its companion's branch), is moved by its last step's.
    """
    bad: list[C.Expr] = []
    memo: dict[tuple[int, int, bool, bool], C.Formula] = {}

    def atom(a: C.Atom, last: int, positive: bool) -> C.Formula:
        rows = []
        for r in a.rows:
            pw = piecewise_form(r)
            if pw is None:
                bad.append(r)
                return a
            m = _row_move(pw, drift, sharing, nx, last)
            rows.append(r if m == 0 else Binary("-", r, Const(m)) if positive else Binary("+", r, Const(m)))
        return dataclasses.replace(a, rows=tuple(rows))

    def walk(f: C.Formula, last: int, positive: bool, outer: bool) -> C.Formula:
        key = (id(f), last, positive, outer)
        if key not in memo:
            match f:
                case C.Atom():
                    memo[key] = atom(f, last, positive)
                case C.BoolConst():
                    memo[key] = f
                case C.Not(arg):
                    memo[key] = C.Not(walk(arg, last, not positive, outer))
                case C.And(args) | C.Or(args):
                    memo[key] = dataclasses.replace(f, args=tuple(walk(g, last, positive, outer) for g in args))
                case C.Eventually(lo, hi, arg) | C.Always(lo, hi, arg) if outer and hi - lo < EXPAND and _flat(arg):
                    # One step at a time: each read of the operand moved by its own step's move.
                    parts = tuple(type(f)(k, k, walk(arg, last + k, positive, False)) for k in range(lo, hi + 1))
                    memo[key] = parts[0] if len(parts) == 1 else (C.Or(parts) if isinstance(f, C.Eventually)
                                                                  else C.And(parts))
                case C.Eventually(lo, hi, arg) | C.Always(lo, hi, arg):
                    memo[key] = dataclasses.replace(f, arg=walk(arg, last + hi, positive, False))
                case C.Until(lo, hi, left, right):
                    memo[key] = C.Until(lo, hi, walk(left, last + hi, positive, False),
                                        walk(right, last + hi, positive, False))
                case _:
                    raise TypeError(f"not a core formula: {f!r}")
        return memo[key]

    out = walk(body, 0, True, True)
    return None if bad else out


def _drifted(spec: C.Spec, traces: dict[int, Trace], positions, nature: tuple[int, ...], nominal: np.ndarray,
             W: np.ndarray) -> dict[int, np.ndarray]:
    """The runs ``(M, N+1, nx)`` of each trace of ``positions`` with its disturbance moved by ``W - nominal``."""
    out = {}
    for q in positions:
        t = traces[q]
        u = np.repeat(t.inputs[None], len(W), axis=0)
        u[:, :, list(nature)] = t.inputs[None, :, list(nature)] + (W - nominal)
        out[q] = simulate(spec.system, t.states[0], u)
    return out


def box_draws(system: C.System, nature: tuple[int, ...], draws: int, horizon: int,
              rng: np.random.Generator) -> np.ndarray:
    """``draws`` disturbance sequences within the bounds: half of them corners (every value at a bound), half uniform."""
    lo = np.array([system.inputs[k].lo for k in nature])
    hi = np.array([system.inputs[k].hi for k in nature])
    corners = rng.integers(0, 2, size=(draws // 2, horizon, len(nature))).astype(bool)
    return np.concatenate([np.where(corners, hi, lo),
                           rng.uniform(lo, hi, size=(draws - draws // 2, horizon, len(nature)))])


def spot_check(spec: C.Spec, body: C.Formula, traces: dict[int, Trace], nature: tuple[int, ...],
               nominal: np.ndarray, draws: int, seed: int) -> int:
    """How many of ``draws`` disturbance sequences (corners, then uniform draws) break ``body`` or a state
    bound when every trace of ``traces`` takes the same deviation from its nominal disturbance.

    Not the proof (that is :func:`tighten`'s argument) but the monitor's check of its conclusion on
    concrete runs: the proof's plans must pass it, every time.
    """
    W = box_draws(spec.system, nature, draws, spec.horizon, np.random.default_rng(seed))
    runs = _drifted(spec, traces, range(len(spec.prefix)), nature, nominal, W)
    bad = np.zeros(draws, dtype=bool)
    for x in runs.values():
        bad |= outside_state_bounds(spec.system, x).any(axis=(1, 2))
    bad |= ~satisfaction(body, [runs[q] for q in range(len(spec.prefix))])[:, 0]
    return int(bad.sum())


def drifted_runs(spec: C.Spec, traces: dict[int, Trace], positions, nature: tuple[int, ...],
                 nominal: np.ndarray, W: np.ndarray) -> np.ndarray:
    """For pictures: ``(len(traces), M, N+1, nx)``, the runs of the traces ``positions`` under the
    disturbance sequences ``W`` (drifting alike), NaN for the other traces."""
    order = sorted(traces)
    runs = _drifted(spec, traces, positions, nature, nominal, W)
    nx = len(spec.system.states)
    return np.stack([runs[q] if q in runs else np.full((len(W), spec.horizon + 1, nx), np.nan) for q in order])
