"""Running ``hypercheck test`` and trace-set monitoring on a Dask cluster (``--scheduler``).

Dask (``dask.distributed``, the ``cluster`` extra) is imported only here and only
when a scheduler is asked for. Dask does the scheduling: a spec is one Dask task
(handed to the cluster one per worker thread at a time), and a trace set is split
into contiguous pieces of the outermost quantifier's traces, one task each, combined
exactly on the client.
"""

from __future__ import annotations

import contextlib
import os
from typing import Callable, Iterator, Sequence

import numpy as np

from ..api import deep_stack
from ..core import QuantifierKind, traces_used
from ..errors import ClusterLost, UsageError
from ..semantics.monitor import Choice, TraceSetResult, evaluate_trace_set
from ..solve.verdict import RunStatus
from .regress import Result, run_one

INSTALL_HINT = "pip install 'hypercheck[cluster]'"


def _import_distributed():
    try:
        import distributed
    except ImportError as e:
        raise UsageError(f"--scheduler runs on Dask, which is not installed ({e}): {INSTALL_HINT}") from None
    return distributed


@contextlib.contextmanager
def connect(address: str, workers: int | None = None) -> Iterator[object]:
    """A ``distributed.Client`` of the scheduler at ``address``, or of a new LocalCluster for ``'local'``.

    ``workers`` is the number of worker processes of a LocalCluster (default: one per
    CPU); a remote cluster has the workers it has.
    """
    distributed = _import_distributed()
    if address == "local":
        n = workers or os.cpu_count() or 1
        with distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                      dashboard_address=":0") as cluster, distributed.Client(cluster) as client:
            yield client
        return
    try:
        client = distributed.Client(address, timeout="10s")
    except (OSError, ValueError, TypeError) as e:
        raise UsageError(f"could not connect to the Dask scheduler at {address!r}: {e}"
                         " (start one with 'dask scheduler', or use --scheduler local)") from None
    with client:
        yield client


def _failed(path: str, error: BaseException) -> Result:
    """The error row of a spec whose task did not come back (its worker died, or the cluster failed)."""
    distributed = _import_distributed()
    if isinstance(error, distributed.KilledWorker):
        why = f"the worker running this spec died: {error}"
    else:
        why = f"the cluster could not run this spec: {type(error).__name__}: {error}"
    return Result(path, None, None, None, RunStatus.ERROR, 0.0, why)


def run_all(client, files: list[str], time_limit: float | None = None,
            on_result: Callable[[Result], None] | None = None) -> list[Result]:
    """Results in the order of ``files``, each spec run by :func:`run_one` as one task on the cluster.

    The cluster is given as many specs at a time as its workers have threads, so that a
    worker holds only the specs it is running: when one dies, the specs it takes with
    it are those that were running there (Dask runs a task whose worker died again on
    another worker, up to its ``allowed-failures``). A task that does not come back is
    an error row with the cause; the other specs go on.
    """
    distributed = _import_distributed()
    waiting = list(reversed(files))
    running: dict[object, str] = {}
    done = distributed.as_completed()

    def fill() -> None:
        slots = max(1, sum(client.nthreads().values()))
        while waiting and len(running) < slots:
            path = waiting.pop()
            # pure=False: a spec is run again if asked again (its file may have changed).
            fut = client.submit(run_one, path, time_limit, pure=False)
            running[fut] = path
            done.add(fut)

    fill()
    results: dict[str, Result] = {}
    for fut in done:
        path = running.pop(fut)
        try:
            r = fut.result()
        except Exception as e:  # noqa: BLE001 - one lost task must not stop the others
            r = _failed(path, e)
        fut.release()
        results[path] = r
        if on_result:
            on_result(r)
        fill()
    return [results[f] for f in files]


# ---------------------------------------------------------------------------
# Trace sets


def _piece(prefix, body, traces: np.ndarray, lo: int, hi: int):
    """A worker's part: the result over outermost traces ``lo:hi``, and the chosen trace's own value.

    The value of the chosen trace (robustness and truth of the inner quantifiers with
    it fixed) is what the pieces are compared by; the piece's top value is not enough,
    since it may come from a trace the tie rule does not choose (a nan, a 0 that is false).
    """
    with deep_stack("monitored"):
        res = evaluate_trace_set(prefix, body, traces, outer=range(lo, hi))
        c = res.choices[0].trace
        own = res if hi - lo == 1 else evaluate_trace_set(prefix, body, traces, outer=range(c, c + 1))
    return res, own.robustness, own.satisfied


def _pick(kind: QuantifierKind, R: np.ndarray, B: np.ndarray) -> int:
    """The index the local monitor's tie rule picks among per-trace results (lowest index on ties).

    The same rule as ``semantics.monitor``'s choice of a quantifier's trace: an
    exists picks the most robust true trace (or the most robust one if none is
    true), a forall the least robust false trace (or the least robust one).
    """
    if kind is QuantifierKind.EXISTS:
        if B.any():
            idx = np.flatnonzero(B)
            return int(idx[np.argmax(R[idx])])
        return int(np.argmax(R))
    if B.all():
        return int(np.argmin(R))
    idx = np.flatnonzero(~B)
    return int(idx[np.argmin(R[idx])])


def combine(kind: QuantifierKind, pieces: Sequence[tuple[TraceSetResult, float, bool]]) -> TraceSetResult:
    """The result over the whole set from the pieces' results, in the order of their traces.

    Exact: the top value is the min (forall) or max (exists) of the pieces' top
    values, and the choices are those of the piece whose chosen trace the local tie
    rule would pick among all traces (the pieces are contiguous and in order, so the
    lowest piece holds the lowest trace).
    """
    tops_r = np.array([p[0].robustness for p in pieces])
    tops_b = np.array([p[0].satisfied for p in pieces])
    if kind is QuantifierKind.EXISTS:
        robustness, satisfied = tops_r.max(), tops_b.any()
    else:
        robustness, satisfied = tops_r.min(), tops_b.all()
    win = _pick(kind, np.array([p[1] for p in pieces]), np.array([p[2] for p in pieces]))
    choices: tuple[Choice, ...] = pieces[win][0].choices
    return TraceSetResult(float(robustness), bool(satisfied), choices)


def split(n: int, pieces: int) -> list[range]:
    """``pieces`` contiguous, non-empty ranges covering ``0..n`` in order (fewer if ``n`` is smaller)."""
    pieces = max(1, min(n, pieces))
    bounds = [round(i * n / pieces) for i in range(pieces + 1)]
    return [range(a, b) for a, b in zip(bounds, bounds[1:])]


def trace_set_evaluator(client, pieces: int | None = None):
    """An ``evaluate_trace_set(prefix, body, traces)`` that runs on the cluster of ``client``.

    The outermost quantifier's traces are split into ``pieces`` contiguous ranges
    (default: two per worker thread); each piece is one task, with the whole trace set
    (sent to the workers once) for the inner quantifiers.
    """
    distributed = _import_distributed()

    def evaluate(prefix, body, traces) -> TraceSetResult:
        traces = np.asarray(traces, dtype=np.float64)
        n = traces.shape[0]
        if not prefix or 0 not in traces_used(body) or n == 1:
            # Nothing to split: the outermost quantifier's trace does not matter.
            return client.submit(evaluate_trace_set, prefix, body, traces, pure=False).result()
        k = pieces or 2 * max(1, sum(client.nthreads().values()))
        # hash=False: a key of its own, so that scattering the same traces again never meets the
        # previous copy being released (Dask then loses the data, or waits for ever).
        shared = client.scatter(traces, broadcast=True, hash=False)
        futures = [client.submit(_piece, prefix, body, shared, r.start, r.stop, pure=False) for r in split(n, k)]
        try:
            results = client.gather(futures)
        except Exception as e:  # noqa: BLE001 - whatever the cluster raises, the answer is unknown
            kind = "a Dask worker died" if isinstance(e, distributed.KilledWorker) else "the Dask cluster failed"
            raise ClusterLost(f"{kind} while monitoring the traces: {type(e).__name__}: {e}") from None
        return combine(prefix[0].kind, results)

    return evaluate
