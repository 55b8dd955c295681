"""The option schema (hypercheck/options.py): each option takes its bounds and refuses just past them,
with the message each place gives; the defaults and names that core.Options and Limits take from it.
"""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import pytest

from hypercheck import core
from hypercheck import options as O
from hypercheck.options import OPTIONS, Place, Reason
from hypercheck.solve.limits import Limits

ROOT = Path(__file__).resolve().parent.parent

# Per option: values it accepts at its bounds, and values just past them with the rule they break.
BOUNDS = {
    "time_limit": ([5e-324, 1e-9, 1e300, None], [(0, Reason.LOW), (-0.0, Reason.LOW), (-1e-9, Reason.LOW)]),
    "solve_time_limit": ([5e-324, 2.5, None], [(0.0, Reason.LOW), (-1, Reason.LOW)]),
    "node_limit": ([1, O.NODE_LIMIT_MAX, None], [(0, Reason.LOW), (O.NODE_LIMIT_MAX + 1, Reason.HIGH)]),
    "max_iterations": ([1, 10**12], [(0, Reason.LOW), (-1, Reason.LOW)]),
    "lin_iterations": ([1, 10**12], [(0, Reason.LOW)]),
    "mip_gap": ([0, 0.0, 1e-4, 1, 1.0], [(-1e-12, Reason.LOW), (1 + 1e-12, Reason.HIGH)]),
    "seed": ([0, O.SEED_MAX], [(-1, Reason.LOW), (O.SEED_MAX + 1, Reason.HIGH)]),
    "solver": (list(O.SOLVERS), [("gurobi", Reason.WORD), ("HiGHS", Reason.WORD), (None, Reason.WORD)]),
    "witness": (list(O.WITNESSES), [("non-vacuous", Reason.WORD), (1, Reason.WORD)]),
    "min_robustness": ([0, 0.0, 1e300], [(-1e-300, Reason.LOW)]),
    "confirm": (list(O.CONFIRMERS), [("on", Reason.WORD), ("", Reason.WORD)]),
    "max_size": ([1, 20_000_000, 10**15], [(0, Reason.LOW)]),
}


def test_every_option_has_its_bounds_here():
    assert set(BOUNDS) == set(OPTIONS)


@pytest.mark.parametrize("name", sorted(OPTIONS))
def test_each_option_takes_its_bounds_and_refuses_just_past_them(name):
    option = OPTIONS[name]
    good, bad = BOUNDS[name]
    for value in good:
        assert option.refusal(value) is None, (name, value)
    for value, reason in bad:
        assert option.refusal(value) is reason, (name, value)
    assert option.accepts(option.default)


@pytest.mark.parametrize("name", sorted(n for n, o in OPTIONS.items() if o.kind != "word"))
def test_numbers_of_the_wrong_type_are_refused(name):
    option = OPTIONS[name]
    for value in (True, False, "1", float("nan"), float("inf"), float("-inf")):
        assert option.refusal(value) is Reason.TYPE, (name, value)
    if option.kind == "int":  # a float is not an int, even a whole one: the places make ints of whole numbers
        assert option.refusal(3.0) is Reason.TYPE
    else:
        assert option.refusal(1) is None  # an int is a number


def test_none_is_a_value_only_of_the_options_that_may_be_unlimited():
    assert {n for n, o in OPTIONS.items() if o.refusal(None) is None} == {"time_limit", "solve_time_limit",
                                                                          "node_limit"}


# The messages, each place's own wording (the spec's is preceded by its position, a flag's by argparse's
# "argument --flag: "): pinned here as the checker, Limits and the command line have always said them.
MESSAGES = [
    ("seed", Place.SPEC, Reason.LOW, -1.0, "option seed must be at least 0, not -1"),
    ("seed", Place.SPEC, Reason.HIGH, 2.0**32, "option seed must be at most 4,294,967,295, not 4,294,967,296"),
    ("node_limit", Place.SPEC, Reason.HIGH, 1e30, "option node_limit must be at most 2,147,483,647, not 1e+30"),
    ("max_iterations", Place.SPEC, Reason.TYPE, 2.5, "option max_iterations must be a whole number, not 2.5"),
    ("max_size", Place.SPEC, Reason.LOW, 0.0, "option max_size must be at least 1, not 0"),
    ("time_limit", Place.SPEC, Reason.LOW, 0.0, "option time_limit must be positive"),
    ("min_robustness", Place.SPEC, Reason.LOW, -1.0, "option min_robustness must be non-negative"),
    ("mip_gap", Place.SPEC, Reason.LOW, -1.0, "option mip_gap must be non-negative"),
    ("mip_gap", Place.SPEC, Reason.HIGH, 5.0, "option mip_gap is a relative gap: at most 1 (1e-4 is 0.01%)"),
    ("solver", Place.SPEC, Reason.WORD, "gurobi", "option solver must be one of: highs, scipy"),
    ("witness", Place.SPEC, Reason.WORD, None, "option witness must be one of: any, nonvacuous"),
    ("time_limit", Place.LIMITS, Reason.LOW, 0, "time_limit must be a positive number of seconds, not 0"),
    ("solve_time_limit", Place.LIMITS, Reason.TYPE, "1",
     "solve_time_limit must be a positive number of seconds, not '1'"),
    ("min_robustness", Place.LIMITS, Reason.LOW, -1, "min_robustness must be a number of at least 0, not -1"),
    ("mip_gap", Place.LIMITS, Reason.HIGH, 5, "the MIP gap must be a relative gap between 0 and 1, not 5"),
    ("lin_iterations", Place.LIMITS, Reason.LOW, 0, "lin_iterations must be a whole number of at least 1, not 0"),
    ("node_limit", Place.LIMITS, Reason.HIGH, 2**31,
     "node_limit must be a whole number from 1 to 2,147,483,647 (HiGHS's largest), not 2147483648"),
    ("seed", Place.LIMITS, Reason.LOW, -1, "the seed must be a whole number of at least 0, not -1"),
    ("seed", Place.LIMITS, Reason.HIGH, 2**32,
     "the seed must be a whole number from 0 to 4,294,967,295, not 4294967296"),
    ("confirm", Place.LIMITS, Reason.WORD, "on", "confirm must be one of off, scip, not 'on'"),
    ("time_limit", Place.FLAG, Reason.TYPE, "x", "needs a positive number of seconds, not 'x'"),
    ("min_robustness", Place.FLAG, Reason.LOW, "-1", "needs a number of at least 0, not '-1'"),
    ("mip_gap", Place.FLAG, Reason.HIGH, "5", "needs a relative gap between 0 and 1 (1e-4 is 0.01%), not '5'"),
    ("max_size", Place.FLAG, Reason.TYPE, "2.5", "needs a whole number of at least 1, not '2.5'"),
    ("node_limit", Place.FLAG, Reason.LOW, "0", "needs a whole number of at least 1, not '0'"),
    ("node_limit", Place.FLAG, Reason.HIGH, "2147483648",
     "needs a whole number from 1 to 2,147,483,647 (HiGHS's largest), not '2147483648'"),
    ("seed", Place.FLAG, Reason.LOW, "-1", "needs a whole number from 0 to 4,294,967,295, not '-1'"),
    ("seed", Place.FLAG, Reason.TYPE, "x", "needs a whole number from 0 to 4,294,967,295, not 'x'"),
    ("seed", Place.FLAG, Reason.HIGH, "4294967296", "needs a whole number from 0 to 4,294,967,295, not '4294967296'"),
]


@pytest.mark.parametrize("name,place,reason,value,message", MESSAGES,
                         ids=[f"{m[0]}-{m[1].value}-{m[2].value}" for m in MESSAGES])
def test_each_place_words_a_refusal_as_it_always_has(name, place, reason, value, message):
    assert OPTIONS[name].message(place, reason, value) == message


def test_core_options_are_the_schemas_options_with_its_defaults():
    fields = dataclasses.fields(core.Options)
    assert [f.name for f in fields] == list(OPTIONS)
    assert {f.name: f.default for f in fields} == {n: o.default for n, o in OPTIONS.items()}


def test_limits_has_every_option_and_defaults_to_the_schemas():
    fields = {f.name: f for f in dataclasses.fields(Limits)}
    assert set(OPTIONS) <= set(fields)
    for name, option in OPTIONS.items():
        if fields[name].default is not dataclasses.MISSING:
            assert fields[name].default == option.default, name
    assert Limits.of(core.Options()) == Limits(**{n: o.default for n, o in OPTIONS.items()})


def test_the_word_options_and_their_words():
    assert O.WORD_OPTIONS == {"solver": O.SOLVERS, "witness": O.WITNESSES, "confirm": O.CONFIRMERS}
    assert core.SOLVERS is O.SOLVERS and core.WORD_OPTIONS is O.WORD_OPTIONS  # one object, named in core too


def test_the_falsify_commands_words_are_the_searchs():
    from hypercheck.solve import falsify
    from hypercheck.solve.backends import optimizers

    assert optimizers.OPTIMIZERS is O.OPTIMIZERS and falsify.INTERPOLATIONS is O.INTERPOLATIONS


def test_the_schema_imports_nothing_but_the_standard_library():
    # The command line builds its parser from it before anything else is loaded (tests/test_startup.py).
    tree = ast.parse((ROOT / "hypercheck" / "options.py").read_text())
    imported = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    imported |= {n.module.split(".")[0] for n in ast.walk(tree)
                 if isinstance(n, ast.ImportFrom) and n.module and not n.level}
    assert not any(isinstance(n, ast.ImportFrom) and n.level for n in ast.walk(tree))
    assert imported <= {"__future__", "math", "dataclasses", "enum", "typing"}, imported
