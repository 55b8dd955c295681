"""A simplified automatic transmission after the ARCH-COMP falsification benchmark "AT".

The ARCH-COMP model is Simulink's ``sldemo_autotrans`` (Zhao, Krogh and Chutinan 2003; as a
falsification benchmark: Hoxha, Abbas and Fainekos, "Benchmarks for temporal logic requirements for
automotive systems", ARCH 2014/2015, and the ARCH-COMP FALS reports). It is not available in
Python, so this is a simplified model with the same structure and units, sampled at 0.2 s:

* inputs: throttle in [0, 100] (percent) and brake torque in [0, 325] (lb-ft), as in ARCH-COMP;
* the engine's torque is a function of throttle and engine speed (a smooth stand-in for the demo's
  look-up table); the torque converter is replaced by a slip that adds engine speed at low road
  speed; the gearbox has the demo's ratios 2.393, 1.450, 1.000, 0.677 and final drive 3.23;
* the vehicle is one inertia with the demo's road load 40 + 0.02 v^2 lb-ft plus the brake;
* the shift logic is the demo's Stateflow chart without its debounce: up- and down-shift speed
  thresholds interpolated in throttle (the up-shift table is the demo's; the down-shift table is
  adapted), at most one gear per sample.

State: (speed in mph, engine speed in rpm, gear in 1..4).
"""

from __future__ import annotations

import numpy as np

from . import count

DT = 0.2
RATIOS = np.array([2.393, 1.450, 1.000, 0.677])
FINAL_DRIVE = 3.23
INERTIA = 115.0                                 # lb-ft-s^2 at the wheel (effective, whole vehicle)
MPH_PER_RAD_S = 3600 / 5280                     # wheel radius 1 ft
RPM_PER_RAD_S = 60 / (2 * np.pi)
THROTTLE_POINTS = np.array([0, 25, 35, 50, 90, 100], dtype=float)
UP = np.array([[10, 10, 15, 23, 40, 40],        # 1 -> 2
               [30, 30, 30, 41, 70, 70],        # 2 -> 3
               [50, 50, 50, 60, 100, 100]],     # 3 -> 4
              dtype=float)
DOWN = np.array([[0, 5, 5, 5, 30, 30],          # 2 -> 1
                 [20, 20, 25, 30, 50, 50],      # 3 -> 2
                 [35, 35, 40, 50, 80, 80]],     # 4 -> 3
                dtype=float)


def _engine_torque(throttle, rpm):
    return np.maximum(0.0, throttle / 100 * 300 * (1 - ((rpm - 3500) / 4500) ** 2)) - 15 * rpm / 6000


def _thresholds(table, throttle):
    # (n, 3): each row's thresholds at its throttle
    return np.stack([np.interp(throttle, THROTTLE_POINTS, row) for row in table], axis=1)


def simulate(x0: np.ndarray, u: np.ndarray) -> np.ndarray:
    """State trajectories (n, N + 1, 3) of (speed, rpm, gear) from x0 (n, 3) under u (n, N, 2) = (throttle, brake)."""
    x0 = np.asarray(x0, dtype=float)
    u = np.asarray(u, dtype=float)
    n, steps = u.shape[0], u.shape[1]
    count(n)
    out = np.empty((n, steps + 1, 3))
    speed, rpm, gear = x0[:, 0].copy(), x0[:, 1].copy(), x0[:, 2].copy()
    out[:, 0] = np.stack([speed, rpm, gear], axis=1)
    rows = np.arange(n)
    for t in range(steps):
        throttle, brake = u[:, t, 0], u[:, t, 1]
        g = gear.astype(int) - 1
        ratio = RATIOS[g] * FINAL_DRIVE
        wheel = speed / MPH_PER_RAD_S
        coupled = wheel * ratio * RPM_PER_RAD_S
        rpm = np.maximum(coupled, 0) + (800 + 12 * throttle) * np.exp(-coupled / 1500)
        torque = _engine_torque(throttle, rpm) * ratio
        load = np.where(speed > 0, 40 + 0.02 * speed ** 2 + brake, 0.0)
        wheel = np.maximum(0.0, wheel + DT * (torque - load) / INERTIA)
        speed = wheel * MPH_PER_RAD_S
        up = _thresholds(UP, throttle)
        down = _thresholds(DOWN, throttle)
        can_up = (g < 3) & (speed > up[rows, np.minimum(g, 2)])
        can_down = (g > 0) & (speed < down[rows, np.maximum(g - 1, 0)])
        gear = gear + can_up - (can_down & ~can_up)
        out[:, t + 1] = np.stack([speed, rpm, gear], axis=1)
    return out
