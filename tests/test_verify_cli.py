"""`hypercheck verify`: verdicts, certainty, exit codes, JSON and counterexample files."""

from __future__ import annotations

import json
from pathlib import Path

from hypercheck.cli import main
from hypercheck.traceio import read_signals

WALK = """
system walk
  state x in [-10, 10]
  input u in {-1, 0, 1}
  next x = x + u
  init x = 0
end
horizon 4
"""


def run(capsys, tmp_path: Path, formula: str, *extra):
    p = tmp_path / "spec.hstl"
    p.write_text(WALK + f"formula {formula}\n")
    code = main(["verify", str(p), *map(str, extra)])
    out, err = capsys.readouterr()
    return code, out, err


def test_holds_proved_exit_0(capsys, tmp_path):
    code, out, _ = run(capsys, tmp_path, "forall a. G[0, 4] (a.x >= -4.5)", "--json")
    doc = json.loads(out)
    assert code == 0 and doc["verdict"] == "holds" and doc["certainty"] == "proved"


def test_violated_with_counterexample_file(capsys, tmp_path):
    cex = tmp_path / "cex.csv"
    code, out, _ = run(capsys, tmp_path, "forall a. G[0, 4] (a.x >= -3.5)", "--out", cex)
    assert code == 1 and "violated" in out and "a (counterexample)" in out
    sig = read_signals(cex, ("x",), "traces")
    assert sig.ids == ("a",) and sig.values[0, :, 0].min() < -3.5


def test_exists_forall_with_iterations_in_json(capsys, tmp_path):
    code, out, _ = run(capsys, tmp_path, "exists a. forall b. G[0, 4] (a.x >= b.x - 0.5)", "--json")
    doc = json.loads(out)
    assert code == 0 and doc["verdict"] == "holds" and doc["certainty"] == "proved"
    assert doc["iterations"] and {"candidate_robustness", "counterexample_robustness", "source"} <= set(
        doc["iterations"][0])
    assert "a" in doc["traces"]


def test_a_boundary_case_on_an_integer_system_is_decided(capsys, tmp_path):
    # The best robustness is exactly 0 (b = a): on integer states the Boolean semantics decides it.
    code, out, _ = run(capsys, tmp_path, "exists a. forall b. a.x - b.x < 0.0", "--json")
    doc = json.loads(out)
    assert code == 1 and doc["verdict"] == "violated" and doc["certainty"] == "proved", doc["message"]


def test_unknown_exits_3_and_says_why(capsys, tmp_path):
    # A boundary case on real-valued states: a.x > 0 at best reaches 0 (x starts in [-1, 0]), and
    # whether the strict predicate can hold is not decided exactly there.
    p = tmp_path / "spec.hstl"
    p.write_text(WALK.replace("{-1, 0, 1}", "[-1, 1]").replace("init x = 0", "init x in [-1, 0]")
                 + "formula exists a. a.x > 0\n")
    code = main(["verify", str(p), "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 3 and doc["verdict"] == "unknown" and doc["reasons"]
    assert "boundary" in doc["message"] and "-0" not in doc["message"], doc["message"]


def test_synth_handles_alternation_and_reports_rounds(capsys, tmp_path):
    p = tmp_path / "spec.hstl"
    p.write_text(WALK + "formula exists a. forall b. G[0, 4] (a.x >= b.x - 0.5)\n")
    code = main(["synth", str(p), "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 0 and doc["verdict"] == "plan" and doc["how"] == "proved"
    # The plan must keep a at the top: a.x >= b.x - 0.5 for every b means a.x = t (always up).
    assert [s[0] for s in doc["traces"]["a"]["states"]] == [0, 1, 2, 3, 4]


def test_verify_says_what_it_wrote_and_drops_the_hint(capsys, tmp_path):
    # It printed "(write them with --out FILE ...)" even when --out was given, and never said it wrote.
    cex = tmp_path / "cex.csv"
    code, out, _ = run(capsys, tmp_path, "forall a. G[0, 4] (a.x >= -3.5)", "--out", cex)
    assert code == 1 and f"wrote {cex}" in out and "write them with --out" not in out
    code, out, _ = run(capsys, tmp_path, "forall a. G[0, 4] (a.x >= -3.5)")
    assert code == 1 and "write them with --out" in out and "\nwrote " not in out
