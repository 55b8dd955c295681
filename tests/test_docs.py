"""The language reference's examples are real: every example spec checks and every quoted output is current."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_language_reference_examples_are_current():
    out = subprocess.run([sys.executable, str(ROOT / "docs/examples/check_doc.py")], capture_output=True, text=True,
                         cwd=ROOT)
    assert out.returncode == 0, out.stdout + out.stderr
    assert out.stdout.strip().endswith(": ok")
