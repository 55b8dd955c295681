"""Solver backends, registered by name: the only code that imports ``scipy.optimize``.

``get()`` without a name gives HiGHS through scipy, which the checker's emptiness
test uses; solves take ``limits.solver`` ("highs", through highspy, by default).
An optional backend (SCIP for ``--confirm``) is imported only when it is asked for
by name.
"""

from __future__ import annotations

import importlib

from .base import Hint, MILPResult, SolverBackend, SolveStatus
from .confirm import Confirmed

# name -> "module:class", imported on first use.
_REGISTRY = {
    "scipy": "hypercheck.solve.backends.scipy_highs:ScipyHighs",
    "highs": "hypercheck.solve.backends.highs:Highs",
    "scip": "hypercheck.solve.backends.scip:Scip",  # the --confirm second opinion (optional extra)
}
_INSTANCES: dict[str, SolverBackend] = {}
DEFAULT = "scipy"  # for get() without a name: the emptiness test of the checker


def register(name: str, target: str) -> None:
    """Register a backend class given as ``"module:Class"`` under ``name``."""
    _REGISTRY[name] = target
    _INSTANCES.pop(name, None)


def get(name: str = DEFAULT) -> SolverBackend:
    """The backend registered under ``name`` (one instance per process)."""
    if name not in _INSTANCES:
        if name not in _REGISTRY:
            raise KeyError(f"unknown solver backend '{name}' (known: {', '.join(_REGISTRY)})")
        module, _, cls = _REGISTRY[name].partition(":")
        _INSTANCES[name] = getattr(importlib.import_module(module), cls)()
    return _INSTANCES[name]


__all__ = ["Confirmed", "Hint", "MILPResult", "SolveStatus", "SolverBackend", "get", "register", "DEFAULT"]
