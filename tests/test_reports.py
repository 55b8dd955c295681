"""Reports, JSON documents, plots, the regression runner and the Python API (issue 5).

Golden reports are rendered from hand-made outcomes (a layout test must not
break when the encoder changes); a separate test ties the walker outcomes to
what the engine really gives.  Regenerate with ``HYPERCHECK_UPDATE_GOLDEN=1``
and read the diff before committing it.
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hypercheck import api
from hypercheck.cli import main
from hypercheck.core import QuantifierKind
from hypercheck.present.report import make_console
from hypercheck.semantics.monitor import Choice, ChoiceRole
from hypercheck.solve.cegis import Round
from hypercheck.solve.outcome import MonitorOutcome, SynthOutcome, VerifyOutcome
from hypercheck.solve.answer import SolveRecord
from hypercheck.solve.verdict import Certainty, CheckSource, How, RecordStatus, SynthStatus, TraceRole, Verdict
from hypercheck.traceio import SignalSet

ROOT = Path(__file__).resolve().parent.parent
GOLDEN = Path(__file__).parent / "golden"
SCHEMA = json.loads((ROOT / "docs" / "result.schema.json").read_text())

# A 1-D walker with a unique best plan (three steps up) and a counterexample-friendly forall.
WALKER = """
system walker
  state x in [-5, 5]
  input u in int [-1, 1]
  next x = x + u
  init x = 0
end
horizon 3
"""
SYNTH_SPEC = WALKER + "formula exists a. G[3, 3] (a.x >= 2.5)\nmaximize robustness\nexpect sat\n"
# Only u = -1, -1, -1 reaches x = -3: the counterexample is unique.
VERIFY_SPEC = WALKER + "formula forall a. G[0, 3] (a.x >= -2.5)\nexpect violated\n"


# ------------------------------------------------------------------ a small JSON Schema checker

def _check(doc, schema, path="$", root=SCHEMA):
    """Errors of ``doc`` against the subset of JSON Schema that docs/result.schema.json uses."""
    if "$ref" in schema:
        name = schema["$ref"].removeprefix("#/$defs/")
        return _check(doc, root["$defs"][name], path, root)
    if "oneOf" in schema:
        ok = [s for s in schema["oneOf"] if not _check(doc, s, path, root)]
        return [] if len(ok) == 1 else [f"{path}: matches {len(ok)} of the oneOf alternatives"]
    errs = []
    if "const" in schema and doc != schema["const"]:
        return [f"{path}: {doc!r} is not {schema['const']!r}"]
    if "enum" in schema and doc not in schema["enum"]:
        return [f"{path}: {doc!r} not in {schema['enum']}"]
    if "type" in schema:
        types = schema["type"] if isinstance(schema["type"], list) else [schema["type"]]
        is_ = {"null": doc is None, "boolean": isinstance(doc, bool),
               "integer": isinstance(doc, int) and not isinstance(doc, bool),
               "number": isinstance(doc, (int, float)) and not isinstance(doc, bool),
               "string": isinstance(doc, str), "array": isinstance(doc, list), "object": isinstance(doc, dict)}
        if not any(is_[t] for t in types):
            return [f"{path}: {type(doc).__name__} is not {types}"]
    if isinstance(doc, dict):
        for k in schema.get("required", []):
            if k not in doc:
                errs.append(f"{path}: missing '{k}'")
        props = schema.get("properties", {})
        extra = schema.get("additionalProperties", True)
        for k, v in doc.items():
            if k in props:
                errs += _check(v, props[k], f"{path}.{k}", root)
            elif extra is False:
                errs.append(f"{path}: unexpected '{k}'")
            elif isinstance(extra, dict):
                errs += _check(v, extra, f"{path}.{k}", root)
    if isinstance(doc, list) and "items" in schema:
        for i, v in enumerate(doc):
            errs += _check(v, schema["items"], f"{path}[{i}]", root)
    return errs


def test_the_schema_checker_rejects_what_it_should():
    doc = {"schema": "hypercheck-result/1", "command": "monitor"}
    assert _check(doc, SCHEMA)  # required fields missing
    assert _check(1.5, {"type": "integer"}) and not _check(2, {"type": "number"})
    assert _check(True, {"type": "number"}) and _check({"a": 1}, {"type": "object", "additionalProperties": False})


# ------------------------------------------------------------------ golden reports

# Hand-made outcomes: the layout tests render exactly these, so a change of the encoder or
# the solver cannot break them (the tests after them tie the walker outcomes to real runs).
SECONDS = {"parse": 0.001, "check": 0.001, "encode": 0.001, "solve": 0.001, "validate": 0.001, "falsify": 0.001,
           "other": 0.001, "total": 0.007}
WALKER_MILP = {"variables": 8, "binaries": 0, "integers": 0, "rows": 4, "nonzeros": 10}


def _walker(formula: str):
    return api.loads(WALKER + formula, "walker.hstl")


def synth_walker_outcome() -> SynthOutcome:
    """The one best plan of SYNTH_SPEC: three steps up, robustness 0.5."""
    return SynthOutcome(
        spec=api.loads(SYNTH_SPEC, "walker.hstl"), status=SynthStatus.PLAN, how=How.WITNESS,
        certainty=Certainty.WITNESS, message="plan found", names=("a",), roles=(TraceRole.PLAN,),
        inputs=np.array([[[1.0], [1.0], [1.0]]]), traces=np.array([[[0.0], [1.0], [2.0], [3.0]]]),
        robustness=0.5, cost=-0.5,
        solves=(SolveRecord(phase="max robustness", status=RecordStatus.OPTIMAL, seconds=0.002, encode_seconds=0.001,
                            size=WALKER_MILP, value=-0.5, true_robustness=0.5, validate_seconds=0.001),),
        linearised=False, big_m=(0.0, 0.0), seconds=SECONDS)


def verify_walker_outcome() -> VerifyOutcome:
    """VERIFY_SPEC's unique counterexample, found by falsification: u = -1, -1, -1."""
    return VerifyOutcome(
        spec=api.loads(VERIFY_SPEC, "walker.hstl"), verdict=Verdict.VIOLATED, certainty=Certainty.WITNESS,
        message="the system violates the formula: a counterexample", names=("a",), roles=(TraceRole.COUNTEREXAMPLE,),
        inputs=np.array([[[-1.0], [-1.0], [-1.0]]]), traces=np.array([[[0.0], [-1.0], [-2.0], [-3.0]]]),
        solves=(), linearised=False, seconds=SECONDS)


MONITOR_TRACES = np.array([[[0], [1], [2], [3]], [[0], [-1], [-1], [0]], [[0], [0], [1], [1]]], dtype=float)


def monitor_walker_outcome() -> MonitorOutcome:
    """``forall a. exists b. G (b.x >= a.x)`` over three traces: b = a gives robustness 0 everywhere."""
    spec = _walker("formula forall a. exists b. G[0, 3] (b.x >= a.x)\n")
    return MonitorOutcome(
        spec=spec, traces=SignalSet(("0", "1", "2"), ("x",), MONITOR_TRACES), robustness=0.0, satisfied=True,
        choices=(Choice(spec.prefix[0], 0, ChoiceRole.WORST), Choice(spec.prefix[1], 0, ChoiceRole.WITNESS)),
        seconds={"parse": 0.001, "check": 0.001, "monitor": 0.001, "other": 0.001, "total": 0.004})


def undecided_outcome() -> SynthOutcome:
    """An alternating run that ran out of rounds: candidates, CEGIS rounds, notes and a warning."""
    spec = _walker("formula exists a. forall b. G[0, 3] (a.x >= b.x - 1 -> a.x >= 0)\n"
                   "minimize pathlength(a.x)\n")
    return SynthOutcome(
        spec=spec, status=SynthStatus.UNKNOWN, how=How.UNKNOWN, certainty=Certainty.UNKNOWN,
        message="no verdict: the CEGIS loop reached its budget of 2 iterations (option max_iterations)",
        names=("a", "b"), roles=(TraceRole.CANDIDATE, TraceRole.CANDIDATE),
        inputs=np.array([[[1.0], [0.0], [-1.0]], [[-1.0], [-1.0], [1.0]]]),
        traces=np.array([[[0.0], [1.0], [1.0], [0.0]], [[0.0], [-1.0], [-2.0], [-1.0]]]),
        robustness=-1.0, cost=2.0,
        solves=(SolveRecord(phase="max robustness", status=RecordStatus.OPTIMAL, seconds=0.002, encode_seconds=0.001,
                            size={**WALKER_MILP, "binaries": 3}, value=-1.5, true_robustness=1.0),
                SolveRecord(phase="objective", status=RecordStatus.TIME_LIMIT, seconds=0.002, encode_seconds=0.001,
                            size={**WALKER_MILP, "binaries": 3}, value=2.0, true_robustness=-1.0,
                            note="plan failed validation; kept the phase-1 plan")),
        linearised=False, big_m=(12.0, 6.5), seconds=SECONDS,
        rounds=(Round(level=0, round=1, candidate_robustness=1.0, counterexample_robustness=-2.0,
                      source=CheckSource.DE, seconds=0.003),
                Round(level=0, round=2, candidate_robustness=0.5, counterexample_robustness=-1.0,
                      source=CheckSource.MILP, seconds=0.003, note="a note")),
        reasons=("the CEGIS loop reached its budget of 2 iterations (option max_iterations)",),
        warnings=("the implication with premise 'a.x >= b.x - 1' holds vacuously: the premise is false at every"
                  " step where it is evaluated",))


def _render(out, **kw) -> str:
    buf = io.StringIO()
    api.report(out, make_console(width=100, file=buf), **kw)
    return buf.getvalue()


def _golden(name: str, text: str):
    f = GOLDEN / name
    if os.environ.get("HYPERCHECK_UPDATE_GOLDEN"):
        f.write_text(text, encoding="utf-8")
    assert text == f.read_text(encoding="utf-8"), f"report differs from {f}; set HYPERCHECK_UPDATE_GOLDEN=1 to update"


def test_synth_report_golden():
    _golden("synth_walker.txt", _render(synth_walker_outcome()))


def test_verify_report_golden():
    _golden("verify_walker.txt", _render(verify_walker_outcome(), verbose=True))


def test_monitor_report_golden():
    _golden("monitor_walker.txt", _render(monitor_walker_outcome(), verbose=True))


def test_undecided_report_golden():
    _golden("synth_undecided.txt", _render(undecided_outcome(), verbose=True))


def test_report_as_text_without_a_console():
    text = api.report(synth_walker_outcome(), width=100)
    assert text == _render(synth_walker_outcome()) and "\x1b[" not in text


@pytest.mark.parametrize("run, made", [
    (lambda: api.synth(api.loads(SYNTH_SPEC, "walker.hstl")), synth_walker_outcome),
    (lambda: api.verify(api.loads(VERIFY_SPEC, "walker.hstl")), verify_walker_outcome),
    (lambda: api.monitor(_walker("formula forall a. exists b. G[0, 3] (b.x >= a.x)\n"), MONITOR_TRACES),
     monitor_walker_outcome),
])
def test_the_hand_made_outcomes_are_what_the_engine_gives(run, made):
    # What the golden reports show, the real runs give: verdict, certainty, roles, traces, figures.
    got, want = run(), made()
    for field in ("status", "how", "certainty", "verdict", "message", "names", "roles", "robustness", "cost",
                  "satisfied", "choices", "linearised"):
        if hasattr(want, field):
            assert getattr(got, field) == getattr(want, field), field
    for field in ("inputs", "traces"):
        w, g = getattr(want, field, None), getattr(got, field, None)
        if isinstance(w, SignalSet):
            w, g = w.values, g.values
        if w is not None:
            assert np.array_equal(g, w), field
    assert len(getattr(got, "solves", ())) == len(getattr(want, "solves", ()))


@pytest.mark.slow
def test_reports_respect_no_color(tmp_path):
    spec = tmp_path / "w.hstl"
    spec.write_text(SYNTH_SPEC)
    env = {**os.environ, "FORCE_COLOR": "1", "COLUMNS": "100"}
    env.pop("NO_COLOR", None)
    cmd = [sys.executable, "-m", "hypercheck", "synth", str(spec)]
    coloured = subprocess.run(cmd, capture_output=True, text=True, env=env)
    plain = subprocess.run(cmd, capture_output=True, text=True, env={**env, "NO_COLOR": "1"})
    assert coloured.returncode == plain.returncode == 0
    assert "\x1b[32m" in coloured.stdout  # the green verdict
    assert "\x1b[3" not in plain.stdout.replace("\x1b[3m", "")  # no foreground colour at all (italic aside)


def test_quiet_prints_nothing_and_keeps_the_exit_code(tmp_path, capsys):
    spec = tmp_path / "w.hstl"
    spec.write_text(VERIFY_SPEC)
    assert main(["verify", str(spec), "-q"]) == 1
    assert capsys.readouterr().out == ""


def test_live_progress_listens_only_on_a_terminal():
    from hypercheck.solve import progress
    from hypercheck.present.report import live_progress

    seen = []
    with live_progress(make_console(file=io.StringIO())):
        seen.append(progress._listener.get())
    term = make_console(file=io.StringIO())
    term._force_terminal = True
    with live_progress(term):
        seen.append(progress._listener.get())
        progress.emit(progress.Event("solve", "linearised 1", -0.5, 0.1))  # must not raise
    with live_progress(term, enabled=False):
        seen.append(progress._listener.get())
    assert seen[0] is None and callable(seen[1]) and seen[2] is None


# ------------------------------------------------------------------ JSON documents

def _json(argv, capsys):
    code = main(argv + ["--json"])
    return code, json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("spec,command,code,verdict", [
    (SYNTH_SPEC, "synth", 0, "plan"),
    (WALKER + "formula exists a. G[3, 3] (a.x >= 3.5)\n", "synth", 1, "infeasible"),
    (VERIFY_SPEC, "verify", 1, "violated"),
    (WALKER + "formula exists a. forall b. G[0, 3] (a.x >= b.x - 3)\n", "verify", 0, "holds"),
])
def test_json_documents_follow_the_schema_and_round_trip(tmp_path, capsys, spec, command, code, verdict):
    f = tmp_path / "s.hstl"
    f.write_text(spec)
    got, doc = _json([command, str(f)], capsys)
    assert got == code and doc["verdict"] == verdict
    assert _check(doc, SCHEMA) == []
    assert json.loads(json.dumps(doc)) == doc
    # The same document from the API, and its arrays are the outcome's arrays.
    out = getattr(api, command)(api.load(f))
    again = api.to_dict(out)
    assert again["verdict"] == verdict and set(again) == set(doc)
    for name, tr in again["traces"].items():
        i = out.names.index(name)
        assert np.array_equal(np.array(tr["states"]), out.traces[i])
        assert np.array_equal(np.array(tr["inputs"]).reshape(out.inputs[i].shape), out.inputs[i])


def test_monitor_and_test_documents_follow_the_schema(capsys):
    code, doc = _json(["monitor", "specs/examples/grid_walker.hstl", "--traces",
                       "specs/examples/walker_traces.csv"], capsys)
    assert code == 0 and _check(doc, SCHEMA) == [] and doc["trace_count"] == 3
    code, doc = _json(["test", "specs/stlpy/reach_avoid.hstl"], capsys)
    assert code == 0 and _check(doc, SCHEMA) == [] and doc["counts"]["pass"] == 1


def test_verify_reports_the_counterexamples_robustness(tmp_path, capsys):
    """As falsify does. The walker's only counterexample is u = -1, -1, -1: x = 0, -1, -2, -3, so
    min over t of x + 2.5 is -0.5. And the verdict's word is not said twice ('violated: violated')."""
    spec = tmp_path / "v.hstl"
    spec.write_text(VERIFY_SPEC)
    assert main(["verify", str(spec)]) == 1
    out = capsys.readouterr().out
    row = next(ln for ln in out.splitlines() if "robustness" in ln)
    assert "-0.5 (the counterexample's" in row, out
    assert "violated: violated" not in out and "plan: plan" not in out


def test_a_plan_at_the_robustness_floor_says_what_that_means(tmp_path, capsys):
    """The cheapest plan to reach x >= 1 with u in [-1, 1] ends at x = 1 + 1e-6, on the floor: the
    report says the path may touch a region's edge between samples and points to --min-robustness,
    which, given, gives the margin asked for and no note."""
    spec = tmp_path / "floor.hstl"
    spec.write_text(WALKER.replace("input u in int [-1, 1]", "input u in [-1, 1]")
                    + "formula exists a. F[0, 3] (a.x >= 1)\nminimize effort(a)\n")
    assert main(["synth", str(spec)]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "at the floor plans are held to" in out and "--min-robustness R asks for a margin" in out, out
    assert main(["synth", str(spec), "--min-robustness", "0.25"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "at the floor" not in out and "robustness 0.25" in out, out


def test_check_gives_a_result_document_like_the_others(capsys):
    """check --json had no schema or command field and no place in docs/json.md."""
    code, doc = _json(["check", "specs/paper/pre_opacity.hstl"], capsys)
    assert code == 0 and _check(doc, SCHEMA) == [], _check(doc, SCHEMA)
    assert doc["schema"] == "hypercheck-result/1" and doc["command"] == "check" and doc["verdict"] == "ok"
    assert doc["prefix"][0] == {"quantifier": "exists", "trace": "a"} and doc["summary"]["formula"]["quantifiers"] >= 2
    code, doc = _json(["check", "tests/bad/stl_and.hstl"], capsys)
    assert code == 2 and doc["command"] == "check" and doc["verdict"] == "error" and _check(doc, SCHEMA) == []


def _enums_of(schema, key):
    """The ``enum`` lists of every property ``key`` in ``schema``."""
    if isinstance(schema, dict):
        if isinstance(schema.get(key), dict) and "enum" in schema[key]:
            yield schema[key]["enum"]
        for v in schema.values():
            yield from _enums_of(v, key)
    elif isinstance(schema, list):
        for v in schema:
            yield from _enums_of(v, key)


def test_the_schema_lists_every_value_of_the_vocabulary_enums():
    for key, enum in (("source", CheckSource), ("quantifier", QuantifierKind)):
        found = list(_enums_of(SCHEMA, key))
        assert found and all(e == [m.value for m in enum] for e in found), (key, found)


def test_every_schema_field_is_documented():
    text = (ROOT / "docs" / "json.md").read_text()
    missing = set()
    for name, d in SCHEMA["$defs"].items():
        for k in d["properties"]:
            if f"`{k}`" not in text:
                missing.add(f"{name}.{k}")
    assert not missing, f"fields of docs/result.schema.json not described in docs/json.md: {sorted(missing)}"


# ------------------------------------------------------------------ plots

PNG = b"\x89PNG\r\n\x1a\n"


# The two case studies that end undecided run on a small budget here: their picture is the
# candidate reached, and drawing it is what is tested (their verdicts are in the runner test).
SMALL = {"iterations": 2, "time_limit": 2.0}


@pytest.mark.slow
@pytest.mark.parametrize("spec,kw", [
    ("specs/paper/pre_opacity.hstl", {}),
    ("specs/paper/pre_opacity_visit.hstl", SMALL),
    ("specs/paper/anonymity3.hstl", SMALL),
    ("specs/paper/distinguishability.hstl", {}),
    ("specs/paper/distinguishability_reach.hstl", {}),
    ("specs/stlpy/either_or.hstl", {}),
    ("specs/examples/double_integrator.hstl", {}),
])
def test_case_study_plots_are_written(tmp_path, spec, kw):
    out = api.synth(api.load(spec), **kw)
    assert out.traces is not None
    png = api.plot(out, tmp_path / "p.png")
    assert png.read_bytes()[:8] == PNG and png.stat().st_size > 10_000
    svg = api.plot(out, tmp_path / "p.svg").read_text()
    # Every region of the spec is drawn and labelled, and every trace is in the legend.
    for r in out.spec.regions:
        if r.kind != "union":
            assert f">{r.name}<" in svg
    for n in out.names:
        assert f">{n} (" in svg


def test_plot_of_a_one_dimensional_output_and_of_a_monitor_run(tmp_path):
    out = api.verify(api.loads(VERIFY_SPEC, "w.hstl"))
    svg = api.plot(out, tmp_path / "cx.svg").read_text()
    assert "time step" in svg and "(counterexample)" in svg
    code = main(["monitor", "specs/examples/grid_walker.hstl", "--traces", "specs/examples/walker_traces.csv",
                 "--plot", str(tmp_path / "m.png"), "-q"])
    assert code == 0 and (tmp_path / "m.png").read_bytes()[:8] == PNG


def test_plot_refuses_an_unknown_file_type_before_solving(tmp_path, capsys):
    f = tmp_path / "s.hstl"
    f.write_text(SYNTH_SPEC)
    assert main(["synth", str(f), "--plot", str(tmp_path / "p.jpeg")]) == 2
    assert "must end in .png, .svg, .pdf" in capsys.readouterr().err
    assert not (tmp_path / "p.jpeg").exists()


def test_no_plot_without_traces(tmp_path, capsys):
    f = tmp_path / "s.hstl"
    f.write_text(WALKER + "formula exists a. G[3, 3] (a.x >= 3.5)\n")
    assert main(["synth", str(f), "--plot", str(tmp_path / "p.png")]) == 1
    assert "no traces to plot" in capsys.readouterr().out and not (tmp_path / "p.png").exists()


# ------------------------------------------------------------------ regression runner

def _suite(tmp_path, expect_a="sat", expect_b="violated"):
    d = tmp_path / "suite"
    (d / "sub").mkdir(parents=True)
    (d / "a.hstl").write_text(SYNTH_SPEC.replace("expect sat", f"expect {expect_a}"))
    (d / "sub" / "b.hstl").write_text(VERIFY_SPEC.replace("expect violated", f"expect {expect_b}"))
    (d / "sub" / "c.hstl").write_text(WALKER + "formula exists a. F[0, 3] (a.x >= 1)\n")  # no expectation
    return d


def test_runner_passes_a_correct_suite(tmp_path, capsys):
    assert main(["test", str(_suite(tmp_path))]) == 0
    out = capsys.readouterr().out
    assert "2 passed, 0 failed, 0 errors, 1 skipped" in out


@pytest.mark.slow
@pytest.mark.parametrize("jobs", ["1", "2"])
def test_runner_fails_on_a_wrong_expectation(tmp_path, capsys, jobs):
    d = _suite(tmp_path, expect_a="unsat")
    code, doc = _json(["test", str(d), "-j", jobs], capsys)
    assert code == 1 and doc["passed"] is False
    rows = {Path(r["path"]).name: r for r in doc["results"]}
    assert rows["a.hstl"]["status"] == "fail" and rows["a.hstl"]["got"] == "sat"
    assert rows["b.hstl"]["status"] == "pass" and rows["c.hstl"]["status"] == "skipped"
    assert [Path(r["path"]).name for r in doc["results"]] == ["a.hstl", "b.hstl", "c.hstl"]  # stable order


def test_runner_reports_a_broken_spec_as_an_error(tmp_path, capsys):
    d = _suite(tmp_path)
    (d / "bad.hstl").write_text("system s\n  state x in [0, 1\nend\n")
    assert main(["test", str(d)]) == 1
    out = capsys.readouterr().out
    assert "error" in out and "bad.hstl:" in out
    assert main(["test", str(tmp_path / "nowhere")]) == 2


@pytest.mark.parametrize("kind", ["not utf-8", "fifo", "device"])
def test_runner_reports_a_spec_it_cannot_read_as_an_error_row(kind, tmp_path, capsys):
    """A spec load refuses to read stays refused when the row quotes it: no crash, no hang, no endless read."""
    import os

    d = _suite(tmp_path)
    bad = d / "bad.hstl"
    if kind == "not utf-8":
        bad.write_bytes(b"system s\n  state x in [0, 1]\xff\nend\n")
    elif kind == "fifo":
        os.mkfifo(bad)
    else:
        bad.symlink_to("/dev/zero")
    code, doc = _json(["test", str(d)], capsys)
    assert code == 1
    rows = {Path(r["path"]).name: r for r in doc["results"]}
    assert rows["bad.hstl"]["status"] == "error" and "cannot read spec file" in rows["bad.hstl"]["message"], rows
    assert "internal error" not in rows["bad.hstl"]["message"]
    assert rows["b.hstl"]["status"] == "pass"  # the rest of the run goes on


@pytest.mark.slow
def test_runner_over_the_shipped_specs(capsys):
    """Every spec under specs/ gives the verdict its file states."""
    code = main(["test", "specs", "-j", "2", "-q"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "all as expected" in out


# ------------------------------------------------------------------ Python API

def test_python_api_round_trip(tmp_path):
    import hypercheck

    spec = hypercheck.loads(SYNTH_SPEC)
    out = hypercheck.synth(spec)
    assert out.status == "plan" and out.inputs.shape == (1, 3, 1) and out.traces.shape == (1, 4, 1)
    assert out.robustness == pytest.approx(0.5)
    assert hypercheck.to_dict(out)["plan"]["inputs"] == [[1.0], [1.0], [1.0]]
    mon = api.monitor(spec, out.traces)  # an array is accepted as a trace set
    assert mon.satisfied and mon.robustness == pytest.approx(out.robustness)
    with pytest.raises(api.InputDataError):
        api.monitor(spec, np.zeros((2, 4, 3)))


@pytest.mark.slow
def test_candidates_of_an_undecided_run_are_not_written_as_a_plan_csv(tmp_path, capsys):
    out = tmp_path / "plan.csv"
    code = main(["synth", "specs/paper/anonymity3.hstl", "--iterations", "1", "--time-limit", "2", "--out", str(out)])
    text = " ".join(capsys.readouterr().out.split())  # the report wraps long lines
    assert code == 3 and not out.exists() and "not written" in text
    doc = tmp_path / "plan.json"
    assert main(["synth", "specs/paper/anonymity3.hstl", "--iterations", "1", "--time-limit", "2", "--out",
                 str(doc), "-q"]) == 3
    roles = {t["role"] for t in json.loads(doc.read_text())["traces"].values()}
    assert roles == {"candidate"}


def test_missing_matplotlib_is_reported_before_solving(tmp_path, capsys, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "matplotlib" else real(name, *a))
    f = tmp_path / "s.hstl"
    f.write_text(SYNTH_SPEC)
    assert main(["synth", str(f), "--plot", str(tmp_path / "p.png")]) == 2
    err = capsys.readouterr().err
    # The hint works for anyone: the package is on no index, so 'hypercheck[plot]' would not resolve.
    assert "needs matplotlib" in err and "pip install matplotlib" in err and "Traceback" not in err


def test_runner_refuses_a_job_count_below_one(capsys):
    with pytest.raises(SystemExit) as e:
        main(["test", "specs/stlpy", "-j", "0"])
    assert e.value.code == 2 and "at least 1" in capsys.readouterr().err


def test_solver_noise_in_an_input_table_is_shown_as_zero():
    # Tables printed values like -2.01667e-08, the solver's tolerance, not an input anyone chose.
    from hypercheck.present.report import _plan_table, make_console

    spec = api.loads(SYNTH_SPEC)
    nu = len(spec.system.inputs)
    u = np.full((3, nu), 0.25)
    u[1, 0] = -2.01667e-08
    buf = io.StringIO()
    make_console(width=100, file=buf, color=False).print(_plan_table(spec, "a", u, True, "plan"))
    text = buf.getvalue()
    assert "e-08" not in text and "0.25" in text
    rows = {line.split("│")[1].strip(): line.split("│")[2].strip() for line in text.splitlines() if line.startswith("│")}
    assert rows == {"0": "0.25", "1": "0", "2": "0.25"}, rows


def test_the_regression_table_keeps_its_words_in_a_pipe(capsys):
    # Piped into a file or less (80 columns), the status column read 'pas' and 'sy...'. Synth and verify
    # rows, and a skipped one (the cheap specs: the table is what is checked, under 1 CPU s).
    assert main(["test", "specs/unicycle", "specs/examples/blackbox_car.hstl",
                 "specs/examples/double_integrator.hstl"]) == 0
    rows = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("│")]
    assert rows and all(len(ln) <= 80 for ln in rows)
    for ln in rows:
        cells = [c.strip() for c in ln.strip("│").split("│")]
        if not any(cells[1:]):  # the rest of a long spec path, folded onto the next line
            continue
        if cells[0].startswith("specs/examples/blackbox"):  # a black box has no 'expect': skipped, in full
            assert cells[-1] == "skipped", cells
            continue
        assert cells[1] in ("synth", "verify") and cells[-1] == "pass", cells
        assert cells[2] in ("sat", "holds", "violated") and cells[3] == cells[2], cells


def test_the_regression_table_shows_whole_paths_and_why_a_spec_is_skipped(tmp_path, capsys):
    """In a pipe (80 columns) a long spec path is folded, not cut ('specs/paper/distinguisha...'), a
    skipped row says why, and text with square brackets reaches the terminal as written (rich reads
    '[a, b]' as markup)."""
    d = tmp_path / ("a_directory_with_a_name_long_enough_to_pass_eighty_columns_" + "x" * 30)
    d.mkdir()
    (d / "no_expectation.hstl").write_text(WALKER + "formula exists a. F[0, 3] (a.x >= 1)\n")
    (d / "broken[a, b].hstl").write_text("system s\n  state x in [0]\nend\n")  # the hint ends in '[a, b]'
    assert main(["test", str(d)]) == 1
    out = capsys.readouterr().out
    folded = "".join(ln.strip("│").split("│")[0].strip() for ln in out.splitlines() if ln.startswith("│"))
    assert str(d / "no_expectation.hstl") in folded, out
    flat = "".join(out.split())  # the console wraps a long line at 80 columns
    assert "".join(f"skipped {d / 'no_expectation.hstl'}: no 'expect' clause".split()) in flat, out
    assert "broken[a,b].hstl" in flat and "upperbound:[a,b]" in flat, out


@pytest.mark.parametrize("argv, code", [
    (["synth", "ENCODER_REFUSES"], 2),  # a spec the encoder refuses (written below)
    (["synth", "tests/bad/option_mip_gap_large.hstl"], 2),  # a positioned spec error
    (["verify", "no/such/file.hstl"], 2),
    (["synth", "specs/stlpy/reach_avoid.hstl", "--mip-gap", "7"], 2),  # argparse's own error
])
def test_with_json_every_error_is_one_json_document(argv, code, capsys, tmp_path):
    # `synth docs/examples/objective.hstl --json | python -c 'json.load(...)'` raised JSONDecodeError
    # (its robustness(phi) term was refused then; it is encoded now, so another refusal stands in).
    if argv[1] == "ENCODER_REFUSES":
        spec = tmp_path / "refused.hstl"
        spec.write_text("system s\n  state x in [-2, 2]\n  input u in [-1, 1]\n  next x = x + u\n  init x = 0\n"
                        "  output q = x * x\nend\nhorizon 2\nformula exists a. F[0, 2] (a.x >= 1)\n"
                        "minimize pathlength(a.q)\n", encoding="utf-8")
        argv = [argv[0], str(spec)]
    try:
        got = main(argv + ["--json"])
    except SystemExit as e:  # argparse's errors leave by SystemExit, as for every command-line program
        got = e.code
    assert got == code
    captured = capsys.readouterr()
    doc = json.loads(captured.out)
    assert not _check(doc, SCHEMA), _check(doc, SCHEMA)
    assert doc["verdict"] == "error" and doc["exit_code"] == code and doc["errors"]
    assert captured.err  # the human-readable error still goes to stderr
    if "option_mip_gap" in argv[1]:
        assert (doc["errors"][0]["line"], doc["errors"][0]["column"]) == (18, 18)


def test_an_internal_error_with_json_is_a_document_too(capsys, monkeypatch):
    from hypercheck.cli import commands

    def boom(args):
        raise RuntimeError("injected")

    monkeypatch.setitem(commands.COMMANDS, "check", boom)
    assert main(["check", "specs/stlpy/reach_avoid.hstl", "--json"]) == 4
    doc = json.loads(capsys.readouterr().out)
    assert not _check(doc, SCHEMA) and doc["exit_code"] == 4 and "injected" in doc["errors"][0]["message"]


def test_outcomes_have_a_short_repr_and_a_table_of_a_trace():
    # repr(outcome) in a notebook was a 4.8 KB dataclass dump.
    spec = api.load(ROOT / "specs/stlpy/reach_avoid.hstl")
    plan = api.synth(spec)
    outs = [plan, api.verify(spec), api.monitor(spec, plan.traces), api.simulate(spec, plan.inputs)]
    for out in outs:
        text = repr(out)
        assert len(text) < 200 and text.startswith(type(out).__name__ + "(") and "reach_avoid" in text, text
    assert "plan (witness)" in repr(plan) and "robustness 0.5" in repr(plan)
    t = plan.table()
    assert list(t) == ["t", "px", "py", "vx", "vy", "ux", "uy"]
    assert np.array_equal(t["t"], np.arange(spec.horizon + 1)) and np.isnan(t["ux"][-1])
    assert np.array_equal(t["px"], plan.traces[0][:, 0]) and np.array_equal(t["uy"][:-1], plan.inputs[0][:, 1])
    with pytest.raises(ValueError):
        plan.table("nobody")


@pytest.mark.slow
def test_run_all_in_worker_processes_needs_the_main_guard_and_says_so(tmp_path):
    # A script calling run_all(jobs=2) without 'if __name__ == "__main__":' died with BrokenProcessPool.
    import subprocess
    import sys

    call = ("from hypercheck.cli.regress import run_all\n"
            "print(len(run_all(['specs/unicycle/must_climb.hstl', 'specs/unicycle/reaches_px4.hstl'], jobs=2)))\n")
    bare, guarded = tmp_path / "bare.py", tmp_path / "guarded.py"
    bare.write_text(call)
    guarded.write_text("if __name__ == '__main__':\n" + "".join("    " + ln + "\n" for ln in call.splitlines()))
    run = lambda p: subprocess.run([sys.executable, str(p)], cwd=ROOT, capture_output=True, text=True, timeout=120)  # noqa: E731
    bad = run(bare)
    assert bad.returncode != 0 and "if __name__ ==" in bad.stderr and "UsageError" in bad.stderr
    # Once, from the parent: the workers used to print a traceback each first.
    assert bad.stderr.count("Traceback") == 1 and "bootstrapping" not in bad.stderr, bad.stderr
    good = run(guarded)
    assert good.returncode == 0 and good.stdout.strip() == "2", good.stderr


def test_a_simulation_outcome_renders_like_the_others(tmp_path, capsys):
    # SimulationOutcome had no JSON document, report, picture or table; simulate --json printed an ad-hoc dict.
    spec = api.loads(WALKER, path="walker.hstl")
    steps = np.array([[[1], [1], [-1]], [[0], [-1], [-1]]], dtype=float)
    out = api.simulate(spec, steps)
    doc = api.to_dict(out)
    assert _check(doc, SCHEMA) == [] and doc["command"] == "simulate" and "verdict" not in doc
    assert doc["trace_count"] == 2 and doc["samples"] == 4 and doc["inputs"] == ["u"]
    # next x = x + u from x = 0: the running sums of the inputs.
    assert doc["traces"]["0"] == {"states": [[0], [1], [2], [1]], "inputs": [[1], [1], [-1]]}
    assert doc["traces"]["1"]["states"] == [[0], [0], [-1], [-2]]
    assert set(doc["timings"]) >= {"parse", "check", "simulate", "total"}
    text = api.report(out, width=80)
    assert text.startswith("simulated 2 trace(s) of 3 steps")
    t = out.table("1")
    assert list(t) == ["t", "x", "u"] and t["x"].tolist() == [0, 0, -1, -2] and t["u"][:-1].tolist() == [0, -1, -1]
    assert np.isnan(t["u"][-1])
    pytest.importorskip("matplotlib")
    assert api.plot(out, tmp_path / "sim.png").read_bytes().startswith(PNG)
    # The command line prints the same document.
    f = tmp_path / "walker.hstl"
    f.write_text(WALKER)
    u = tmp_path / "u.csv"
    u.write_text("trace,t,u\n" + "".join(f"k,{t},{v}\n" for t, v in enumerate((1, 1, -1))))
    code, cli_doc = _json(["simulate", str(f), "--inputs", str(u)], capsys)
    assert code == 0 and _check(cli_doc, SCHEMA) == [] and cli_doc["traces"]["k"] == doc["traces"]["0"]


def _html_rows(text: str) -> tuple[str, dict[str, list[str]]]:
    """The caption and the rows (header -> cells' text, unescaped) of an outcome's HTML table."""
    from html.parser import HTMLParser

    class Rows(HTMLParser):
        def __init__(self):
            super().__init__()
            self.caption, self.rows, self.tag, self.key = "", {}, None, None

        def handle_starttag(self, tag, attrs):
            self.tag = tag

        def handle_data(self, data):
            if self.tag == "b":
                self.caption += data
            elif self.tag == "th":
                self.key = data
            elif self.tag == "td":
                self.rows.setdefault(self.key, []).append(data)

    p = Rows()
    p.feed(text)
    p.close()
    return p.caption, {k: ["".join(v)] for k, v in p.rows.items()}


def test_outcomes_have_an_html_display_for_notebooks():
    spec = api.loads(SYNTH_SPEC, path="<walker & co>")
    plan = api.synth(spec)
    html = plan._repr_html_()
    assert "<walker" not in html  # escaped, not markup
    caption, rows = _html_rows(html)
    assert caption == "SynthOutcome"
    assert rows["status"] == ["plan (witness)"] and rows["certainty"] == ["witness"]
    assert rows["robustness"] == ["0.5"] and rows["traces"] == ["a (plan)"] and rows["spec"] == ["'<walker & co>'"]
    bad = api.verify(api.loads(VERIFY_SPEC, path="v.hstl"))
    caption, rows = _html_rows(bad._repr_html_())
    assert caption == "VerifyOutcome" and rows["verdict"] == ["violated"] and rows["traces"] == ["a (counterexample)"]
    mon = api.monitor(spec, bad.traces)
    caption, rows = _html_rows(mon._repr_html_())
    assert caption == "MonitorOutcome" and rows["verdict"] == ["violated (exact)"] and rows["robustness"] == ["-5.5"]
    sim = api.simulate(spec, bad.inputs)
    caption, rows = _html_rows(sim._repr_html_())
    assert caption == "SimulationOutcome" and rows["traces"] == ["1 traces of 4 samples: 0"]


def test_rich_pretty_printing_shows_the_one_line_repr():
    # There is no __rich__ (rich stays out of solve/); rich's pretty-printer uses the short repr.
    from rich.pretty import pretty_repr

    out = api.simulate(api.loads(WALKER, path="w.hstl"), np.zeros((1, 3, 1)))
    assert pretty_repr(out) == repr(out) == "SimulationOutcome(1 traces of 4 samples, spec 'w.hstl')"
