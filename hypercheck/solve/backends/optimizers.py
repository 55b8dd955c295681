"""The optimisers of ``hypercheck falsify``: black-box minimisers over a box, driven by the objective's budget.

Each takes ``fun``, which maps a batch of points ``(S, D)`` to their values ``(S,)``
and raises :class:`Halt` when the search must end (the budget of simulations is
spent, a counterexample was found, the clock ran out); the objective keeps the best
point itself, so an optimiser returns nothing. An optimiser may also end on its own
(it converged); the caller then restarts it with another seed while budget remains.

* ``de``: scipy's differential evolution, the population evaluated in one call;
* ``dual_annealing``: scipy's generalised simulated annealing (one point per call);
* ``random``: uniform random search, a population per call;
* ``cma``: CMA-ES from the ``cma`` package (an optional extra), in the unit cube.

Coordinates whose bounds are equal are held fixed (scipy's annealing refuses them).
This module, ``scipy_de.py`` and ``nlp.py`` (the polish's SLSQP) are the only importers of ``scipy.optimize``.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from scipy import optimize

from ...errors import UsageError
from ...options import OPTIMIZERS  # the falsify command's words, numpy-free for its parser
from .scipy_de import minimise_de



MARGIN = {"de": 0.1, "dual_annealing": 0.1}  # of each coordinate's range (see minimise); random search is uniform


class Halt(Exception):
    """Raised by the objective: the search must end now (what it found is kept by the objective)."""


def minimise(name: str, fun: Callable[[np.ndarray], np.ndarray], bounds: np.ndarray, *, seed: int,
             population: int) -> None:
    """Run optimiser ``name`` on ``fun`` over the box ``bounds`` (D, 2) until it halts or ends by itself.

    Each optimiser works in the unit cube (widened by ``MARGIN``), which is mapped onto the box.
    """
    if name not in OPTIMIZERS:
        raise UsageError(f"unknown optimizer {name!r}: use one of {', '.join(OPTIMIZERS)}")
    lo, hi = bounds[:, 0].astype(float), bounds[:, 1].astype(float)
    free = hi > lo
    if not free.any():  # nothing to search: one evaluation says everything
        try:
            fun(lo[None])
        except Halt:
            pass
        return

    a, b = lo[free], hi[free]

    def full(Z: np.ndarray) -> np.ndarray:  # unit-cube points over the free coordinates -> whole points in the box
        z = np.clip(Z, 0.0, 1.0)
        X = np.broadcast_to(lo, (len(Z), len(lo))).copy()
        # a (1 - z) + b z, not a + z (b - a): legal bounds near the float range (an input in
        # [-1e308, 1e308]) would overflow b - a.
        X[:, free] = np.clip(a * (1.0 - z) + b * z, a, b)
        return X

    # The optimisers search the unit cube, mapped onto the box. Falsifying inputs often sit on
    # the box's faces and corners (an input at its bound for a while), which scipy's optimisers
    # reach with probability 0: they re-sample or reflect a point that leaves the box. They
    # search a cube widened by MARGIN on each side instead, and a point outside is clipped onto
    # the face, so faces and corners get a share of the space.
    m = MARGIN.get(name, 0.0)
    sub = np.tile([-m, 1.0 + m], (int(free.sum()), 1))
    run = {"de": _de, "dual_annealing": _dual_annealing, "random": _random, "cma": _cma}[name]
    try:
        with np.errstate(over="ignore", invalid="ignore"):
            run(lambda Z: np.asarray(fun(full(Z)), dtype=float), sub, seed, population)
    except Halt:
        pass


def _finite(v: np.ndarray) -> np.ndarray:
    # Robustness may be +-inf (a formula of constants); the optimisers' arithmetic needs numbers.
    return np.nan_to_num(v, nan=1e300, posinf=1e300, neginf=-1e300)


def _de(fun, bounds, seed, population):
    rng = np.random.default_rng(seed)
    S = max(population, 5)
    init = bounds[:, 0] + rng.random((S, len(bounds))) * (bounds[:, 1] - bounds[:, 0])
    # The one differential-evolution wrapper (verify's falsifier uses it too); it runs until the
    # budget inside ``fun`` ends it. ``fun`` takes rows of candidates, the wrapper columns.
    minimise_de(lambda x: _finite(fun(x.T)), bounds, init=init, maxiter=10**9, seed=seed)


def _dual_annealing(fun, bounds, seed, population):
    optimize.dual_annealing(lambda x: float(_finite(fun(x[None]))[0]), bounds=list(map(tuple, bounds)),
                            seed=seed, maxiter=10**9, maxfun=10**12)


def _random(fun, bounds, seed, population):
    rng = np.random.default_rng(seed)
    lo, span = bounds[:, 0], bounds[:, 1] - bounds[:, 0]
    while True:
        fun(lo + rng.random((population, len(bounds))) * span)


def _cma(fun, bounds, seed, population):
    try:
        import cma
    except ImportError:
        raise UsageError("--optimizer cma needs the cma package, which is not installed",
                         None, "pip install 'hypercheck[cma]' (or pip install cma)") from None
    D = len(bounds)
    lo, span = bounds[:, 0], bounds[:, 1] - bounds[:, 0]
    pad = D == 1  # cma needs at least two coordinates: a dummy one is added and ignored
    n = D + pad
    # cma reads a seed of 0 as "from the clock": seeds are shifted by one to stay reproducible.
    # Its own population size (4 + 3 ln n) is kept: CMA-ES adapts faster with small ones.
    es = cma.CMAEvolutionStrategy(np.full(n, 0.5), 0.3, {"bounds": [0.0, 1.0], "seed": seed + 1, "verbose": -9})
    while not es.stop():
        Z = np.asarray(es.ask())
        es.tell(list(Z), list(_finite(fun(lo + Z[:, :D] * span))))
