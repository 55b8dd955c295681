"""mypy passes on core/ and solve/ (issue 30): the configuration is pyproject.toml's [tool.mypy].

The full lane only: a cold mypy run takes some ten CPU seconds.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_mypy_passes_on_core_and_solve(tmp_path):
    if importlib.util.find_spec("mypy") is None:
        pytest.skip("mypy is not installed (it is in the 'test' extra: pip install -e '.[test]')")
    # From the repository root, so that mypy reads pyproject.toml (its files, its overrides);
    # the cache in a temporary directory, so that no run reuses another's results.
    run = subprocess.run([sys.executable, "-m", "mypy", "--cache-dir", str(tmp_path / "mypy-cache")],
                         cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, f"mypy failed (exit {run.returncode}):\n{run.stdout}{run.stderr}"
