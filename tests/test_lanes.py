"""The test lanes themselves: what the default lane keeps of a family, and the per-test CPU limit that fails it."""

from __future__ import annotations

from pathlib import Path

import pytest

import lanes

HERE = Path(__file__).resolve().parent


def test_a_family_keeps_a_tenth_drawn_from_the_seed(monkeypatch):
    monkeypatch.setenv("HYPERCHECK_TEST_LANE", "default")
    cases = list(range(300))
    monkeypatch.setenv("HYPERCHECK_TEST_SEED", "1")
    one = lanes.family(cases, "f")
    assert len(one) == 30 and len(set(one)) == 30 and set(one) <= set(cases)
    assert lanes.family(cases, "f") == one  # the same seed keeps the same cases
    assert lanes.family(cases, "g") != one  # two families draw apart
    monkeypatch.setenv("HYPERCHECK_TEST_SEED", "2")
    assert lanes.family(cases, "f") != one  # another seed meets other cases
    assert lanes.family([7, 8, 9], "f") in ([7], [8], [9])  # at least one case of a small family
    monkeypatch.setenv("HYPERCHECK_TEST_LANE", "full")
    assert lanes.family(cases, "f") == cases


def test_hypothesis_draws_a_twentieth_of_its_examples_in_the_default_lane(monkeypatch):
    monkeypatch.setenv("HYPERCHECK_TEST_LANE", "default")
    assert lanes.examples(400) == 20 and lanes.examples(40) == 10
    monkeypatch.setenv("HYPERCHECK_TEST_LANE", "full")
    assert lanes.examples(300) == 300


BURN = """
import time

def test_cheap():
    assert True

def test_burns_cpu():
    t = time.process_time()
    while time.process_time() - t < 2.5:
        pass
"""


@pytest.mark.slow
@pytest.mark.parametrize("full, machine", [(False, "reference"), (True, "reference"), (False, "100x slower")])
def test_a_test_over_the_cpu_limit_fails_the_default_lane_with_its_name(pytester, monkeypatch, full, machine):
    # The suite's own conftest and lanes, around a test that spends 2.5 CPU seconds: over the
    # limit on the reference machine (and on one up to 2.5x slower), under it on one 100x slower.
    monkeypatch.delenv("HYPERCHECK_TEST_LANE", raising=False)
    monkeypatch.delenv("HYPERCHECK_TEST_CPU_LIMIT", raising=False)
    lanes_text = (HERE / "lanes.py").read_text()
    if machine != "reference":
        lanes_text = lanes_text.replace(f"REFERENCE_CPU = {lanes.REFERENCE_CPU!r}",
                                        f"REFERENCE_CPU = {lanes.REFERENCE_CPU / 100!r}")
        assert lanes_text != (HERE / "lanes.py").read_text()
    pytester.makeconftest((HERE / "conftest.py").read_text())
    pytester.makepyfile(lanes=lanes_text, test_burn=BURN)
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", *(["--full"] if full else []))
    if full or machine != "reference":
        result.assert_outcomes(passed=2)
    else:
        result.assert_outcomes(passed=1, failed=1)
        result.stdout.fnmatch_lines(["*test_burn.py::test_burns_cpu took * CPU s, over the default lane's limit*"])


def test_the_slowdown_is_measured_against_the_reference_and_never_below_one():
    assert lanes.slowdown() >= 1.0
    assert 0.0 < lanes._workload() < 100 * lanes.REFERENCE_CPU
