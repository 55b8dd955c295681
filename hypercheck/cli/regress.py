"""``hypercheck test``: run a folder of specs and compare each verdict with its ``expect`` clause.

Which command runs is decided by the expectation:

* ``sat``, ``unsat``, ``candidate`` -- ``synth`` (a validated plan, a proof that none
  exists, or a plan for which no counterexample was found but nothing is proved);
* ``holds``, ``violated`` -- ``verify``;
* ``unknown`` -- ``synth`` for an exists-prefixed formula, ``verify`` otherwise.

A spec without an ``expect`` clause (or without a formula) is listed as skipped.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

from .. import api
from ..core import QuantifierKind
from ..errors import HypercheckError, SolverError, UsageError
from ..present.results import SCHEMA
from ..solve.verdict import Expect, RunStatus, command_for, expect_word


class NoSpecs(HypercheckError):
    """The paths name no spec files."""


@dataclass(frozen=True)
class Result:
    path: str
    expected: Expect | None
    got: Expect | None  # the verdict in the expectation's vocabulary
    command: str | None
    status: RunStatus
    seconds: float
    message: str = ""

    @property
    def passed(self) -> bool:
        return self.status.passed


def collect(paths) -> list[str]:
    """Every ``.hstl`` file under the paths, in a stable order (files named directly are kept)."""
    out: list[str] = []
    for p in map(Path, paths):
        if p.is_dir():
            out += sorted(str(f) for f in p.rglob("*.hstl"))
        elif p.is_file():
            out.append(str(p))
        else:
            raise NoSpecs(f"no such file or folder: {p}")
    if not out:
        raise NoSpecs("no .hstl spec files under " + ", ".join(map(str, paths)))
    return list(dict.fromkeys(out))


def run_one(path: str, time_limit: float | None = None) -> Result:
    """Run one spec as its expectation asks; never raises for a bad spec (that is an 'error' row)."""
    t0 = time.perf_counter()
    expected = command = None
    try:
        spec = api.load(path)
        expected = spec.expect
        if expected is None or spec.body is None:
            why = "no 'expect' clause" if expected is None else "no formula"
            return Result(path, expected, None, None, RunStatus.SKIPPED, time.perf_counter() - t0, why)
        exists_first = spec.prefix[0].kind is QuantifierKind.EXISTS
        command = command_for(expected, exists_first)
        if command == "synth":
            if not exists_first:
                raise api.UnsupportedSpec(f"'expect {expected}' asks for synth, but the formula starts with"
                                          " 'forall'; expect holds or violated instead")
            out = api.synth(spec, time_limit=time_limit)
            got = expect_word(out.status, out.certainty, out.inputs is not None)
        else:
            out = api.verify(spec, time_limit=time_limit)
            got = Expect(out.verdict.value)
        status = RunStatus.PASS if got == expected else RunStatus.FAIL
        return Result(path, expected, got, command, status, time.perf_counter() - t0, out.message)
    except SolverError as e:  # the solver failed: no verdict, and not a fault of the spec
        return Result(path, expected, None, command, RunStatus.ERROR, time.perf_counter() - t0,
                      f"unknown: the solver failed: {e.message}")
    except HypercheckError as e:
        try:  # the quoted lines, read the way load read them (a FIFO, a device, bad UTF-8: none)
            source = api.read_spec_text(path)
        except HypercheckError:
            source = None
        return Result(path, expected, None, command, RunStatus.ERROR, time.perf_counter() - t0, e.render(path, source))
    except Exception as e:  # noqa: BLE001 - one broken spec must not stop the others
        return Result(path, expected, None, command, RunStatus.ERROR, time.perf_counter() - t0,
                      f"internal error: {type(e).__name__}: {e}")


def run_all(files: list[str], jobs: int = 1, time_limit: float | None = None,
            on_result: Callable[[Result], None] | None = None) -> list[Result]:
    """Results in the order of ``files``; ``jobs`` > 1 runs them in that many worker processes."""
    results: dict[str, Result] = {}
    if jobs <= 1 or len(files) <= 1:
        for f in files:
            results[f] = run_one(f, time_limit)
            if on_result:
                on_result(results[f])
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed
        from concurrent.futures.process import BrokenProcessPool

        if getattr(mp.current_process(), "_inheriting", False):
            # A worker re-importing a script that calls run_all without the main guard: leave
            # quietly (multiprocessing would print a traceback in every worker); the parent sees
            # its pool broken and says why, once.
            raise SystemExit(1)

        # 'spawn': workers start clean (no copy of this process's threads or solver state).
        try:
            with ProcessPoolExecutor(max_workers=min(jobs, len(files)), mp_context=mp.get_context("spawn")) as pool:
                futures = {pool.submit(run_one, f, time_limit): f for f in files}
                for fut in as_completed(futures):
                    r = fut.result()
                    results[futures[fut]] = r
                    if on_result:
                        on_result(r)
        except BrokenProcessPool:
            raise UsageError("the worker processes of run_all(jobs > 1) could not start. Python starts them by"
                             " importing the calling script again, so a script must call run_all under"
                             " 'if __name__ == \"__main__\":' (or use jobs=1)") from None
    return [results[f] for f in files]


def regression_document(results: list[Result]) -> dict:
    counts = {s: sum(r.status is s for r in results) for s in RunStatus}
    return {"schema": SCHEMA, "command": "test", "passed": all(r.passed for r in results),
            "counts": {s.value.lower(): n for s, n in counts.items()},
            "seconds": sum(r.seconds for r in results),
            "results": [{**asdict(r), "status": r.status.lower()} for r in results]}
