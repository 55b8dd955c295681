"""The MILP's size, estimated before it is built (solve/size.py): a huge horizon is refused, not run out of memory."""

from __future__ import annotations

from pathlib import Path

import pytest

from hypercheck import api, cli
from hypercheck.core import QuantifierKind
from hypercheck.errors import SpecError, SpecErrors
from hypercheck.solve.size import model_size

ROOT = Path(__file__).resolve().parent.parent

SPEC = """system s
  state x in [0, 1]
  input u in [0, 1]
  next x = u
  init x = 0
end
horizon {h}
{extra}formula exists a. F[0, 1] (a.x >= 0.5)
"""


@pytest.mark.slow
@pytest.mark.parametrize("path", ["specs/stlpy/reach_avoid.hstl", "specs/paper/pre_opacity.hstl",
                                  "specs/examples/grid_walker.hstl"])
def test_the_estimate_is_a_lower_bound_of_the_milp_built(path):
    spec = api.load(ROOT / path)
    verb = api.synth if spec.prefix[0].kind is QuantifierKind.EXISTS else api.verify
    out = verb(spec, node_limit=2000, max_iterations=3)
    sizes = [s.size for s in out.solves if s.size]
    assert sizes, "no MILP was solved"
    built = max(sz["variables"] + sz["rows"] for sz in sizes)
    assert 0 < model_size(spec) <= built


def test_the_estimate_grows_with_the_horizon_and_the_first_blocks_traces():
    one = api.loads(SPEC.format(h=10, extra=""))
    two = api.loads(SPEC.format(h=10, extra="").replace("exists a.", "exists a, b.").replace(
        "(a.x >= 0.5)", "(a.x >= 0.5 & b.x >= 0.5)"))
    # per trace and step: one state and one input
    assert model_size(api.loads(SPEC.format(h=20, extra=""))) - model_size(one) == 20
    assert model_size(two) - model_size(one) >= 21  # a second trace: 11 + 10 more


@pytest.mark.parametrize("command", ["verify", "synth"])
def test_a_huge_horizon_is_refused_at_the_horizon_with_exit_2(tmp_path, capsys, command):
    p = tmp_path / "huge.hstl"
    p.write_text(SPEC.format(h=1_000_000_000_000, extra=""))
    rc = cli.main([command, str(p)])
    err = capsys.readouterr().err
    assert rc == 2
    head, line, caret, hint = err.strip("\n").split("\n")
    assert head.startswith(f"{p}:7:9: error: with horizon 1,000,000,000,000 the MILP would have at least"
                           " 2,000,000,000,00")
    assert "more than the limit of 20,000,000" in head
    assert line == "  horizon 1000000000000" and caret == "          ^" + "~" * 12
    assert "--max-size" in hint and "option max_size" in hint


def test_the_limit_can_be_raised_on_the_command_line_in_the_spec_and_in_the_api(tmp_path, capsys):
    p = tmp_path / "small.hstl"
    p.write_text(SPEC.format(h=50, extra=""))
    assert cli.main(["synth", str(p), "--max-size", "10"]) == 2
    assert "more than the limit of 10" in capsys.readouterr().err
    assert cli.main(["synth", str(p), "--max-size", "1000", "-q"]) == 0

    limited = api.loads(SPEC.format(h=50, extra="option max_size = 10\n"))
    assert limited.options.max_size == 10
    with pytest.raises(SpecError) as ei:
        api.synth(limited)
    assert ei.value.span is not None and ei.value.span.line == 7
    assert api.synth(limited, max_size=1000).status.value == "plan"


@pytest.mark.parametrize("value, message", [("0", "at least 1"), ("2.5", "whole number")])
def test_option_max_size_is_a_whole_number_of_at_least_one(value, message):
    with pytest.raises(SpecErrors) as ei:
        api.loads(SPEC.format(h=5, extra=f"option max_size = {value}\n"))
    assert message in ei.value.errors[0].message


def test_monitor_and_simulate_follow_the_data_not_the_horizon(tmp_path, capsys):
    # With a horizon of 10^12 they read and write only what the data has (no allocation by the horizon).
    p = tmp_path / "huge.hstl"
    p.write_text(SPEC.format(h=1_000_000_000_000, extra=""))
    traces = tmp_path / "t.csv"
    traces.write_text("trace,t,x\n0,0,0\n0,1,1\n0,2,1\n")
    inputs = tmp_path / "u.csv"
    inputs.write_text("trace,t,u\n0,0,1\n0,1,0\n")
    assert cli.main(["monitor", str(p), "--traces", str(traces), "-q"]) == 0
    assert cli.main(["simulate", str(p), "--inputs", str(inputs), "-q", "-o", str(tmp_path / "out.csv")]) == 0
    assert len((tmp_path / "out.csv").read_text().strip().split("\n")) == 4  # header and x[0..2]
