"""Tests for the facade's own work around the stages (hypercheck.api): what api.monitor checks and reports."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hypercheck import api
from hypercheck.errors import InputDataError
from hypercheck.semantics.monitor import robustness, satisfaction

from test_simulate import bound_violations_loop
import lanes

SPEC = """system s
  state x in [-1, 1], y in [0, 2]
  input u in [-1, 1]
  next x = x + u
  next y = y
  init x = 0, y = 1
end
horizon {h}
formula {prefix} G[0, 3] (F[0, 2] (a.x >= 0.2) | a.y - a.x <= 1.5)
"""


@settings(max_examples=lanes.examples(100), deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["exists a.", "forall a."]), st.floats(0.0, 0.3))
def test_monitor_warnings_and_robustness_match_references(seed, prefix, p_out):
    rng = np.random.default_rng(seed)
    spec = api.loads(SPEC.format(h=9, prefix=prefix))
    n, T = int(rng.integers(1, 4)), int(rng.integers(6, 15))
    X = np.stack([rng.uniform(-0.99, 0.99, (n, T)), rng.uniform(0.01, 1.99, (n, T))], axis=-1)
    out_of_bounds = rng.random(X.shape) < p_out
    X[out_of_bounds] += rng.choice([-3.0, 3.0, 1.0 + 2e-7, 5e-8], size=int(out_of_bounds.sum()))
    out = api.monitor(spec, X)
    assert list(out.warnings) == bound_violations_loop(spec.system, X, labels=tuple(str(i) for i in range(n)))
    per_trace = [float(robustness(spec.body, [X[i][None]])[0, 0]) for i in range(n)]
    want = max(per_trace) if prefix == "exists a." else min(per_trace)
    assert out.robustness == want
    truth = [bool(satisfaction(spec.body, [X[i][None]])[0, 0]) for i in range(n)]
    assert out.satisfied == (any(truth) if prefix == "exists a." else all(truth))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_monitor_refuses_values_that_are_not_finite(bad):
    spec = api.loads(SPEC.format(h=9, prefix="exists a."))
    X = np.zeros((2, 12, 2))
    X[1, 7, 1] = bad
    with pytest.raises(InputDataError, match="not finite"):
        api.monitor(spec, X)
