"""Fuzzing the front end: text generated from the grammar itself either loads or is bad input.

``api.loads`` must either return a spec or raise the project's error family,
never another exception (issue 13).  Most generated sentences fail the checker
(unknown names, no system); that is fine, the property is only that nothing
else escapes.  The seed is fixed, so a failure is reproducible.
"""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st
from hypothesis.extra.lark import from_lark

from hypercheck import api
from hypercheck.errors import HypercheckError
from hypercheck.lang.tables import build
import lanes

# Terminals whose regexes hypothesis would fill with arbitrary text: short, plausible values instead.
_EXPLICIT = {
    "NAME": st.sampled_from(["a", "b", "x", "y", "u", "pos", "R", "s", "d", "sin", "pi", "F", "G"]),
    "NUMBER": st.sampled_from(["0", "1", "2.5", "1e300", "1e-300", ".5", "10"]),
    "COMMENT": st.just("# c"),
}


@pytest.mark.slow
@seed(13)
@settings(max_examples=lanes.examples(300), deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much])
@given(from_lark(build(), explicit=_EXPLICIT))  # lark's analysis: it has the grammar hypothesis walks
def test_generated_sentences_load_or_raise_the_error_family(text):
    try:
        api.loads(text)
    except HypercheckError:
        pass
