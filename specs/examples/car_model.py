"""The Python model of specs/examples/blackbox_car.hstl: a car with quadratic drag, a black box to hypercheck.

hypercheck calls ``car(x0, u)`` with ``x0`` of shape (n, 2) (position p, speed v)
and ``u`` of shape (n, N, 1) (throttle a, held over each 0.5 s sample) and
expects the (n, N + 1, 2) state trajectories back.  Inside, each sample is
integrated with 10 explicit Euler sub-steps; the speed cannot go negative
(the brakes stop the car, they do not reverse it).
"""

import numpy as np

PERIOD = 0.5  # seconds per sample: the spec's 'step 0.5'
SUBSTEPS = 10
DRAG = 0.01  # 1/m


def car(x0, u):
    n, N, _ = u.shape
    x = np.empty((n, N + 1, 2))
    x[:, 0] = x0
    h = PERIOD / SUBSTEPS
    p, v = x0[:, 0].copy(), x0[:, 1].copy()
    for t in range(N):
        a = u[:, t, 0]
        for _ in range(SUBSTEPS):
            p = p + h * v
            v = np.maximum(v + h * (a - DRAG * v * v), 0.0)
        x[:, t + 1, 0], x[:, t + 1, 1] = p, v
    return x
