"""Python simulators for the black-box tests (a support module: pytest never collects it).

Each takes ``x0 (n, nx)`` and ``u (n, N, nu)`` and returns ``(n, N+1, nx)``, as
``semantics.blackbox`` documents.  The good ones are written independently of
the equations of the shipped specs they stand for (the same arithmetic, in the
same order, so the traces are equal to the bit); the bad ones break the
contract in one way each.
"""

from __future__ import annotations

import numpy as np

CALLS: list[int] = []  # the batch size of every call of `counted`


def double_integrator(x0, u):
    """specs/stlpy/reach_avoid.hstl: px += vx, py += vy, vx += ux, vy += uy (states px, py, vx, vy)."""
    n, N, _ = u.shape
    x = np.empty((n, N + 1, 4))
    x[:, 0] = x0
    for t in range(N):
        px, py, vx, vy = x[:, t].T
        x[:, t + 1] = np.stack([px + vx, py + vy, vx + u[:, t, 0], vy + u[:, t, 1]], axis=1)
    return x


def unicycle(x0, u):
    """specs/unicycle: px += dt v cos(th), py += dt v sin(th), th += dt om, with dt = 0.5."""
    dt = 0.5
    n, N, _ = u.shape
    x = np.empty((n, N + 1, 3))
    x[:, 0] = x0
    for t in range(N):
        px, py, th = x[:, t].T
        v, om = u[:, t].T
        x[:, t + 1] = np.stack([px + dt * v * np.cos(th), py + dt * v * np.sin(th), th + dt * om], axis=1)
    return x


def counted(x0, u):
    CALLS.append(len(x0))
    return double_integrator(x0, u)


def one_at_a_time(x0, u):
    """Correct, but only for one trace per call: a batched call fails, each trace alone succeeds."""
    if len(x0) != 1:
        raise ValueError("this simulator takes one trace per call")
    return double_integrator(x0, u)


# ---------------------------------------------------------------- bad simulators


def raises(x0, u):
    raise RuntimeError("the plant model diverged")


def raises_on_fast_start(x0, u):
    """Raises when any trace starts with vx > 0.5 (so only that trace fails when simulated alone)."""
    if (x0[:, 2] > 0.5).any():
        raise ValueError("initial speed too high")
    return double_integrator(x0, u)


def wrong_shape(x0, u):
    return double_integrator(x0, u)[:, 1:]  # drops the initial state


def returns_list(x0, u):
    return double_integrator(x0, u).tolist()


def complex_dtype(x0, u):
    return double_integrator(x0, u).astype(complex)


def nan_after_full_throttle(x0, u):
    """nan in px from the step after an input ux of 0.5 (its upper bound)."""
    x = double_integrator(x0, u)
    for i, t in zip(*np.nonzero(u[:, :, 0] >= 0.5)):
        x[i, t + 1 :, 0] = np.nan
    return x


def inf_in_vy(x0, u):
    x = double_integrator(x0, u)
    x[-1, 2:, 3] = np.inf
    return x


def wrong_start(x0, u):
    x = double_integrator(x0, u)
    x[:, 0, 1] += 1.0
    return x


def exits(x0, u):
    raise SystemExit(3)


NOT_CALLABLE = 42
