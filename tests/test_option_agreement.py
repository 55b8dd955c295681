"""The checker, Limits and the command line agree on every option: each is fed the values at and just
past the option's bounds through its own entry point (a spec's ``option`` line, ``Limits``, the flag
of every subcommand that has one), and each accepts exactly what the schema accepts, with the same
value, and refuses the rest with the schema's message for that place.
"""

from __future__ import annotations

import argparse
import dataclasses

import pytest

from hypercheck import api, core
from hypercheck.cli import commands as K
from hypercheck.errors import SpecErrors, UsageError
from hypercheck.options import OPTIONS, Option, Place
from hypercheck.solve.limits import Limits

SPEC = """system s
  state x in [0, 1]
  input u in [0, 1]
  next x = x
  init x = 0
end
horizon 1
formula exists a. a.x >= 0
"""


def boundary_values(option: Option) -> list:
    """The values at and just past ``option``'s bounds (and one well inside), from the schema's own bounds."""
    if option.kind == "word":
        return [*option.words, option.words[0].upper(), option.words[0] + "x", "nope"]
    if option.kind == "int":
        assert option.lo is not None
        lo = int(option.lo)
        values = [lo - 1, lo, lo + 1, 1000]
        if option.hi is not None:
            values += [int(option.hi) - 1, int(option.hi), int(option.hi) + 1]
        return values
    assert option.lo is not None
    values = [option.lo - 1e-12, option.lo, option.lo + 1e-12, option.lo + 0.5, 1e6]
    if option.hi is not None:
        values += [option.hi, option.hi + 1e-12, option.hi + 1]
    return values


def spelled(value) -> str:
    """``value`` as a spec and a command line write it (a float's repr reads back to the same float)."""
    return value if isinstance(value, str) else repr(value)


def spec_result(name: str, value) -> tuple[bool, object]:
    """(accepted, the option's value or the error's message) from a spec's ``option`` line."""
    try:
        spec = api.loads(SPEC + f"option {name} = {spelled(value)}\n", "x.hstl")
    except SpecErrors as e:
        assert len(e.errors) == 1 and e.errors[0].span is not None and e.errors[0].span.line == 9, e.errors
        return False, e.errors[0].message
    return True, getattr(spec.options, name)


def limits_result(name: str, value) -> tuple[bool, object]:
    try:
        limits = dataclasses.replace(Limits.of(core.Options()), **{name: value})
    except UsageError as e:
        return False, e.message
    return True, getattr(limits, name)


def flag_actions(flag: str) -> list[tuple[str, argparse.Action]]:
    """(subcommand, the flag's action) for every subcommand that takes ``flag``."""
    out = []
    for command in K._SUBCOMMANDS:
        parser = K._parser(command)
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[command]
        out += [(command, a) for a in sub._actions if flag in a.option_strings]
    return out


def flag_result(command: str, action: argparse.Action, flag: str, text: str, capsys) -> tuple[bool, object]:
    args = [command] if command == "test" else [command, "x.hstl"]
    capsys.readouterr()
    try:
        parsed = K._parser(command).parse_args([*args, f"{flag}={text}"])
    except SystemExit as e:
        assert e.code == K.EXIT_BAD_INPUT
        return False, capsys.readouterr().err
    return True, getattr(parsed, action.dest)


@pytest.mark.parametrize("name", list(OPTIONS))
def test_the_checker_limits_and_the_command_line_agree_on_the_bounds(name, capsys):
    option = OPTIONS[name]
    actions = flag_actions(option.flag) if option.flag else []
    assert (option.flag is None) == (not actions), f"option {name}: its flag {option.flag} is on no subcommand"
    for value in boundary_values(option):
        reason = option.refusal(value)
        # The spec evaluates a constant to a float, and makes a whole one an int for an int option.
        spec_value = value if isinstance(value, str) else float(value)
        ok, got = spec_result(name, value)
        assert ok == (reason is None), (name, value, got)
        if ok:
            assert got == value and type(got) is type(value if option.kind != "float" else spec_value)
        else:
            assert reason is not None and got == option.message(Place.SPEC, reason, spec_value)
        ok, got = limits_result(name, value)
        assert ok == (reason is None), (name, value, got)
        assert got == (value if ok else option.message(Place.LIMITS, reason, value)), (name, value)
        for command, action in actions:
            ok, got = flag_result(command, action, option.flag, spelled(value), capsys)
            assert ok == (reason is None), (command, name, value, got)
            if ok:
                assert got == value, (command, name, value)
            elif option.kind == "word":  # argparse's choices word the refusal of a word
                assert f"invalid choice: '{spelled(value)}'" in str(got), got
            else:
                assert f"argument {option.flag}: {option.message(Place.FLAG, reason, spelled(value))}" in str(got)


def test_the_flags_that_take_no_value_set_words_of_their_options():
    # --confirm and --non-vacuous set confirm and witness without a value: theirs are the schema's words.
    [(_, confirm)] = flag_actions("--confirm")[:1]
    assert confirm.const in OPTIONS["confirm"].words and confirm.const != OPTIONS["confirm"].default
    assert flag_actions("--non-vacuous") and "nonvacuous" in OPTIONS["witness"].words
    assert dataclasses.replace(Limits.of(core.Options()), witness="nonvacuous").witness == "nonvacuous"


@pytest.mark.parametrize("word", ["any", "all"])
def test_a_keyword_of_the_language_is_an_option_word_like_any_other(word):
    # 'any' and 'all' open an expansion ('any r in [...]: ...'); after 'option name =' they are words:
    # 'any' is witness's default, 'all' is refused by the checker with the words it takes, not by the parser.
    ok, got = spec_result("witness", word)
    if word in OPTIONS["witness"].words:
        assert ok and got == word
    else:
        assert not ok and got == "option witness must be one of: any, nonvacuous"


def test_the_falsify_command_the_api_and_the_engine_start_from_the_same_search():
    import inspect

    from hypercheck.solve import engine

    api_defaults = {k: p.default for k, p in inspect.signature(api.falsify).parameters.items()
                    if p.default is not inspect.Parameter.empty}
    engine_defaults = {k: p.default for k, p in inspect.signature(engine.falsification).parameters.items()
                       if p.default is not inspect.Parameter.empty}
    for name, flag in [("budget", "--budget"), ("optimizer", "--optimizer"), ("control_points", "--control-points"),
                       ("interpolation", "--interpolation"), ("jobs", "--jobs")]:
        (action,) = [a for command, a in flag_actions(flag) if command == "falsify"]
        assert action.default == api_defaults[name] == engine_defaults[name], name
