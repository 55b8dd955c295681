"""A damped pendulum driven by a bounded torque: nonlinear dynamics (sin) sampled at 0.05 s.

    th'' = -(g / l) sin(th) - c th' + tau,   tau in [-1, 1]

integrated by four RK4 sub-steps per sample with the torque held over the sample. The torque is
about a tenth of what lifts the pendulum statically, so large swings need the torque pumped at the
pendulum's own period (about 2 s): the falsifier has to find a resonant input.
"""

from __future__ import annotations

import numpy as np

from . import count

G_OVER_L = 9.81
DAMPING = 0.1
DT = 0.05
SUBSTEPS = 4


def _f(th, om, tau):
    return om, -G_OVER_L * np.sin(th) - DAMPING * om + tau


def simulate(x0: np.ndarray, u: np.ndarray) -> np.ndarray:
    """State trajectories (n, N + 1, 2) of (th, om) from x0 (n, 2) under torques u (n, N, 1)."""
    x0 = np.asarray(x0, dtype=float)
    u = np.asarray(u, dtype=float)
    n, steps = u.shape[0], u.shape[1]
    count(n)
    out = np.empty((n, steps + 1, 2))
    th, om = x0[:, 0].copy(), x0[:, 1].copy()
    out[:, 0, 0], out[:, 0, 1] = th, om
    h = DT / SUBSTEPS
    for t in range(steps):
        tau = u[:, t, 0]
        for _ in range(SUBSTEPS):
            k1 = _f(th, om, tau)
            k2 = _f(th + h / 2 * k1[0], om + h / 2 * k1[1], tau)
            k3 = _f(th + h / 2 * k2[0], om + h / 2 * k2[1], tau)
            k4 = _f(th + h * k3[0], om + h * k3[1], tau)
            th = th + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            om = om + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        out[:, t + 1, 0], out[:, t + 1, 1] = th, om
    return out
