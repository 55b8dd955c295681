"""Test-session settings: the two lanes (``lanes.py``).

Shared systems and brute-force machinery are in ``systems.py`` (imported by the tests that need them).
"""

from __future__ import annotations

import os
import random
import resource
import time

import lanes

pytest_plugins = ["pytester"]  # test_lanes.py runs a small suite under this conftest



def pytest_addoption(parser):
    parser.addoption("--full", action="store_true", default=False,
                     help="the full lane: every test, whole brute-force families on every backend, "
                          "every hypothesis example (tests/lanes.py)")


def pytest_configure(config):
    # Before any test module is imported: lanes.py reads these at collection. Subprocesses and
    # the runs test_lanes.py starts inherit them, so every process of a run thins its families alike.
    if config.getoption("--full"):
        os.environ["HYPERCHECK_TEST_LANE"] = "full"
    else:
        os.environ.setdefault("HYPERCHECK_TEST_LANE", "default")
    os.environ.setdefault("HYPERCHECK_TEST_SEED", str(random.SystemRandom().randrange(2**32)))


import pytest  # noqa: E402

from hypercheck.options import SOLVERS  # noqa: E402


def pytest_report_header(config):
    lane = "full" if lanes.full() else "default (python -m pytest -q --full for the full lane)"
    return [f"hypercheck test lane: {lane}; family seed HYPERCHECK_TEST_SEED={lanes.seed()}"]


def pytest_collection_modifyitems(config, items):
    """The default lane leaves out the tests marked slow, and runs the families on the first backend only."""
    if config.getoption("--full"):
        return
    keep, drop = [], []
    for item in items:
        params = getattr(getattr(item, "callspec", None), "params", {})
        if item.get_closest_marker("slow") is not None or (
                item.get_closest_marker("family") is not None and params.get("solver", SOLVERS[0]) != SOLVERS[0]):
            drop.append(item)
        else:
            keep.append(item)
    if drop:
        config.hook.pytest_deselected(items=drop)
        items[:] = keep


def _cpu() -> float:
    """CPU seconds of this process and of its children that have ended."""
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + kids.ru_utime + kids.ru_stime


_CPU = pytest.StashKey[float]()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_setup(item):
    item.stash[_CPU] = _cpu()
    yield


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """In the default lane, a test whose setup and call take more than TEST_CPU_LIMIT CPU seconds fails.

    CPU seconds, not wall: a loaded machine stretches wall time, not the work a test does.
    Module- and session-scoped fixtures are charged to the first test that uses them.
    """
    outcome = yield
    report = outcome.get_result()
    if call.when != "call" or _CPU not in item.stash:
        return
    spent = _cpu() - item.stash[_CPU]
    log = os.environ.get("HYPERCHECK_TEST_CPU_LOG")  # 'nodeid<TAB>CPU s' a line, for planning the lanes
    if log:
        with open(log, "a", encoding="utf-8") as f:
            f.write(f"{item.nodeid}\t{spent:.3f}\n")
    if item.config.getoption("--full") or report.failed:
        return
    if spent > lanes.TEST_CPU_LIMIT:
        # Over on this machine's clock: is it over on the reference machine's? A loaded machine
        # stretches CPU time too, so the limit is scaled by how slow the machine runs right now.
        slow = lanes.slowdown()
        if spent > lanes.TEST_CPU_LIMIT * slow:
            report.outcome = "failed"
            report.longrepr = (f"{item.nodeid} took {spent:.2f} CPU s, over the default lane's limit of "
                               f"{lanes.TEST_CPU_LIMIT:g} s per test (x{slow:.2f} for this machine's speed now):"
                               " make it cheaper, or mark it slow (the full lane runs it) — tests/lanes.py")


@pytest.fixture(params=SOLVERS)
def solver(request) -> str:
    """Each MILP backend in turn: exact tests must give the same verdicts and optima on every one."""
    return request.param
