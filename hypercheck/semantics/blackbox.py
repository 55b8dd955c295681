"""Black-box systems: the Python simulator a spec names, imported on request and run with every result checked.

A spec may say ``system car from "mypkg.models:car"``.  The checker only checks
that text; this module is the one place in hypercheck that imports code a spec
names, and it does so only through :func:`bind`, which ``api.load(...,
allow_python=True)`` (``--allow-python`` on the command line) calls.  A black-box
system that was not bound refuses to simulate (:func:`simulator_of`).

The callable is called as ``f(x0, u)`` with

* ``x0``: a fresh float64 array ``(n, nx)`` of initial states, the states in
  declaration order;
* ``u``: a fresh float64 array ``(n, N, nu)`` of input sequences (``u[i, t]``
  is applied from sample ``t`` to ``t + 1``), the inputs in declaration order;

and must return a numpy array ``(n, N + 1, nx)`` of real numbers (float or
integer dtype) whose sample 0 is ``x0`` (to within ``traces.TOLERANCE``).
Nothing else is passed: a continuous-time black box's ``step`` is the period
of one sample, which the simulator knows itself.  Every trace of the result is
checked: a call that raises, returns something other than such an array, or a
trace with nan or inf, or one that does not start at its ``x0``, is a problem
named by the simulator and the trace (and the sample, where there is one).
When a call for many traces fails as a whole, each trace is simulated alone to
find the ones that fail.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import sys
from pathlib import Path

import numpy as np

from ..core import System
from ..errors import SimulatorError
from .traces import TOLERANCE

__all__ = ["Bound", "bind", "load", "simulator_of", "run"]


class Bound:
    """A simulator imported from its reference; pickled as the reference, so a worker process re-imports it."""

    __slots__ = ("reference", "folder", "function")

    def __init__(self, reference: str, folder: str | None, function):
        self.reference = reference
        self.folder = folder  # searched before sys.path
        self.function = function

    def __reduce__(self):
        return _reimport, (self.reference, self.folder)

    def __repr__(self) -> str:
        return f"Bound({self.reference!r})"


def _reimport(reference: str, folder: str | None) -> Bound:
    return Bound(reference, folder, load(reference, folder))


@contextlib.contextmanager
def _searched_first(folder: str | None):
    if folder is None:
        yield
        return
    sys.path.insert(0, folder)
    try:
        yield
    finally:
        with contextlib.suppress(ValueError):
            sys.path.remove(folder)  # the first occurrence: the one put there, unless the module moved it


def load(reference: str, folder: str | None = None, span=None):
    """The callable that ``reference`` (``"module.path:attribute"``) names, imported with ``folder`` searched first.

    A module that is already imported is reused (Python's own rule).  Any failure
    (the module is missing or raises while it is imported, the attribute is
    missing or not callable) is a :class:`SimulatorError` at ``span``.
    """
    module_name, _, attribute = reference.partition(":")
    try:
        with _searched_first(folder):
            importlib.invalidate_caches()  # a module written since the last import is found
            obj = importlib.import_module(module_name)
    except (Exception, SystemExit) as e:  # the module's own code ran: any failure of it is the module's
        raise SimulatorError(f'cannot import the simulator "{reference}": {type(e).__name__}: {e}', span,
                             _where_searched(folder)) from None
    for part in attribute.split("."):
        try:
            obj = getattr(obj, part)
        except (Exception, SystemExit) as e:
            raise SimulatorError(f'cannot find the simulator "{reference}": {type(e).__name__}: {e}', span) from None
    if not callable(obj):
        raise SimulatorError(f'the simulator "{reference}" is a {type(obj).__name__}, not a function', span,
                             "name a function f(x0, u) that returns the state trajectories")
    return obj


def _where_searched(folder: str | None) -> str:
    first = f"the spec's folder ({folder}), then " if folder else ""
    return f"the module is looked for in {first}Python's path (sys.path, PYTHONPATH)"


def bind(system: System, folder: str | Path | None = None) -> System:
    """``system`` with its simulator imported (``folder``, the spec's own, searched first); unchanged without one."""
    if system.simulator is None:
        return system
    folder = None if folder is None else str(folder)
    function = load(system.simulator, folder, system.simulator_span)
    return dataclasses.replace(system, bound_simulator=Bound(system.simulator, folder, function))


def simulator_of(system: System) -> Bound:
    """The bound simulator of a black-box system; a :class:`SimulatorError` if running it was not allowed."""
    bound = system.bound_simulator
    if not isinstance(bound, Bound):
        raise SimulatorError(
            f"system '{system.name}' is simulated by Python code that the spec names (\"{system.simulator}\"),"
            " and such code runs only with --allow-python (API: hypercheck.load(..., allow_python=True))",
            system.simulator_span, "allow it only for code you trust: importing it runs it")
    return bound


class _Invalid(Exception):
    """What is wrong with one call's result, as words."""


def _call(bound: Bound, x0: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The checked (n, N+1, nx) float64 result of one call, or :class:`_Invalid`."""
    n, N, _ = u.shape
    want = (n, N + 1, x0.shape[1])
    try:
        with np.errstate(all="ignore"):
            out = bound.function(x0.copy(), u.copy())
    except (Exception, SystemExit) as e:  # the simulator's failure is a message, never a traceback
        raise _Invalid(f"raised {type(e).__name__}: {e}") from None
    if not isinstance(out, np.ndarray):
        raise _Invalid(f"returned a {type(out).__name__}, not a numpy array of shape {want}")
    if out.dtype.kind not in "fiu":
        raise _Invalid(f"returned an array of dtype {out.dtype}, not of real numbers (a float or integer dtype)")
    if out.shape != want:
        raise _Invalid(f"returned an array of shape {out.shape} for {n} trace(s) of {N} step(s), not {want}")
    return out.astype(np.float64)


def _trace_problem(system: System, x0: np.ndarray, trace: np.ndarray) -> str | None:
    """What makes one returned trace not a trace: a value that is not finite, or a wrong start; None if nothing."""
    bad = np.argwhere(~np.isfinite(trace))
    if len(bad):
        t, k = (int(i) for i in bad[0])
        more = f" (and {len(bad) - 1} more value(s) that are not finite)" if len(bad) > 1 else ""
        return f"returned {trace[t, k]} for state '{system.states[k].name}' at t={t}{more}"
    off = np.nonzero(np.abs(trace[0] - x0) > TOLERANCE)[0]
    if len(off):
        k = int(off[0])
        return (f"its trace starts with state '{system.states[k].name}' = {trace[0, k]:.9g}, not at the initial"
                f" state given to it ({x0[k]:.9g})")
    return None


def run(system: System, x0: np.ndarray, inputs: np.ndarray, labels=None) -> tuple[np.ndarray, dict[int, str]]:
    """The traces ``(n, N+1, nx)`` of ``x0 (n, nx)`` and ``inputs (n, N, nu)``, and a message per trace that failed.

    A failed trace is all nan in the result.  Messages name the simulator and the
    trace (its label from ``labels``, else its index).
    """
    bound = simulator_of(system)
    n, N, _ = inputs.shape
    nx = x0.shape[1]
    traces = np.full((n, N + 1, nx), np.nan)
    failed: dict[int, str] = {}
    if n == 0:
        return traces, failed
    try:
        traces[:] = _call(bound, x0, inputs)
    except _Invalid as e:
        if n == 1:
            failed[0] = str(e)
        else:  # find the traces that fail on their own
            for i in range(n):
                try:
                    traces[i] = _call(bound, x0[i : i + 1], inputs[i : i + 1])[0]
                except _Invalid as ei:
                    failed[i] = str(ei)
    suspect = ~np.isfinite(traces).all(axis=(1, 2)) | (np.abs(traces[:, 0, :] - x0) > TOLERANCE).any(axis=1)
    for j in np.nonzero(suspect)[0]:
        i = int(j)
        if i not in failed:
            problem = _trace_problem(system, x0[i], traces[i])
            assert problem is not None  # suspect is what _trace_problem tests: not finite, or a wrong start
            failed[i] = problem
    messages = {}
    for i in sorted(failed):
        traces[i] = np.nan
        label = labels[i] if labels is not None and i < len(labels) else i
        messages[i] = f'simulator "{bound.reference}", trace {label}: {failed[i]}'
    return traces, messages
