"""The one trace record, and the one answer to "is this a trace of the system?".

A trace of the system starts in the initial set, is driven by inputs in their
declared domains, and stays finite and within the state bounds, all up to one
tolerance, :data:`TOLERANCE`.  Plans, witnesses, counterexamples and recorded
traces are all judged by these functions, so a plan and a counterexample are
never held to different standards.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import tolerances
from ..core import System

# Absolute: a trajectory farther than this outside a bound is not a trace of the system
# (hypercheck/tolerances.py: above the solver's feasibility tolerance).
TOLERANCE = tolerances.TRACE


@dataclass(frozen=True, eq=False)
class Trace:
    """One trace: its inputs ``(N, nu)``, initial state ``(nx,)`` and states ``(N+1, nx)`` on the true dynamics."""

    inputs: np.ndarray
    x0: np.ndarray
    states: np.ndarray

    def same_as(self, other: "Trace") -> bool:
        """Same initial state and input sequence (so the same trace)."""
        return bool(np.allclose(self.inputs, other.inputs, atol=1e-9) and np.allclose(self.x0, other.x0, atol=1e-9))


def stack(traces) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(inputs (k, N, nu), x0 (k, nx), states (k, N+1, nx))`` of a sequence of traces."""
    traces = list(traces)
    return (np.array([t.inputs for t in traces]), np.array([t.x0 for t in traces]),
            np.array([t.states for t in traces]))


def outside_state_bounds(system: System, states: np.ndarray, tol: float = TOLERANCE) -> np.ndarray:
    """Mask of the entries of ``states (..., nx)`` not finite or outside their bounds by more than ``tol``."""
    x = np.asarray(states, dtype=np.float64)
    lo = np.array([s.lo for s in system.states], dtype=np.float64)
    hi = np.array([s.hi for s in system.states], dtype=np.float64)
    with np.errstate(invalid="ignore"):
        return ~np.isfinite(x) | (x < lo - tol) | (x > hi + tol)


def first_bound_violation(system: System, states: np.ndarray, names) -> str | None:
    """Where traces ``states (m, T, nx)`` (named ``names``) first leave a state bound, in words, or None.

    The earliest step over all traces (then the first trace, then the first state): 'trace a,
    state x at step 1: 5.51 > 1'."""
    with np.errstate(invalid="ignore"):
        out = outside_state_bounds(system, states)
    hits = np.argwhere(out)  # (trace, step, state)
    if not len(hits):
        return None
    q, t, k = (int(v) for v in hits[np.lexsort((hits[:, 2], hits[:, 0], hits[:, 1]))[0]])
    st, v = system.states[k], float(states[q, t, k])
    where = ("not finite" if not np.isfinite(v) else f"{v:.6g} < {st.lo:g}" if v < st.lo else f"{v:.6g} > {st.hi:g}")
    return f"trace {names[q]}, state {st.name} at step {t}: {where}"


def value_range(states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The least and greatest value of each state over all entries of ``states (..., nx)``: two ``(nx,)`` arrays.

    nan where a state has a nan entry (min and max propagate it), +-inf where it has an infinite one.
    """
    x = np.asarray(states, dtype=np.float64)
    flat = x.reshape(-1, x.shape[-1])
    if flat.shape[0] == 0:
        empty = np.full(x.shape[-1], np.nan)
        return empty, empty
    # One strided reduction per state: numpy's reduce over axis 0 of a (samples, few states) array
    # runs an inner loop as long as the state count, some 35x slower (4.8 against 0.14 ms at 1e5 x 2).
    columns = [flat[:, k] for k in range(flat.shape[1])]
    return (np.array([c.min() for c in columns], dtype=np.float64),
            np.array([c.max() for c in columns], dtype=np.float64))


def range_within_state_bounds(system: System, least: np.ndarray, greatest: np.ndarray,
                              tol: float = TOLERANCE) -> bool:
    """Whether states whose :func:`value_range` is ``(least, greatest)`` are all finite and within their bounds.

    Exactly ``not outside_state_bounds(system, states, tol).any()`` for a non-empty ``states``: every
    entry lies in [least, greatest], the comparisons are the same, and a nan or infinite entry
    makes an end non-finite. Two reductions instead of a mask: the fast path of the bound scans.
    """
    lo = np.array([s.lo for s in system.states], dtype=np.float64)
    hi = np.array([s.hi for s in system.states], dtype=np.float64)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(least) & np.isfinite(greatest) & (least >= lo - tol) & (greatest <= hi + tol)
    return bool(ok.all())


def init_violations(system: System, x0: np.ndarray) -> np.ndarray:
    """How far each start ``x0 (..., nx)`` violates each bound and row of the initial set: ``(..., 2 nx + rows)``.

    0 where it holds; inf for a start that is not finite.
    """
    init = system.init
    x0 = np.asarray(x0, dtype=np.float64)
    lo, hi = np.array(init.lo, dtype=np.float64), np.array(init.hi, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        parts = [np.maximum(lo - x0, 0.0), np.maximum(x0 - hi, 0.0)]
        if init.A:
            parts.append(np.maximum(np.einsum("rk,...k->...r", np.array(init.A), x0) - np.array(init.b), 0.0))
    out = np.concatenate(parts, axis=-1)
    return np.where(np.isfinite(x0).all(axis=-1, keepdims=True), out, np.inf)


def outside_initial_set(system: System, x0: np.ndarray, tol: float = TOLERANCE) -> np.ndarray | np.bool_:
    """Mask of the starts ``x0 (..., nx)`` outside the initial set (a bound or a row off by more than ``tol``)."""
    return (init_violations(system, x0) > tol).any(axis=-1)


def snap_inputs(system: System, inputs: np.ndarray) -> np.ndarray:
    """``inputs (..., nu)`` moved into their domains: clipped to the bounds, rounded to an integer or a set value."""
    u = np.array(inputs, dtype=np.float64)
    for k, decl in enumerate(system.inputs):
        if decl.domain == "set":
            vals = np.array(decl.values)
            u[..., k] = vals[np.argmin(np.abs(u[..., k][..., None] - vals), axis=-1)]
        elif decl.domain == "int":
            u[..., k] = np.clip(np.round(u[..., k]), decl.lo, decl.hi)
        else:
            u[..., k] = np.clip(u[..., k], decl.lo, decl.hi)
    return u


def input_problems(system: System, inputs: np.ndarray, tol: float = TOLERANCE):
    """``(input index, what, mask)`` for each kind of problem of ``inputs (..., nu)`` against the declarations.

    Kinds: ``"not finite"``, ``"outside"`` the bounds by more than ``tol``, and among
    finite in-bounds values ``"not integer"`` (domain int) or ``"not in the set"``
    (farther than ``tol`` from every listed value).
    """
    u = np.asarray(inputs, dtype=np.float64)
    out = []
    # inf - inf in the integrality/membership distances is harmless (those
    # entries are already reported as non-finite and masked out).
    with np.errstate(invalid="ignore"):
        for j, decl in enumerate(system.inputs):
            vals = u[..., j]
            finite = np.isfinite(vals)
            out.append((j, "not finite", ~finite))
            inside = finite & (vals >= decl.lo - tol) & (vals <= decl.hi + tol)
            out.append((j, "outside", finite & ~inside))
            if decl.domain == "int":
                out.append((j, "not integer", inside & (np.abs(vals - np.round(vals)) > tol)))
            elif decl.domain == "set":
                allowed = np.asarray(decl.values, dtype=np.float64)
                if allowed.size:
                    off = np.abs(vals[..., None] - allowed).min(axis=-1) > tol
                else:
                    off = np.ones(vals.shape, dtype=bool)
                out.append((j, "not in the set", inside & off))
    return out


def is_trace(system: System, trace: Trace) -> bool:
    """True iff ``trace`` is a trace of the system (up to :data:`TOLERANCE`)."""
    if outside_initial_set(system, trace.x0).any() or outside_state_bounds(system, trace.states).any():
        return False
    return not any(mask.any() for _, _, mask in input_problems(system, trace.inputs))


def are_traces(system: System, traces, unbounded=()) -> bool:
    """True iff every one of ``traces`` is a trace of the system.

    ``unbounded``: indices of traces that need only be runs of it (a start in the initial set,
    inputs in their domains) whatever their states: a robust plan's run under a disturbance
    that may leave the state bounds, which is a counterexample in its own right.
    """
    return all(is_run(system, t) if k in unbounded else is_trace(system, t) for k, t in enumerate(traces))


def is_run(system: System, trace: Trace) -> bool:
    """True iff ``trace`` starts in the initial set and its inputs are in their domains (states unchecked)."""
    if outside_initial_set(system, trace.x0).any():
        return False
    return not any(mask.any() for _, _, mask in input_problems(system, trace.inputs))
