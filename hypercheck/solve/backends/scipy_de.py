"""Differential evolution from scipy (falsification's optimiser): the population is evaluated in one call."""

from __future__ import annotations

import numpy as np
from scipy import optimize


def minimise_de(fun, bounds: np.ndarray, *, init: np.ndarray, maxiter: int, seed: int,
                stop_below: float | None = None, stop=None):
    """``(x, f(x), evaluations)`` of differential evolution over a box, the population evaluated in one call.

    ``fun`` takes an array (D, S) and returns (S,) values (``vectorized=True``);
    ``init`` is the initial population (S, D); the search stops early once a value
    below ``stop_below`` is found, or once ``stop()`` is truthy (checked every generation).
    """
    best = {"f": np.inf}

    def wrapped(x):
        vals = np.asarray(fun(np.atleast_2d(x.T).T if x.ndim == 1 else x), dtype=float)
        best["f"] = min(best["f"], float(vals.min()))
        return vals if x.ndim > 1 else float(vals[0])

    def callback(intermediate_result):
        return (stop_below is not None and best["f"] < stop_below) or bool(stop is not None and stop())

    # scipy's convergence test squares the population's values; robustness near 1e300
    # (a spec's huge bound) overflows there, harmlessly, and must not print a warning.
    with np.errstate(over="ignore", invalid="ignore"):
        res = optimize.differential_evolution(
            wrapped, bounds=list(map(tuple, bounds)), init=init, maxiter=maxiter, seed=seed, polish=False,
            vectorized=True, updating="deferred", callback=callback, tol=0.0,
        )
    return np.asarray(res.x), float(res.fun), int(res.nfev)
