"""A room heated by a bang-bang thermostat with hysteresis: a switching controller inside the model.

State (T, h): room temperature in degrees C and the heater's mode (0 off, 1 on), one sample a minute.
Inputs: the outside temperature To in [-10, 15] and internal heat gains q in [0, 0.5] (people, sun).

    T+ = T + A (To - T) + B h + q
    h+ = 1 if T < LOW, 0 if T > HIGH, else h      (the controller sees the sampled temperature)

The controller switches on below 19 and off above 21; a cold snap or a warm spell overshoots those
thresholds by up to one sample's change.
"""

from __future__ import annotations

import numpy as np

from . import count

A = 0.05
B = 1.6
LOW = 19.0
HIGH = 21.0


def simulate(x0: np.ndarray, u: np.ndarray) -> np.ndarray:
    """State trajectories (n, N + 1, 2) of (T, h) from x0 (n, 2) under inputs u (n, N, 2) = (To, q)."""
    x0 = np.asarray(x0, dtype=float)
    u = np.asarray(u, dtype=float)
    n, steps = u.shape[0], u.shape[1]
    count(n)
    out = np.empty((n, steps + 1, 2))
    temp, h = x0[:, 0].copy(), x0[:, 1].copy()
    out[:, 0, 0], out[:, 0, 1] = temp, h
    for t in range(steps):
        to, q = u[:, t, 0], u[:, t, 1]
        new_temp = temp + A * (to - temp) + B * h + q
        h = np.where(temp < LOW, 1.0, np.where(temp > HIGH, 0.0, h))
        temp = new_temp
        out[:, t + 1, 0], out[:, t + 1, 1] = temp, h
    return out
