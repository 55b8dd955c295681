"""The command line: check, monitor and simulate end to end, exit codes and JSON."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hypercheck.cli import main
from hypercheck.traceio import SignalSet, read_signals, write_signals

ROOT = Path(__file__).resolve().parent.parent
EX = ROOT / "specs" / "examples"
WALKER = EX / "grid_walker.hstl"


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_check_prints_a_summary(capsys):
    code, out, err = run(capsys, "check", ROOT / "specs/paper/pre_opacity.hstl")
    assert code == 0 and err == ""
    assert "exists a. exists b." in out and "formula depth  41 steps" in out


def test_check_json(capsys):
    code, out, _ = run(capsys, "check", ROOT / "specs/paper/distinguishability.hstl", "--json")
    doc = json.loads(out)
    assert code == 0 and doc["command"] == "check" and doc["verdict"] == "ok" and doc["system"] == "unicycle"
    summary = doc["summary"]
    assert summary["formula"]["prefix"] == "exists a. forall b." and summary["formula"]["alternations"] == 1
    assert summary["system"]["states"][2] == {"name": "th", "bounds": [-np.pi, np.pi]}


def test_check_every_shipped_spec(capsys):
    for path in sorted((ROOT / "specs").rglob("*.hstl")):
        code, _, err = run(capsys, "check", path, "-q")
        assert code == 0, (path, err)


def test_monitor_holds_and_names_the_traces(capsys):
    code, out, err = run(capsys, "monitor", WALKER, "--traces", EX / "walker_traces.csv", "--json")
    doc = json.loads(out)
    assert code == 0, err
    assert doc["verdict"] == "holds" and doc["certainty"] == "exact"
    assert [c["variable"] for c in doc["choices"]] == ["a", "b"]
    assert doc["choices"][1] == {"quantifier": "exists", "variable": "b", "trace": "up", "role": "witness"}


def test_monitor_violated_exits_1(capsys, tmp_path):
    # Without the trace that reaches 3, 'exists b. F[0,6] b.x >= 3' fails.
    sig = read_signals(EX / "walker_traces.csv", ("x",), "traces")
    keep = [i for i, t in enumerate(sig.ids) if t != "up"]
    path = tmp_path / "two.csv"
    write_signals(path, SignalSet(tuple(sig.ids[i] for i in keep), sig.columns, sig.values[keep]))
    code, out, _ = run(capsys, "monitor", WALKER, "--traces", path)
    assert code == 1 and "violated" in out


def _all_walker_runs(tmp_path) -> Path:
    """Every input sequence of the walker (3^6 of them), written as an inputs file."""
    seqs = np.array(list(itertools.product([-1.0, 0.0, 1.0], repeat=6)))[:, :, None]
    path = tmp_path / "all_inputs.npz"
    np.savez(path, inputs=seqs)
    return path


def test_simulate_then_monitor_the_whole_system(capsys, tmp_path):
    # The walker's input set is finite: simulating every input sequence gives the
    # system's whole trace set, so monitoring it decides the formula on the system.
    inputs = _all_walker_runs(tmp_path)
    traces = tmp_path / "all_traces.npz"
    code, _, err = run(capsys, "simulate", WALKER, "--inputs", inputs, "-o", traces, "-q")
    assert code == 0, err
    with np.load(traces) as z:
        assert z["traces"].shape == (729, 7, 1)
        # Independent check of the rollouts: x[t] is the running sum of the steps.
        seqs = np.load(inputs)["inputs"]
        assert np.array_equal(z["traces"][:, 1:, 0], np.cumsum(seqs[:, :, 0], axis=1))
    code, out, _ = run(capsys, "monitor", WALKER, "--traces", traces, "--json")
    assert code == 0 and json.loads(out)["verdict"] == "holds"


def test_simulate_writes_csv_with_inputs(capsys, tmp_path):
    out_path = tmp_path / "up.csv"
    code, out, _ = run(capsys, "simulate", WALKER, "--inputs", EX / "walker_inputs.csv", "-o", out_path)
    assert code == 0 and "wrote" in out
    lines = out_path.read_text().splitlines()
    assert lines[0] == "trace,t,x,step"
    assert [float(line.split(",")[2]) for line in lines[1:]] == [0, 1, 2, 3, 3, 2, 1]


def test_simulate_to_json_writes_the_document_monitor_reads(capsys, tmp_path):
    """-o x.json wrote CSV under that name, which monitor then refused as 'not valid JSON'."""
    doc = tmp_path / "up.json"
    code, _, err = run(capsys, "simulate", WALKER, "--inputs", EX / "walker_inputs.csv", "-o", doc, "-q")
    assert code == 0, err
    written = json.loads(doc.read_text())
    assert written["command"] == "simulate"
    code, out, _ = run(capsys, "monitor", WALKER, "--traces", doc, "--json")
    csv_path = tmp_path / "up.csv"
    run(capsys, "simulate", WALKER, "--inputs", EX / "walker_inputs.csv", "-o", csv_path, "-q")
    code2, out2, _ = run(capsys, "monitor", WALKER, "--traces", csv_path, "--json")
    assert code == code2 and json.loads(out)["robustness"] == json.loads(out2)["robustness"]


def test_simulate_with_initial_states(capsys, tmp_path):
    spec = EX / "double_integrator.hstl"
    inputs = tmp_path / "u.csv"
    inputs.write_text("trace,t,a\n" + "".join(f"k,{t},1\n" for t in range(20)))
    x0 = tmp_path / "x0.csv"
    x0.write_text("trace,t,p,v\nk,0,0.5,0\n")
    code, out, err = run(capsys, "simulate", spec, "--inputs", inputs, "--x0", x0, "--json")
    assert code == 0, err
    p = np.array(json.loads(out)["traces"]["k"]["states"])[:, 0]
    # constant unit acceleration from rest, sampled exactly: p(t) = 0.5 + (0.5 t)^2 / 2
    t = np.arange(21) * 0.5
    assert p == pytest.approx(0.5 + t**2 / 2)


def test_simulate_needs_initial_states_for_an_initial_set(capsys, tmp_path):
    inputs = tmp_path / "u.csv"
    inputs.write_text("trace,t,a\n" + "".join(f"k,{t},0\n" for t in range(20)))
    code, _, err = run(capsys, "simulate", EX / "double_integrator.hstl", "--inputs", inputs)
    assert code == 2 and "--x0" in err


def test_missing_spec_file(capsys, tmp_path):
    code, out, err = run(capsys, "check", tmp_path / "nope.hstl")
    assert code == 2 and out == ""
    assert err.startswith(f"{tmp_path / 'nope.hstl'}: error: cannot read spec file")


def test_usage_errors_exit_2(capsys):
    with pytest.raises(SystemExit) as ei:
        main(["monitor", str(WALKER)])
    assert ei.value.code == 2
    assert "--traces" in capsys.readouterr().err


def test_module_entry_point_and_version():
    out = subprocess.run([sys.executable, "-m", "hypercheck", "--version"], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.startswith("hypercheck ")
    bad = subprocess.run([sys.executable, "-m", "hypercheck", "check", str(ROOT / "tests/test_cli.py")],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr and ": error: " in bad.stderr


def test_monitor_flags_a_verdict_without_margin(capsys, tmp_path):
    # Every walker trace starts at x = 0, so 'a.x >= 0' holds with robustness exactly 0.
    spec = tmp_path / "edge.hstl"
    spec.write_text(WALKER.read_text().split("region TWO")[0] + "formula forall a. a.x >= 0\n")
    code, out, _ = run(capsys, "monitor", spec, "--traces", EX / "walker_traces.csv", "--json")
    doc = json.loads(out)
    assert code == 0 and doc["verdict"] == "holds" and doc["robustness"] == 0 and doc["robust"] is False
    code, out, _ = run(capsys, "monitor", spec, "--traces", EX / "walker_traces.csv")
    assert "rests on a boundary case" in out


# ------------------------------------------------------------------ result documents as trace files

STEPPER = """
system walker
  state x in [-5, 5]
  input step in {-1, 0, 1}
  next x = x + step
  init x = 0
end
horizon 4
"""


def _spec(tmp_path, formula: str, name: str = "s.hstl") -> Path:
    f = tmp_path / name
    f.write_text(STEPPER + f"formula {formula}\n")
    return f


def test_a_synth_plan_json_is_read_by_monitor_and_simulate(capsys, tmp_path):
    # monitor --traces plan.json and simulate --inputs plan.json read the document as CSV and failed.
    spec = _spec(tmp_path, "exists a, b. F[0, 4] (a.x >= 2.5) & G[1, 4] (b.x <= -0.5)")
    plan = tmp_path / "plan.json"
    assert run(capsys, "synth", "-q", spec, "--out", plan)[0] == 0
    doc = json.loads(plan.read_text())
    code, out, err = run(capsys, "monitor", spec, "--traces", plan, "--json")
    assert code == 0 and json.loads(out)["verdict"] == "holds" and json.loads(out)["trace_count"] == 2, err
    sig = read_signals(plan, ("x",), "traces")
    assert sig.ids == ("a", "b") and sig.values[:, :, 0].tolist() == [[r[0] for r in doc["traces"][n]["states"]]
                                                                       for n in ("a", "b")]
    code, out, err = run(capsys, "simulate", spec, "--inputs", plan, "--json")
    assert code == 0, err
    sim = json.loads(out)
    assert list(sim["traces"]) == ["a", "b"] and sim["command"] == "simulate"
    for n in ("a", "b"):
        u = np.array(doc["traces"][n]["inputs"])[:, 0]
        # next x = x + step from x = 0: the states are the running sums of the steps.
        assert sim["traces"][n]["states"] == [[v] for v in np.concatenate([[0.0], np.cumsum(u)])]
        assert sim["traces"][n]["inputs"] == doc["traces"][n]["inputs"]
    # The simulate document is a trace file too.
    again = tmp_path / "sim.json"
    again.write_text(out)
    assert run(capsys, "monitor", "-q", spec, "--traces", again)[0] == 0


def test_a_verify_counterexample_json_is_violated_by_monitor(capsys, tmp_path):
    spec = _spec(tmp_path, "forall a. G[0, 4] (a.x <= 2.5)")
    cex = tmp_path / "cex.json"
    assert run(capsys, "verify", "-q", spec, "--out", cex)[0] == 1
    sig = read_signals(cex, ("x",), "traces")
    assert sig.ids == ("a",) and sig.values[0, :, 0].max() >= 3  # x above 2.5 is a whole number
    code, out, _ = run(capsys, "monitor", spec, "--traces", cex, "--json")
    assert code == 1 and json.loads(out)["verdict"] == "violated" and json.loads(out)["robustness"] <= -0.5


def test_candidate_traces_of_a_document_are_read_as_traces(tmp_path, capsys):
    spec = _spec(tmp_path, "exists a. F[0, 4] (a.x >= 2.5)")
    plan = tmp_path / "plan.json"
    assert run(capsys, "synth", "-q", spec, "--out", plan)[0] == 0
    doc = json.loads(plan.read_text())
    doc["traces"]["a"]["role"] = "candidate"  # what an undecided run writes
    plan.write_text(json.dumps(doc))
    sig = read_signals(plan, ("x",), "traces")
    assert sig.ids == ("a",) and sig.values[0].tolist() == doc["traces"]["a"]["states"]
    assert read_signals(plan, ("step",), "inputs").values[0].tolist() == doc["traces"]["a"]["inputs"]


def test_a_json_that_is_not_a_trace_document_is_bad_input(capsys, tmp_path):
    spec = _spec(tmp_path, "forall a. G[0, 4] (a.x <= 2.5)")
    infeasible = _spec(tmp_path, "exists a. G[4, 4] (a.x >= 4.5)", "inf.hstl")
    bad = tmp_path / "bad.json"

    def refused(text: str, *extra) -> str:
        bad.write_text(text)
        code, out, err = run(capsys, "monitor", spec, "--traces", bad, *extra)
        assert code == 2 and "Traceback" not in err, err
        return err

    assert f"{bad}:3:1: error: the traces file is not valid JSON" in refused('{"schema":\n "hypercheck-result/1",\n')
    assert "not a hypercheck result document" in refused("[1, 2]")
    assert "this version reads 'hypercheck-result/1'" in refused('{"schema": "hypercheck-result/9", "traces": {}}')
    monitor_doc = run(capsys, "monitor", "--json", spec, "--traces", EX / "walker_traces.csv")[1]
    assert "the monitor document holds no traces" in refused(monitor_doc)
    error_doc = run(capsys, "synth", "--json", tmp_path / "missing.hstl")[1]
    assert "reports an error (exit 2) of the synth command" in refused(error_doc)
    none_doc = run(capsys, "synth", "--json", infeasible)[1]
    assert "the synth document has no traces (verdict infeasible)" in refused(none_doc)
    other = json.loads(run(capsys, "verify", "--json", spec)[1])
    other["states"] = ["y"]
    assert "the document's states are y: it has no column(s) x" in refused(json.dumps(other))
    other["states"] = ["x"]
    other["traces"]["a"]["states"][1] = [None]  # a value that was not finite
    assert "is not finite" in refused(json.dumps(other))


# ---------------------------------------------------------------------------- output files (issue 15)

TINY = """system s
  state x in [0, 1]
  input u in [0, 1]
  next x = u
  init x = 0
end
horizon 2
formula exists a. F[0, 2] (a.x >= 0.5)
"""


@pytest.fixture
def tiny(tmp_path):
    spec = tmp_path / "tiny.hstl"
    spec.write_text(TINY, encoding="utf-8")
    return spec


@pytest.fixture
def no_solving(monkeypatch):
    """synth and verify fail the test if called: a destination must be refused before any solving."""
    from hypercheck import api

    def refuse(*_a, **_k):
        raise AssertionError("the solve started before the destination was checked")

    monkeypatch.setattr(api, "synth", refuse)
    monkeypatch.setattr(api, "verify", refuse)


def _bad_destinations(tmp_path: Path, suffix: str = ".csv") -> dict[str, tuple[Path, str]]:
    (tmp_path / f"adir{suffix}").mkdir()
    (tmp_path / "afile").write_text("x")
    return {
        "missing directory": (tmp_path / "nope" / "deeper" / f"out{suffix}",
                              f"directory {tmp_path / 'nope'} does not exist"),
        "a directory": (tmp_path / f"adir{suffix}", "it is a directory"),
        "a file as directory": (tmp_path / "afile" / f"out{suffix}", f"{tmp_path / 'afile'} is not a directory"),
    }


@pytest.mark.parametrize("kind", ["missing directory", "a directory", "a file as directory"])
@pytest.mark.parametrize("command,option", [("synth", "--out"), ("verify", "--out"), ("synth", "--plot"),
                                            ("verify", "--plot")])
def test_a_bad_destination_is_refused_before_solving(command, option, kind, capsys, tmp_path, tiny, no_solving):
    path, why = _bad_destinations(tmp_path, ".png" if option == "--plot" else ".csv")[kind]
    code, out, err = run(capsys, command, tiny, option, path)
    assert code == 2 and out == "", err
    assert err.startswith(f"{path}: error: cannot write the {option} file: {why}"), err
    assert "Traceback" not in err


@pytest.mark.parametrize("kind", ["missing directory", "a directory", "a file as directory"])
def test_a_bad_simulate_output_is_refused(kind, capsys, tmp_path):
    path, why = _bad_destinations(tmp_path)[kind]
    code, out, err = run(capsys, "simulate", WALKER, "--inputs", EX / "walker_inputs.csv", "-o", path)
    assert code == 2 and out == "", err
    assert err.startswith(f"{path}: error: cannot write the -o file: {why}"), err


def test_a_bad_monitor_plot_is_refused(capsys, tmp_path):
    path = tmp_path / "nope" / "p.png"
    code, out, err = run(capsys, "monitor", WALKER, "--traces", EX / "walker_traces.csv", "--plot", path)
    assert code == 2 and out == "", err
    assert err.startswith(f"{path}: error: cannot write the --plot file: directory {path.parent} does not exist")


@pytest.mark.parametrize("value", ["-1.7e308", "1e308"])
def test_values_no_axes_can_span_are_refused_by_the_plot(value, capsys, tmp_path):
    """matplotlib's axis arithmetic overflowed on them: an internal error, or a leaked overflow warning."""
    rows = (EX / "walker_traces.csv").read_text().splitlines()
    rows[4] = ",".join(rows[4].split(",")[:2] + [value])
    traces = tmp_path / "t.csv"
    traces.write_text("\n".join(rows) + "\n")
    picture = tmp_path / "p.png"
    code, out, err = run(capsys, "monitor", WALKER, "--traces", traces, "--plot", picture)
    assert code == 2 and not picture.exists(), err
    assert err.startswith(f"{picture}: error: cannot plot: a plotted value reaches "), err
    assert "Warning" not in err and "internal error" not in err, err


def test_a_data_files_error_names_that_file_in_json(capsys, tmp_path):
    bad = tmp_path / "t.csv"
    bad.write_text("trace,t,x\nup,0,zero\n")
    code, out, err = run(capsys, "monitor", WALKER, "--traces", bad, "--json")
    (entry,) = json.loads(out)["errors"]
    assert code == 2 and entry["path"] == str(bad) and entry["line"] == 2, entry


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs /proc, where no file can be created")
def test_a_directory_where_no_file_can_be_made_is_refused(capsys, tiny, no_solving):
    """The directory is tried for real (a file made and removed), so this holds even for root."""
    code, out, err = run(capsys, "synth", tiny, "--out", "/proc/hypercheck-plan.csv")
    assert code == 2 and out == "", err
    assert err.startswith("/proc/hypercheck-plan.csv: error: cannot write the --out file: cannot create a file"
                          " in /proc"), err


def _device(tmp_path: Path, name: str, minor: int) -> Path:
    """A character device like /dev/null (minor 3) or /dev/full (minor 7), made in tmp_path (root only)."""
    import os
    import stat

    p = tmp_path / name
    try:
        os.mknod(p, 0o666 | stat.S_IFCHR, os.makedev(1, minor))
    except (PermissionError, AttributeError, OSError):
        pytest.skip("cannot make a device node here")
    return p


def test_a_full_device_is_a_clear_error_and_stays_a_device(capsys, tmp_path, tiny):
    """A write that fails (no space) is bad input naming the path; the device is not replaced by a file."""
    import stat

    full = _device(tmp_path, "full", 7)
    code, out, err = run(capsys, "synth", tiny, "--out", full)
    assert code == 2 and out == "", err
    assert err.startswith(f"{full}: error: cannot write the file: No space left on device"), err
    assert "Traceback" not in err and "internal error" not in err
    assert stat.S_ISCHR(full.stat().st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["full", "tiny.hstl"]  # no temporary file left


def test_a_null_device_is_written_in_place(capsys, tmp_path):
    """`-o /dev/null` discards the output; replacing it atomically would put a regular file where it was."""
    import stat

    null = _device(tmp_path, "null", 3)
    code, out, err = run(capsys, "simulate", WALKER, "--inputs", EX / "walker_inputs.csv", "-o", null)
    assert code == 0, err
    assert stat.S_ISCHR(null.stat().st_mode)


def test_out_naming_the_spec_is_refused(capsys, tmp_path, tiny, no_solving):
    link = tmp_path / "link.hstl"
    link.symlink_to(tiny)
    for target in (tiny, tmp_path / "." / "tiny.hstl", link):
        code, out, err = run(capsys, "synth", tiny, "--out", target)
        assert code == 2 and out == "", err
        assert err.startswith(f"{target}: error: --out names a file this run reads ({tiny})"), err
    assert tiny.read_text(encoding="utf-8") == TINY


def test_out_and_plot_naming_one_file_are_refused(capsys, tmp_path, tiny, no_solving):
    (tmp_path / "sub").mkdir()
    for other in (tmp_path / "x.png", tmp_path / "sub" / ".." / "x.png"):
        code, out, err = run(capsys, "verify", tiny, "--out", tmp_path / "x.png", "--plot", other)
        assert code == 2 and out == "", err
        assert err.startswith(f"{other}: error: --out and --plot name the same file: one would replace the other")
    assert not (tmp_path / "x.png").exists()


def test_simulate_output_naming_its_inputs_is_refused(capsys, tmp_path):
    inputs = tmp_path / "u.csv"
    inputs.write_bytes((EX / "walker_inputs.csv").read_bytes())
    code, out, err = run(capsys, "simulate", WALKER, "--inputs", inputs, "-o", inputs)
    assert code == 2 and out == "", err
    assert err.startswith(f"{inputs}: error: -o names a file this run reads ({inputs})"), err
    assert inputs.read_bytes() == (EX / "walker_inputs.csv").read_bytes()


def test_out_through_a_symbolic_link_replaces_the_target(capsys, tmp_path, tiny):
    """A link is followed, as open() follows it: the file it points to gets the plan, the link stays."""
    target = tmp_path / "plan.csv"
    target.write_text("old\n")
    link = tmp_path / "plan-link.csv"
    link.symlink_to(target)
    code, out, err = run(capsys, "synth", tiny, "--out", link, "-q")
    assert code == 0, err
    assert link.is_symlink() and link.resolve() == target
    plan = read_signals(target, ("x",), "traces")
    assert plan.values.shape == (1, 3, 1) and plan.values[0, :, 0].max() >= 0.5 - 1e-7


# ---------------------------------------------------------------------------- solver faults (issue 15)

REGIONS = ROOT / "docs/examples/regions.hstl"  # its polytopes are tested for emptiness while it is checked


@pytest.fixture
def mystery_status(monkeypatch):
    """scipy's HiGHS answers every LP with a status code it does not document (7, 'mystery')."""
    import types

    from hypercheck.solve.backends import scipy_highs

    monkeypatch.setattr(scipy_highs.optimize, "linprog",
                        lambda *a, **k: types.SimpleNamespace(status=7, message="mystery", x=None, fun=None))


@pytest.mark.parametrize("command", ["check", "synth", "verify"])
def test_an_unknown_solver_status_while_checking_is_unknown_not_bad_input(command, capsys, mystery_status):
    code, out, err = run(capsys, command, REGIONS)
    assert code == 3 and out == "", err
    assert err == "hypercheck: unknown: unexpected solver status 7: mystery\n", err


def test_an_unknown_solver_status_is_a_solver_error_in_json(capsys, mystery_status):
    code, out, err = run(capsys, "check", REGIONS, "--json")
    doc = json.loads(out)
    assert code == 3 and doc["exit_code"] == 3 and doc["verdict"] == "error"
    assert doc["errors"][0]["kind"] == "solver" and doc["errors"][0]["message"].endswith("status 7: mystery")


def test_an_unknown_solver_status_in_the_test_runner_is_not_a_spec_error(capsys, mystery_status):
    from hypercheck.cli.regress import run_one
    from hypercheck.solve.verdict import RunStatus

    res = run_one(str(REGIONS))
    assert res.status is RunStatus.ERROR
    assert res.message == "unknown: the solver failed: unexpected solver status 7: mystery"


def test_an_unknown_highs_model_status_while_solving_is_unknown(capsys, monkeypatch):
    """The highspy backend maps its model statuses through one table; one outside it ends unknown (exit 3)."""
    from hypercheck.solve.backends import highs

    monkeypatch.setattr(highs, "_status_map", lambda: {})
    from hypercheck.solve import backends

    monkeypatch.setattr(backends, "_INSTANCES", {})  # a fresh instance, built with the patched table
    code, out, err = run(capsys, "synth", ROOT / "specs/stlpy/reach_avoid.hstl", "--solver", "highs")
    assert code == 3 and out == "", err
    assert err.startswith("hypercheck: unknown: unexpected HiGHS model status "), err


def _subparser(parser, name):
    import argparse

    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return sub.choices[name]


def test_a_run_builds_its_subcommands_arguments_as_the_full_parser_has_them():
    # main builds only the invoked subcommand's arguments: they must be the full parser's, and the
    # top-level parser (its choices, usage and help) must not change with it.
    from hypercheck.cli import commands as K

    full = K._parser()
    for name in K._SUBCOMMANDS:
        one = K._parser(name)
        assert one.format_help() == full.format_help()
        mine, theirs = _subparser(one, name), _subparser(full, name)
        assert mine.format_help() == theirs.format_help()
        assert [(a.option_strings, a.dest, a.nargs, a.default, a.required, a.choices, a.type)
                for a in mine._actions] == [(a.option_strings, a.dest, a.nargs, a.default, a.required,
                                             a.choices, a.type) for a in theirs._actions]
    assert K._subcommand(["monitor", "x.hstl"]) == "monitor"
    assert K._subcommand(["--version"]) is None and K._subcommand([]) is None and K._subcommand(["mon"]) is None
