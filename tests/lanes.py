"""The two test lanes (README, "Set up"): what the default lane runs of a family, and how much hypothesis draws.

* The **default lane** (``python -m pytest -q``) is the edit-test loop: every module, each
  brute-force family thinned to a seeded tenth of its cases on one backend, hypothesis at a
  twentieth of its examples (at least 10), and no test marked ``slow``.  A test that takes more than
  :data:`TEST_CPU_LIMIT` CPU seconds fails there with its name (``conftest.py``): seconds of the
  reference machine, so the limit is scaled by :func:`slowdown`, measured when a test goes over.
* The **full lane** (``python -m pytest -q --full``) runs everything: whole families on
  both backends, every hypothesis example, the slow end-to-end tests.

The tenth a family keeps is drawn from ``HYPERCHECK_TEST_SEED`` (a fresh seed at each run
unless it is set; the run's header prints it, so a failure can be replayed), so the default
lane meets cases it has not met before; the full lane meets them all.

``conftest.py`` sets ``HYPERCHECK_TEST_LANE`` and ``HYPERCHECK_TEST_SEED`` before any test
module is imported, so the families below are thinned at collection.
"""

from __future__ import annotations

import os
import random
import time
import zlib

# CPU seconds (the process's and its children's) one default-lane test may take; a slower
# machine can raise it for one run with HYPERCHECK_TEST_CPU_LIMIT.
TEST_CPU_LIMIT = float(os.environ.get("HYPERCHECK_TEST_CPU_LIMIT", "1.0"))
FAMILY_SHARE = 10  # the default lane keeps one case in this many of a family
EXAMPLE_SHARE = 20  # and draws this many times fewer hypothesis examples


def full() -> bool:
    """Whether this run is the full lane."""
    return os.environ.get("HYPERCHECK_TEST_LANE") == "full"


def seed() -> int:
    """The seed that picks the default lane's share of each family (printed in the run's header)."""
    return int(os.environ.get("HYPERCHECK_TEST_SEED", "0"))


def family(cases: list, name: str) -> list:
    """A brute-force family's cases: all of them in the full lane, a seeded tenth (at least one) otherwise.

    ``name`` keeps the draws of two families apart. The share is drawn per case from the seed and
    the case's id, so the same seed keeps the same cases whatever else changes.
    """
    if full() or not cases:
        return list(cases)
    rng = random.Random(seed() ^ zlib.crc32(name.encode()))
    keep = sorted(rng.sample(range(len(cases)), max(1, len(cases) // FAMILY_SHARE)))
    return [cases[i] for i in keep]


def examples(n: int) -> int:
    """Hypothesis examples for a property: ``n`` in the full lane, a twentieth (at least 10) otherwise."""
    return n if full() else max(10, n // EXAMPLE_SHARE)


# The CPU seconds of :func:`_workload` on the reference machine (2 cores, quiet but for one other
# process): what one "CPU second" of the limit means. A loaded or slower machine stretches CPU
# time too (shared cores and caches, lower clocks): 20 expression round trips took 0.5 CPU s
# alone and 1.1 s beside two other test runs.
REFERENCE_CPU = 0.040


def _workload() -> float:
    """CPU seconds of a fixed mix of interpreter and small-numpy work, like a test's."""
    import numpy as np

    t = time.process_time()
    d: dict[int, int] = {}
    acc = 0
    for i in range(180_000):
        d[i % 97] = d.get(i % 97, 0) + i
        acc += len(str(i))
    a = np.arange(64.0)
    for _ in range(9_000):
        a = np.maximum(a * 0.5, np.minimum(a, 3.0)) + 1.0
    return time.process_time() - t


def slowdown() -> float:
    """How much slower this machine runs now than the reference (at least 1), measured on the spot."""
    return max(1.0, min(_workload() for _ in range(3)) / REFERENCE_CPU)
