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


def _check_doc():
    import importlib.util

    spec = importlib.util.spec_from_file_location("check_doc", ROOT / "docs/examples/check_doc.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_every_example_spec_says_what_solving_it_gives_and_why():
    # Example specs were only checked, never solved: one that no longer solved went unnoticed.
    doc = _check_doc()
    files = {f.name for f in (ROOT / "docs/examples").glob("*.hstl")}
    assert set(doc.SOLVES) | set(doc.EXPECTED_FAILURES) == files
    assert not set(doc.SOLVES) & set(doc.EXPECTED_FAILURES)
    assert all(len(entry[-1]) > 5 for entry in [*doc.SOLVES.values(), *doc.EXPECTED_FAILURES.values()])


@pytest.mark.slow
def test_an_example_that_does_not_solve_as_listed_fails_the_doc_check(monkeypatch):
    doc = _check_doc()
    f = ROOT / "docs/examples/until_seed.hstl"  # infeasible in the seed convention (docs/language.md)
    assert doc.solve_example(f) == []
    monkeypatch.setitem(doc.SOLVES, "until_seed.hstl", ("synth", 0, "a plan"))
    assert "synth gave exit 1, expected 0" in doc.solve_example(f)[0]
    monkeypatch.setitem(doc.SOLVES, "until_seed.hstl", ("verify", 1, "violated"))
    assert "SOLVES says verify, but the prefix is exists a." in doc.solve_example(f)[0]
    monkeypatch.delitem(doc.SOLVES, "until_seed.hstl")
    assert "not in SOLVES" in doc.solve_example(f)[0]
    monkeypatch.setitem(doc.EXPECTED_FAILURES, "until_seed.hstl", ("synth", "some error", "not yet supported"))
    assert "move it to SOLVES" in doc.solve_example(f)[0]
