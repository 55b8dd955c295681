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

What a simulator does beside its result must not change what hypercheck reports
(:func:`guarded`):

* its standard output goes to standard error, at the file-descriptor level (so a
  C extension's ``printf`` too), so ``--json`` prints one document and nothing a
  simulator prints can pose as a verdict;
* a stop signal (the command line's SIGINT, SIGTERM, SIGHUP handler calls
  :func:`interrupt`) and the run's time limit (:func:`time_bound`, a SIGALRM
  timer) end a running call by raising :class:`Interrupted` into it; the caller
  keeps the best it had.  Inside a call of C code that never returns to Python,
  only the isolated mode can do that;
* isolated (``bind(..., isolate=True)``, ``--isolate``), the simulator is
  imported and run in a worker process of its own: a crash, an ``os._exit``, a
  segfault or a hang ends that process, never hypercheck's, and is a failed
  call (of its traces) with a message, and the worker is started again for the
  next call.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import importlib
import os
import signal
import sys
import threading
import time
import weakref
from pathlib import Path

import numpy as np

from ..core import System
from ..errors import SimulatorError
from .traces import TOLERANCE

__all__ = ["Bound", "Interrupted", "bind", "guarded", "interrupt", "load", "simulator_of", "run", "time_bound",
           "worker_signals"]


class Bound:
    """A simulator bound to a system: imported here, or (``isolate``) served by a worker process of its own.

    Pickled as its reference, so a worker process of hypercheck's re-imports it (or, isolated,
    starts its own worker).
    """

    __slots__ = ("reference", "folder", "function", "isolate", "_worker")

    def __init__(self, reference: str, folder: str | None, function, isolate: bool = False):
        self.reference = reference
        self.folder = folder  # searched before sys.path
        self.function = function  # None when isolated: the simulator is never imported in this process
        self.isolate = isolate
        self._worker: _Worker | None = None

    def __reduce__(self):
        return _reimport, (self.reference, self.folder, self.isolate)

    def __repr__(self) -> str:
        return f"Bound({self.reference!r}{', isolated' if self.isolate else ''})"

    def worker(self) -> "_Worker":
        """The running worker process of an isolated simulator, started (again) when there is none."""
        # A copy of this object in a forked process (falsify's parallel workers) holds its parent's
        # worker, which is not its own to speak to: it starts one of its own.
        if self._worker is None or self._worker.owner != os.getpid() or not self._worker.alive():
            self._worker = _Worker(self.reference, self.folder)
        return self._worker

    def close(self) -> None:
        """Ends the worker process, if any (it also ends with hypercheck's)."""
        if self._worker is not None and self._worker.owner == os.getpid():
            self._worker.kill()
        self._worker = None


def _reimport(reference: str, folder: str | None, isolate: bool = False) -> Bound:
    if isolate:
        return Bound(reference, folder, None, True)
    return Bound(reference, folder, load(reference, folder))


# ---------------------------------------------------------------- guarding a call


class Interrupted(BaseException):
    """Raised into a running simulator call: a stop signal came, or the run's time ran out.

    A BaseException, so that neither the simulator's own ``except Exception`` nor this module's
    catching of the simulator's errors takes it for the simulator's failure.
    """

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


class _Guard:
    """Module state: whether a guarded call runs in the main thread, and the deadline of calls."""

    active = False
    deadline: float | None = None  # time.monotonic() at which the run's time ends
    reason = "the time limit ran out"


_GUARD = _Guard()


@contextlib.contextmanager
def time_bound(deadline: float | None, reason: str = "the time limit ran out"):
    """Guarded calls inside end at ``deadline`` (a ``time.monotonic()``) with :class:`Interrupted` (``reason``)."""
    saved = _GUARD.deadline, _GUARD.reason
    _GUARD.deadline, _GUARD.reason = deadline, reason
    try:
        yield
    finally:
        _GUARD.deadline, _GUARD.reason = saved


def interrupt(reason: str) -> None:
    """For a signal handler: ends a guarded call running in the main thread (raises :class:`Interrupted`)."""
    if _GUARD.active:
        raise Interrupted(reason)


def _on_alarm(signum, frame) -> None:  # noqa: ARG001
    if _GUARD.active:
        raise Interrupted(_GUARD.reason)


@functools.lru_cache(maxsize=1)
def _libc():
    """The C library of this process (None where it cannot be loaded so, as on Windows)."""
    try:
        import ctypes

        return ctypes.CDLL(None, use_errno=True)
    except (OSError, AttributeError, TypeError):  # pragma: no cover - no C library to load
        return None


def _flush_c_stdio() -> None:
    """Flushes the C library's own stdout buffer (a C extension's printf), where there is one to reach."""
    libc = _libc()
    if libc is not None:
        with contextlib.suppress(AttributeError, OSError):
            libc.fflush(None)


_STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


@contextlib.contextmanager
def _signals_held():
    """The stop signals wait (blocked, then delivered) while the body runs: for the few steps that
    must not be cut in two (swapping file descriptors, forking). Nothing to hold where there is no
    ``pthread_sigmask``."""
    if not hasattr(signal, "pthread_sigmask"):  # pragma: no cover - Windows
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


class _Redirect:
    """Standard output sent to standard error, shared by the calls in progress (threads may overlap):
    the first to enter swaps, the last to leave restores."""

    lock = threading.Lock()
    depth = 0
    saved: int | None = None
    python_stdout = None


@contextlib.contextmanager
def _stdout_to_stderr():
    """Standard output goes to standard error inside: Python's ``print`` and file descriptor 1 alike.

    The swap and its undoing hold the stop signals, so a Ctrl-C cannot leave descriptor 1 on
    standard error (it arrives just after)."""
    R = _Redirect
    with R.lock, _signals_held():
        if R.depth == 0:
            with contextlib.suppress(Exception):
                sys.stdout.flush()
            try:
                R.saved = os.dup(1)
                os.dup2(2, 1)
            except OSError:  # no descriptor 1 or 2: nothing that could reach the answer
                R.saved = None
            R.python_stdout, sys.stdout = sys.stdout, sys.stderr
        R.depth += 1
    try:
        yield
    finally:
        with R.lock, _signals_held():
            R.depth -= 1
            if R.depth == 0:
                with contextlib.suppress(Exception):
                    sys.stderr.flush()
                sys.stdout = R.python_stdout
                if R.saved is not None:
                    _flush_c_stdio()
                    os.dup2(R.saved, 1)
                    os.close(R.saved)
                    R.saved = None


@contextlib.contextmanager
def guarded(redirect: bool = True):
    """The body runs as a simulator call: its stdout goes to stderr (unless ``redirect`` is False), and a
    stop signal or the deadline of :func:`time_bound` ends it with :class:`Interrupted`.

    The deadline needs the main thread (SIGALRM); elsewhere a call is bounded only by the stop
    flag its caller checks between calls. A timer of the caller's (``signal.setitimer``,
    ``alarm``) is put back afterwards with what is left of it.
    """
    main = threading.current_thread() is threading.main_thread()
    alarm = main and _GUARD.deadline is not None and hasattr(signal, "setitimer")
    with contextlib.ExitStack() as stack:
        if redirect:
            stack.enter_context(_stdout_to_stderr())
        was = _GUARD.active
        if main:
            _GUARD.active = True  # before the timer: an alarm due at once must find the call active
        try:
            if alarm:
                previous = signal.signal(signal.SIGALRM, _on_alarm)
                stack.callback(signal.signal, signal.SIGALRM, previous)
                started = time.monotonic()
                left = _GUARD.deadline - started  # type: ignore[operator]
                if left <= 0:
                    raise Interrupted(_GUARD.reason)
                # At least 10 us: setitimer rounds to whole microseconds, and 0 would disarm it.
                theirs = signal.setitimer(signal.ITIMER_REAL, max(left, 1e-5))
                stack.callback(_restore_timer, theirs, started)
                if hasattr(signal, "pthread_kill"):
                    stack.enter_context(_nudged(max(left, 1e-5)))
            yield
        finally:
            _GUARD.active = was  # first: a signal from here on only sets the stop flag


NUDGE = 0.05  # seconds between the deadline's own signals to the main thread (_nudged)


@contextlib.contextmanager
def _nudged(after: float):
    """From ``after`` seconds on, SIGALRM sent to the main thread itself every :data:`NUDGE` s until the body ends.

    The timer's SIGALRM is the process's: the kernel may hand it to another thread (a solver's, a
    pool's), and then a blocking call of the main thread (a sleep, a read) goes on to its end. A
    signal sent to the main thread interrupts it there. The lock keeps a signal from being sent
    once the body has ended (the handler put back after it may be the default, which would end
    the process).
    """
    lock = threading.Lock()
    ended = threading.Event()
    main = threading.main_thread().ident
    assert main is not None  # the main thread has started: this runs in it

    def nudge():
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})  # the timer's signal is not for this thread
        if ended.wait(after + NUDGE):
            return
        while True:
            with lock:
                if ended.is_set():
                    return
                signal.pthread_kill(main, signal.SIGALRM)
            if ended.wait(NUDGE):
                return

    threading.Thread(target=nudge, name="hypercheck-deadline", daemon=True).start()
    try:
        yield
    finally:
        with lock:
            ended.set()


def _restore_timer(theirs: tuple[float, float], started: float) -> None:
    """Disarms the deadline's timer and re-arms the caller's, less the time the call took."""
    signal.setitimer(signal.ITIMER_REAL, 0)
    delay, interval = theirs
    if delay > 0:
        signal.setitimer(signal.ITIMER_REAL, max(delay - (time.monotonic() - started), 1e-6), interval)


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
        with _searched_first(folder), guarded():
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


def bind(system: System, folder: str | Path | None = None, *, isolate: bool = False) -> System:
    """``system`` with its simulator imported (``folder``, the spec's own, searched first); unchanged without one.

    ``isolate``: the simulator is imported and run in a worker process of its own, never in this one;
    the worker starts here, so that an import that fails is a :class:`SimulatorError` now, as in-process.
    """
    if system.simulator is None:
        return system
    folder = None if folder is None else str(folder)
    if isolate:
        bound = Bound(system.simulator, folder, None, True)
        try:
            bound.worker()
        except SimulatorError as e:
            raise SimulatorError(e.message, system.simulator_span, e.hint) from None
        return dataclasses.replace(system, bound_simulator=bound)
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
    if bound.isolate:
        return bound.worker().call(x0, u)
    with guarded():
        return _checked_call(bound.function, x0, u)


def _checked_call(function, x0: np.ndarray, u: np.ndarray) -> np.ndarray:
    n, N, _ = u.shape
    want = (n, N + 1, x0.shape[1])
    try:
        with np.errstate(all="ignore"):
            out = function(x0.copy(), u.copy())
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


# ---------------------------------------------------------------- the isolated mode


def worker_signals(parent: int | None = None, from_main_thread: bool = True) -> None:
    """For a worker process of hypercheck's: its parent decides when it ends, and it ends with it.

    The stop signals are ignored: a Ctrl-C, a SIGTERM or a SIGHUP to the whole process group is
    the parent's to answer, and the parent ends its workers with SIGKILL (a worker killed by a
    group signal while it held a queue's lock would leave its pool unable to shut down). The
    parent's own handlers, which fork copies, would only set a stop flag here. ``parent``: the
    parent's pid, read before the fork (:func:`_end_with_parent`).
    """
    for sig in _STOP_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)
    _GUARD.active, _GUARD.deadline = False, None
    _end_with_parent(os.getppid() if parent is None else parent, from_main_thread)


def _serve(conn, reference: str, folder: str | None, parent: int, from_main_thread: bool,
           setup: bool = True) -> None:
    """The worker process: imports the simulator, then answers calls until the pipe closes.

    ``setup``: set its signals first (a forked worker has, before its parent's signals reached it)."""
    if setup:
        worker_signals(parent, from_main_thread)
    with contextlib.suppress(OSError):
        os.dup2(2, 1)  # everything the simulator prints goes to standard error
    sys.stdout = sys.stderr
    try:
        function = load(reference, folder)
    except SimulatorError as e:
        conn.send(("error", e.message, e.hint))
        return
    conn.send(("ready",))
    while True:
        try:
            x0, u = conn.recv()
        except (EOFError, OSError):
            return
        try:
            reply = ("ok", _checked_call(function, x0, u))
        except _Invalid as e:
            reply = ("invalid", str(e))
        try:
            conn.send(reply)
        except Exception as e:  # noqa: BLE001 - what cannot be sent is the result's fault
            conn.send(("invalid", f"returned a result that cannot be sent back: {type(e).__name__}: {e}"))


PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _end_with_parent(parent: int, from_main_thread: bool = True) -> None:
    """The worker ends when ``parent`` (its parent's pid, read before the fork) does, even inside a
    call that never returns.

    A parent killed outright (SIGKILL, or SIGTERM to one of falsify's parallel workers) runs no
    clean-up; on Linux the kernel then kills this process (prctl), when the fork was made by the
    parent's main thread (the kernel watches the thread that forked); otherwise a thread watches
    for the parent to change (it cannot run while a call holds the GIL).
    """
    if os.getppid() != parent:  # the parent ended before we looked
        os._exit(1)
    libc = _libc()
    prctl = getattr(libc, "prctl", None) if libc is not None else None  # Linux only
    if (from_main_thread and prctl is not None and hasattr(signal, "SIGKILL")
            and prctl(PR_SET_PDEATHSIG, signal.SIGKILL) == 0):
        if os.getppid() != parent:  # the parent ended before the request took effect
            os._exit(1)
        return

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="hypercheck parent watch").start()


def _ended(exitcode: int | None) -> str:
    if exitcode is None:
        return "stopped answering"
    if exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        return f"ended its worker process: killed by {name}"
    return f"ended its worker process with exit code {exitcode}"


_WORKERS: "weakref.WeakSet[_Worker]" = weakref.WeakSet()  # the workers this process started, live or not


def _kill_pid(pid: int) -> int | None:
    """Kills and reaps the child ``pid``; its exit code, or None when it is not (or no longer) our child.

    It is killed only while it is our unreaped child, so its pid cannot have been reused."""
    try:
        done, status = os.waitpid(pid, os.WNOHANG)
    except ChildProcessError:
        return None
    if not done:
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGKILL)
        try:
            done, status = os.waitpid(pid, 0)
        except ChildProcessError:
            return None
    return os.waitstatus_to_exitcode(status)


class _Worker:
    """An isolated simulator: a process of its own, spoken to over a pipe, one call at a time.

    Started by ``os.fork``: in milliseconds, with hypercheck and numpy already imported, and
    from any process (falsify's parallel workers are daemonic, and multiprocessing lets those
    have no children). Where there is no fork, multiprocessing's spawn (about 0.3 s).
    """

    def __init__(self, reference: str, folder: str | None):
        import multiprocessing

        self.reference = reference
        self.owner = os.getpid()
        self._status: int | None = None  # the exit code once reaped (negative: killed by that signal)
        self._reaped = False
        self._lock = threading.Lock()
        self._proc = None
        self._conn, child = multiprocessing.Pipe()
        parent = os.getpid()
        main = threading.current_thread() is threading.main_thread()
        if hasattr(os, "fork"):
            for stream in (sys.stdout, sys.stderr):  # nothing buffered is copied into the child
                with contextlib.suppress(Exception):
                    stream.flush()
            _flush_c_stdio()
            with _signals_held():  # a signal now would run the parent's handler in the child
                pid = os.fork()
                if pid == 0:  # the worker: it never returns into the code that started it
                    code = 0
                    try:
                        worker_signals(parent, main)  # before the signals are let through
                        for other in list(_WORKERS):  # the pipes of the other workers are not ours
                            with contextlib.suppress(Exception):
                                other._conn.close()
                        self._conn.close()
                    except BaseException:  # noqa: BLE001
                        os._exit(1)
            if pid == 0:
                try:
                    _serve(child, reference, folder, parent, main, setup=False)
                except BaseException:  # noqa: BLE001 - the parent reads the end of the pipe as the failure
                    code = 1
                finally:
                    os._exit(code)
            self._pid = pid
        else:  # pragma: no cover - platforms without fork
            self._proc = multiprocessing.get_context("spawn").Process(
                target=_serve, args=(child, reference, folder, parent, main), name=f"hypercheck simulator {reference}")
            self._proc.start()
            self._pid = self._proc.pid
        _WORKERS.add(self)
        weakref.finalize(self, _kill_pid, self._pid)  # when it is dropped, and at exit
        child.close()
        try:
            reply = self._receive()
        except _Invalid as e:
            raise SimulatorError(f'cannot import the simulator "{reference}": it {e}', None,
                                 _where_searched(folder)) from None
        if reply[0] == "error":
            self.kill()
            raise SimulatorError(reply[1], None, reply[2])

    def _poll(self, wait: float) -> bool:
        """Whether the worker has ended (reaped, its status kept), waiting up to ``wait`` seconds."""
        end = time.monotonic() + wait
        while not self._reaped:
            try:
                pid, status = os.waitpid(self._pid, os.WNOHANG)
            except ChildProcessError:  # reaped elsewhere
                self._status, self._reaped = None, True
                break
            if pid:
                self._status, self._reaped = os.waitstatus_to_exitcode(status), True
                break
            if time.monotonic() >= end:
                return False
            time.sleep(0.01)
        return True

    def alive(self) -> bool:
        return not self._poll(0.0)

    def _gone(self) -> _Invalid:
        """The worker closed the pipe: reap it (killing it if it lingers) and say how it ended."""
        ended = self._poll(1.0)
        self.kill()
        return _Invalid(_ended(self._status if ended else None))

    def _receive(self):
        try:
            with guarded(redirect=False):
                return self._conn.recv()
        except (EOFError, OSError):
            raise self._gone() from None
        except BaseException:
            # Interrupted, a KeyboardInterrupt, anything: the worker may still be running the call,
            # and its late answer would be read as the next call's. It is ended, never reused.
            self.kill()
            raise

    def call(self, x0: np.ndarray, u: np.ndarray) -> np.ndarray:
        with self._lock:
            try:
                self._conn.send((x0, u))
            except (EOFError, OSError):
                raise self._gone() from None
            except BaseException:
                self.kill()  # a request half sent: the pipe is no longer in step
                raise
            reply = self._receive()
        if reply[0] == "ok":
            return reply[1]
        raise _Invalid(reply[1])

    def kill(self) -> None:
        with contextlib.suppress(Exception):
            self._conn.close()
        if not self._reaped:
            status = _kill_pid(self._pid)
            self._status = status if self._status is None else self._status
            self._reaped = True
