"""Test-session settings: the grammar cache goes to a temporary directory, never the user's own.

Shared systems and brute-force machinery are in ``systems.py`` (imported by the tests
that need them).
"""

from __future__ import annotations

import os
import shutil
import tempfile

_OWN_CACHE: list[str] = []


def pytest_configure(config):
    # Subprocesses the tests start inherit it, so every run in the session shares one cache.
    if "HYPERCHECK_CACHE_DIR" not in os.environ:
        path = tempfile.mkdtemp(prefix="hypercheck-test-cache-")
        os.chmod(path, 0o700)
        os.environ["HYPERCHECK_CACHE_DIR"] = path
        _OWN_CACHE.append(path)


def pytest_unconfigure(config):
    for path in _OWN_CACHE:
        shutil.rmtree(path, ignore_errors=True)
        if os.environ.get("HYPERCHECK_CACHE_DIR") == path:
            del os.environ["HYPERCHECK_CACHE_DIR"]


import pytest  # noqa: E402

from hypercheck.core import SOLVERS  # noqa: E402


@pytest.fixture(params=SOLVERS)
def solver(request) -> str:
    """Each MILP backend in turn: exact tests must give the same verdicts and optima on every one."""
    return request.param
