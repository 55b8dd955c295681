"""A smooth local optimiser: raise the least of smooth rows (SLSQP, scipy), for the polish on the true dynamics.

``raise_least`` maximises ``s`` over ``(w, s)`` subject to ``rows(w)[:k] >= s``, the other rows
``>= 0`` and ``lo <= w <= hi``: the epigraph form of ``max_w min_i r_i(w)``, smooth when each
row is. It is a local method and decides nothing; its caller judges what it returns.
"""

from __future__ import annotations

from typing import Callable

import numpy as np


def raise_least(rows: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]], k: int, w0: np.ndarray,
                lo: np.ndarray, hi: np.ndarray, *, iterations: int) -> tuple[np.ndarray, float, int]:
    """``(w, s, iterations taken)`` from ``w0``; ``rows(w)`` gives the values ``(m,)`` and Jacobian ``(m, n)``.

    Whatever ``rows`` raises (a budget spent, a value out of its domain) ends the search and
    reaches the caller.
    """
    from scipy.optimize import minimize  # here: scipy.optimize costs start-up time the other commands need not pay

    n = len(w0)
    grad = np.zeros(n + 1)
    grad[-1] = -1.0  # minimise -s

    def cons(z: np.ndarray) -> np.ndarray:
        v, _ = rows(z[:-1])
        out = v.copy()
        out[:k] -= z[-1]
        return out

    def jac(z: np.ndarray) -> np.ndarray:
        _, J = rows(z[:-1])
        extra = np.zeros((J.shape[0], 1))
        extra[:k] = -1.0
        return np.hstack([J, extra])

    s0 = float(np.min(rows(w0)[0][:k], initial=0.0))
    res = minimize(lambda z: -z[-1], np.append(w0, s0), jac=lambda z: grad, method="SLSQP",
                   bounds=list(zip(lo, hi)) + [(None, None)], constraints=[{"type": "ineq", "fun": cons, "jac": jac}],
                   options={"maxiter": iterations, "ftol": 1e-12})
    return np.clip(res.x[:-1], lo, hi), float(res.x[-1]), int(res.nit)
