"""Rolling input sequences out on a :class:`core.System`, vectorised over many sequences.

Semantics (see :class:`core.System`):

* ``time == 'discrete'``: ``x[t+1] = update(x[t], u[t])``; ``step`` and ``method``
  are ignored.
* ``time == 'continuous'``: ``dx/dt = update(x, u)`` with ``u`` held constant over
  each sampling period ``h = system.step``, discretised by ``system.method``:
  ``'euler'`` (``x + h f``), ``'rk4'`` (classic four stages, one RK4 step per
  period) or ``'zoh'`` (exact zero-order hold; affine dynamics only).

Arrays are float64 with the state (or input) components on the last axis and
any number of leading batch axes.  The recursion is sequential, so
:func:`simulate` loops over time only; each step is numpy over the whole batch.

Numerical overflow does not raise and does not emit numpy warnings: trajectories
that blow up simply contain ``inf``/``nan`` from then on.  Callers decide what
that means -- ``np.isfinite(traces).all()``, or :func:`state_bound_violations`,
which reports non-finite states.

A system that names a Python simulator (``system car from "m:f"``) is run by
that simulator (``semantics.blackbox``), equations or not; it must have been
bound (``api.load(..., allow_python=True)``).  Its results are checked:
:func:`simulate` raises a :class:`~hypercheck.errors.SimulatorError` for the
first trace the simulator got wrong (nan, inf, an exception, a wrong shape),
while :func:`simulate_each` keeps going and marks such traces invalid, which is
what a search over many candidate inputs wants.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..core import BINARY_OPS, UNARY_OPS, Binary, Const, Expr, System, Unary, Var
from ..core import expr as _expr
from ..errors import SimulatorError
from . import blackbox
from .traces import (TOLERANCE, Trace, input_problems, outside_state_bounds, range_within_state_bounds,
                     value_range)

__all__ = [
    "DynamicsError",
    "affine_model",
    "is_linear",
    "discrete_affine_model",
    "step",
    "simulate",
    "simulate_each",
    "Rollouts",
    "check_inputs",
    "state_bound_violations",
    "rollout",
]

METHODS = ("euler", "rk4", "zoh")


class DynamicsError(ValueError):
    """The system cannot be simulated as asked (bad dynamics, configuration or array shapes)."""


# ---------------------------------------------------------------------------
# Per-system precomputation


@dataclass(frozen=True, slots=True)
class _Model:
    nx: int
    nu: int
    update: tuple[Expr, ...]
    time: str
    h: float | None
    method: str | None
    affine: tuple[np.ndarray, np.ndarray, np.ndarray] | None
    # Raised lazily by the stepping functions, so that affine_model/is_linear
    # still answer for a system whose time discretisation is misconfigured.
    time_error: str | None
    discrete: tuple[np.ndarray, np.ndarray, np.ndarray] | None


def _check_expr(e: Expr, nx: int, nu: int, where: str) -> None:
    match e:
        case Const():
            return
        case Var(kind, index, trace):
            if trace is not None:
                raise DynamicsError(f"{where}: dynamics may not refer to a trace variable ({e!r})")
            n = nx if kind == "x" else nu if kind == "u" else None
            if n is None:
                raise DynamicsError(f"{where}: unknown variable kind {kind!r}")
            if not (isinstance(index, int) and 0 <= index < n):
                raise DynamicsError(f"{where}: {kind}[{index}] out of range (system has {n})")
            return
        case Unary(op, a):
            if op not in UNARY_OPS:
                raise DynamicsError(f"{where}: unknown unary operator {op!r}")
            _check_expr(a, nx, nu, where)
            return
        case Binary(op, a, b):
            if op not in BINARY_OPS:
                raise DynamicsError(f"{where}: unknown binary operator {op!r}")
            _check_expr(a, nx, nu, where)
            _check_expr(b, nx, nu, where)
            return
    raise DynamicsError(f"{where}: not a core expression: {e!r}")


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def _affine(update: tuple[Expr, ...], nx: int, nu: int):
    A = np.zeros((nx, nx))
    B = np.zeros((nx, nu))
    c = np.zeros(nx)
    for i, e in enumerate(update):
        lf = _expr.linear_form(e)
        if lf is None:
            return None
        coefs, const = lf
        for v, k in coefs.items():
            (A if v.kind == "x" else B)[i, v.index] += k
        c[i] = const
    return _readonly(A), _readonly(B), _readonly(c)


def _augmented(A: np.ndarray, B: np.ndarray, c: np.ndarray) -> np.ndarray:
    """``[[A, B, c], [0, 0, 0]]``: the affine field as a linear one on ``z = (x, u, 1)``."""
    nx, nu = B.shape
    M = np.zeros((nx + nu + 1, nx + nu + 1))
    M[:nx, :nx] = A
    M[:nx, nx : nx + nu] = B
    M[:nx, -1] = c
    return M


def _discrete_from(model_affine, time: str, h: float | None, method: str | None):
    if model_affine is None:
        return None
    A, B, c = model_affine
    if time == "discrete":
        return model_affine
    nx, nu = B.shape
    assert h is not None  # continuous time: _model checked the step before discretising
    M = _augmented(A, B, c)
    Z = np.eye(nx + nu + 1)
    with np.errstate(all="ignore"):
        if method == "zoh":
            import scipy.linalg  # only the exact zero-order hold needs it; most runs never pay its import

            if not np.isfinite(M).all():
                raise DynamicsError("zoh: the affine dynamics have non-finite coefficients")
            P = scipy.linalg.expm(M * h)
        elif method == "euler":
            P = Z + h * (M @ Z)
        else:
            # The RK4 stage formulas applied to the identity on z = (x, u, 1): u and
            # the constant have zero derivative, so this is exactly the map that
            # step() computes stage by stage.
            k1 = M @ Z
            k2 = M @ (Z + (h / 2) * k1)
            k3 = M @ (Z + (h / 2) * k2)
            k4 = M @ (Z + h * k3)
            P = Z + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
    return (
        _readonly(np.ascontiguousarray(P[:nx, :nx])),
        _readonly(np.ascontiguousarray(P[:nx, nx : nx + nu])),
        _readonly(np.ascontiguousarray(P[:nx, -1])),
    )


def _compile(system: System) -> _Model:
    nx, nu = len(system.states), len(system.inputs)
    if system.is_black_box:
        raise DynamicsError(f"system {system.name!r} is a black box (simulated by {system.simulator!r}):"
                            " it has no equations")
    update = tuple(system.update)
    if len(update) != nx:
        raise DynamicsError(
            f"system {system.name!r}: {len(update)} update expressions for {nx} states"
        )
    for i, e in enumerate(update):
        _check_expr(e, nx, nu, f"system {system.name!r}, update of {system.states[i].name!r}")
    affine = _affine(update, nx, nu)

    time_error = None
    h = method = None
    if system.time == "continuous":
        h, method = system.step, system.method
        try:
            h_ok = h is not None and not isinstance(h, bool) and math.isfinite(h) and h > 0
        except TypeError:
            h_ok = False
        if not h_ok:
            time_error = f"continuous-time system {system.name!r} needs a positive finite sampling step, got {h!r}"
        elif method not in METHODS:
            time_error = (
                f"continuous-time system {system.name!r} needs a discretisation method "
                f"(one of {', '.join(METHODS)}), got {method!r}"
            )
        elif method == "zoh" and affine is None:
            time_error = f"system {system.name!r}: method 'zoh' requires affine dynamics"
        else:
            assert h is not None  # h_ok
            h = float(h)
    elif system.time != "discrete":
        time_error = f"system {system.name!r}: unknown time domain {system.time!r}"

    discrete = None
    if not time_error:
        try:
            discrete = _discrete_from(affine, system.time, h, method)
        except DynamicsError as exc:
            time_error = f"system {system.name!r}: {exc}"
    return _Model(nx, nu, update, system.time, h, method, affine, time_error, discrete)


_CACHE_SIZE = 64
# Keyed by identity first: hashing a System walks every expression tree, which
# is wasted work when the same object is stepped repeatedly.  Holding the system
# in the entry keeps its id from being reused while cached.
_by_id: "OrderedDict[int, tuple[System, _Model]]" = OrderedDict()
_by_value: "OrderedDict[System, _Model]" = OrderedDict()


def _model(system: System) -> _Model:
    hit = _by_id.get(id(system))
    if hit is not None and hit[0] is system:
        return hit[1]
    try:
        m = _by_value.get(system)
        hashable = True
    except TypeError:  # a hand-built System holding lists: still usable, just not cached
        m, hashable = None, False
    if m is None:
        m = _compile(system)
        if hashable:
            _by_value[system] = m
            if len(_by_value) > _CACHE_SIZE:
                _by_value.popitem(last=False)
    _by_id[id(system)] = (system, m)
    if len(_by_id) > _CACHE_SIZE:
        _by_id.popitem(last=False)
    return m


def _ready(system: System) -> _Model:
    m = _model(system)
    if m.time_error:
        raise DynamicsError(m.time_error)
    return m


# ---------------------------------------------------------------------------
# Public model queries


def affine_model(system: System) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``(A, B, c)`` with ``update(x, u) == A x + B u + c``, or None if some update is not affine.

    This is the right-hand side as written: the one-step map for discrete time,
    the vector field for continuous time (see :func:`discrete_affine_model`).
    Fresh arrays, shapes ``(nx, nx)``, ``(nx, nu)``, ``(nx,)``.
    """
    a = _model(system).affine
    return None if a is None else tuple(m.copy() for m in a)


def is_linear(system: System) -> bool:
    """True iff every update expression is affine in (x, u) -- a constant offset is allowed."""
    return _model(system).affine is not None


def discrete_affine_model(system: System) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``(A_d, B_d, c_d)`` with ``step(x, u) == A_d x + B_d u + c_d`` exactly, or None.

    Discrete affine dynamics give their own matrices; continuous affine dynamics
    give the exact map of the chosen method (``zoh`` via the matrix exponential,
    ``euler`` and ``rk4`` via their stage formulas applied to matrices).  None
    when the dynamics are not affine.  Raises :class:`DynamicsError` for a
    system that cannot be stepped at all (e.g. ``zoh`` on non-affine dynamics).
    """
    d = _ready(system).discrete
    return None if d is None else tuple(m.copy() for m in d)


# ---------------------------------------------------------------------------
# Stepping


def _as_float(a, what: str, n: int, min_ndim: int) -> np.ndarray:
    try:
        arr = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DynamicsError(f"{what}: not a numeric array ({exc})") from None
    if arr.ndim < min_ndim:
        raise DynamicsError(f"{what}: expected at least {min_ndim} dimension(s), got shape {arr.shape}")
    if arr.shape[-1] != n:
        raise DynamicsError(f"{what}: last axis must have length {n}, got shape {arr.shape}")
    return arr


def _batch_shape(*shapes: tuple[int, ...]) -> tuple[int, ...]:
    try:
        return np.broadcast_shapes(*shapes)
    except ValueError:
        raise DynamicsError(f"batch shapes {' and '.join(map(str, shapes))} do not broadcast") from None


def _field(m: _Model) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """The update right-hand side evaluated over a batch: ``f(x, u) -> (..., nx)``."""

    def f(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        def lookup(v: Var):
            return x[..., v.index] if v.kind == "x" else u[..., v.index]

        out = np.empty(_batch_shape(x.shape[:-1], u.shape[:-1]) + (m.nx,))
        for i, e in enumerate(m.update):
            out[..., i] = _expr.evaluate(e, lookup)
        return out

    return f


def _stepper(m: _Model) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    if m.time == "continuous" and m.method == "zoh":
        assert m.discrete is not None  # zoh is affine: _model discretised it (else _ready raised its time_error)
        Ad, Bd, cd = m.discrete
        return lambda x, u: x @ Ad.T + u @ Bd.T + cd
    f = _field(m)
    if m.time == "discrete":
        return f
    h = m.h
    assert h is not None  # continuous time: _ready raised the time_error of a missing step
    if m.method == "euler":
        return lambda x, u: x + h * f(x, u)

    def rk4(x, u):
        k1 = f(x, u)
        k2 = f(x + (h / 2) * k1, u)
        k3 = f(x + (h / 2) * k2, u)
        k4 = f(x + h * k3, u)
        return x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)

    return rk4


def step(system: System, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The next state ``(..., nx)`` from states ``x (..., nx)`` and inputs ``u (..., nu)`` (batch axes broadcast).

    May contain inf/nan where the dynamics overflow; no numpy warning is emitted.
    """
    if system.simulator is not None:
        x = _as_float(x, "state", len(system.states), 1)
        u = _as_float(u, "input", len(system.inputs), 1)
        return simulate(system, x, u[..., None, :])[..., 1, :]
    m = _ready(system)
    x = _as_float(x, "state", m.nx, 1)
    u = _as_float(u, "input", m.nu, 1)
    shape = _batch_shape(x.shape[:-1], u.shape[:-1]) + (m.nx,)
    with np.errstate(all="ignore"):
        out = _stepper(m)(x, u)
    return out if out.shape == shape else np.broadcast_to(out, shape).copy()


def simulate(system: System, x0: np.ndarray, inputs: np.ndarray, *, labels=None) -> np.ndarray:
    """The traces ``(batch, N+1, nx)`` from initial states and input sequences; ``(N+1, nx)`` when neither is batched.

    ``x0`` is ``(nx,)`` or ``(batch, nx)``; ``inputs`` is ``(N, nu)`` or
    ``(batch, N, nu)``.  More generally ``x0 (..., nx)`` and ``inputs (..., N, nu)``
    with broadcasting batch axes give ``(..., N+1, nx)``.  ``traces[..., 0, :]``
    is ``x0`` and ``traces[..., t+1, :] = step(traces[..., t, :], inputs[..., t, :])``.

    Trajectories that overflow contain inf/nan from then on (no exception, no
    numpy warning): check ``np.isfinite`` or use :func:`state_bound_violations`.

    A system with a Python simulator is run by it, and a trace it gets wrong
    (an exception, a result that is not an ``(n, N+1, nx)`` real array, nan or
    inf, a wrong start) raises a :class:`SimulatorError` naming the simulator
    and the trace (by its label in ``labels``, one per trace of a single batch
    axis, else its index); so does a simulator that was not bound.
    """
    if system.simulator is not None:
        run = _run_black_box(system, x0, inputs, labels)
        if run.problems:
            more = len(run.problems) - 1
            raise SimulatorError(run.problems[0] + (f" (and {more} more trace(s))" if more else ""),
                                 system.simulator_span)
        return run.traces
    m = _ready(system)
    x0 = _as_float(x0, "x0", m.nx, 1)
    inputs = _as_float(inputs, "inputs", m.nu, 2)
    n = inputs.shape[-2]
    batch = _batch_shape(x0.shape[:-1], inputs.shape[:-2])
    traces = np.empty(batch + (n + 1, m.nx))
    traces[..., 0, :] = x0
    with np.errstate(all="ignore"):
        if m.time == "continuous" and m.method == "zoh":
            # The input part of the exact affine map does not depend on x, so it
            # is done for all times in one product; only A_d x stays in the loop.
            assert m.discrete is not None  # zoh is affine: _model discretised it (else _ready raised its time_error)
            Ad, Bd, cd = m.discrete
            drive = inputs @ Bd.T + cd
            AdT = Ad.T
            for t in range(n):
                traces[..., t + 1, :] = traces[..., t, :] @ AdT + drive[..., t, :]
        else:
            advance = _stepper(m)
            for t in range(n):
                traces[..., t + 1, :] = advance(traces[..., t, :], inputs[..., t, :])
    return traces


@dataclass(frozen=True, slots=True)
class Rollouts:
    """Simulated traces with, per trace, whether it is one: what a search over many candidates reads.

    ``traces (..., N+1, nx)`` is nan throughout for an invalid trace; ``valid (...)``
    says which are valid; ``problems`` has one message per invalid trace, in order.
    """

    traces: np.ndarray
    valid: np.ndarray
    problems: tuple[str, ...]


def simulate_each(system: System, x0: np.ndarray, inputs: np.ndarray, *, labels=None) -> Rollouts:
    """The traces of :func:`simulate`, with the invalid ones marked (nan) instead of raising.

    A trace is invalid when a Python simulator got it wrong (see ``semantics.blackbox``),
    or when it is not finite (equations that overflow).  A black-box system that
    was not bound still raises its :class:`SimulatorError`: that is no trace's fault.
    """
    if system.simulator is not None:
        return _run_black_box(system, x0, inputs, labels)
    traces = simulate(system, x0, inputs)
    valid = np.isfinite(traces).all(axis=(-2, -1))
    problems = []
    for idx in np.argwhere(~valid):
        t, k = (int(i) for i in np.argwhere(~np.isfinite(traces[tuple(idx)]))[0])
        name = _trace_name(tuple(int(i) for i in idx), labels)
        problems.append(f"trace {name}: state {system.states[k].name!r} is {traces[tuple(idx)][t, k]} at t={t}"
                        " (the dynamics overflow)")
    traces[~valid] = np.nan
    return Rollouts(traces, valid, tuple(problems))


def _trace_name(idx: tuple[int, ...], labels) -> str:
    if labels is not None and len(idx) == 1:
        return str(labels[idx[0]])
    return str(idx[0] if len(idx) == 1 else idx)


def _run_black_box(system: System, x0, inputs, labels) -> Rollouts:
    nx, nu = len(system.states), len(system.inputs)
    x0 = _as_float(x0, "x0", nx, 1)
    inputs = _as_float(inputs, "inputs", nu, 2)
    n = inputs.shape[-2]
    batch = _batch_shape(x0.shape[:-1], inputs.shape[:-2])
    flat_x0 = np.broadcast_to(x0, batch + (nx,)).reshape(-1, nx)
    flat_u = np.broadcast_to(inputs, batch + (n, nu)).reshape(-1, n, nu)
    names = labels if labels is not None and len(batch) == 1 else (
        None if len(batch) <= 1 else [str(i) for i in np.ndindex(batch)])
    traces, failed = blackbox.run(system, flat_x0, flat_u, names)
    valid = np.ones(len(flat_u), dtype=bool)
    valid[list(failed)] = False
    return Rollouts(traces.reshape(batch + (n + 1, nx)), valid.reshape(batch), tuple(failed.values()))


def rollout(system: System, x0: np.ndarray, inputs: np.ndarray) -> tuple[Trace, ...]:
    """One :class:`Trace` per row of ``x0 (k, nx)`` and ``inputs (k, N, nu)``, simulated on the true dynamics."""
    x0 = np.asarray(x0, dtype=np.float64)
    inputs = np.asarray(inputs, dtype=np.float64)
    states = simulate(system, x0, inputs)
    return tuple(Trace(inputs[i], x0[i], states[i]) for i in range(len(states)))


# ---------------------------------------------------------------------------
# Validity checks


def _where(idx: tuple[int, ...], labels=None) -> str:
    """``'trace b, t=k'`` for an index ``(*batch, t)``; the trace part is dropped when unbatched.

    With ``labels`` (one per trace of a single batch axis) the trace is named by its label.
    """
    *lead, t = (int(i) for i in idx)
    if not lead:
        return f"t={t}"
    if labels is not None and len(lead) == 1:
        return f"trace {labels[lead[0]]}, t={t}"
    b = lead[0] if len(lead) == 1 else tuple(lead)
    return f"trace {b}, t={t}"


def _fmt(v: float) -> str:
    return f"{float(v):.6g}"


def check_inputs(system: System, inputs: np.ndarray, *, atol: float = TOLERANCE, examples: int = 3,
                 labels=None) -> list[str]:
    """Human-readable problems with ``inputs (..., N, nu)`` against the input declarations; empty if none.

    One line per input and kind of problem (those of :func:`traces.input_problems`),
    with a count and the first ``examples`` offending entries.
    """
    nu = len(system.inputs)
    u = _as_float(inputs, "inputs", nu, 2)
    problems: list[str] = []
    for j, kind, mask in input_problems(system, u, atol):
        idx = np.argwhere(mask)
        if len(idx) == 0:
            continue
        decl = system.inputs[j]
        what = {"outside": f"outside [{_fmt(decl.lo)}, {_fmt(decl.hi)}]",
                "not in the set": "not in {" + ", ".join(_fmt(v) for v in decl.values) + "}"}.get(kind, kind)
        vals = u[..., j]
        shown = ", ".join(f"{_fmt(vals[tuple(i)])} at {_where(tuple(i), labels)}" for i in idx[:examples])
        more = ", ..." if len(idx) > examples else ""
        problems.append(f"input {decl.name!r}: {len(idx)} value(s) {what}: {shown}{more}")
    return problems


def state_bound_violations(
    system: System, traces: np.ndarray, *, atol: float = TOLERANCE, limit: int = 10, labels=None
) -> list[str]:
    """Messages for the first ``limit`` state entries of ``traces (..., N+1, nx)`` outside their bounds; empty if none.

    Ordered by trace, then time, then state; a final line counts the rest.
    Non-finite entries (nan, +-inf from an overflowing simulation) always count
    as violations, even against infinite bounds (:func:`traces.outside_state_bounds`).
    """
    nx = len(system.states)
    x = _as_float(traces, "traces", nx, 2)
    if x.size and range_within_state_bounds(system, *value_range(x), atol):
        return []  # the common case, without building (and scanning) a mask of every entry
    idx = np.argwhere(outside_state_bounds(system, x, atol))
    out = []
    for i in idx[:limit]:
        *pos, k = (int(j) for j in i)
        decl = system.states[k]
        v = x[tuple(i)]
        why = "not finite" if not np.isfinite(v) else f"outside [{_fmt(decl.lo)}, {_fmt(decl.hi)}]"
        out.append(f"{_where(tuple(pos), labels)}: state {decl.name!r} = {_fmt(v)} {why}")
    if len(idx) > limit:
        out.append(f"... and {len(idx) - limit} more state bound violation(s)")
    return out
