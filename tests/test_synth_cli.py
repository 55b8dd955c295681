"""`hypercheck synth`: exit codes, the plan file, JSON, and refusing what it cannot decide."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hypercheck.cli import main
from hypercheck.traceio import read_signals

DI = """
system di
  state px in [0, 10], py in [0, 10], vx in [-1, 1], vy in [-1, 1]
  input ux in [-0.5, 0.5], uy in [-0.5, 0.5]
  next px = px + vx
  next py = py + vy
  next vx = vx + ux
  next vy = vy + uy
  init px = 1, py = 2, vx = 0, vy = 0
  output pos = (px, py)
end
region G = box(pos: [7, 8] x [8, 9])
region O = box(pos: [3, 5] x [4, 6])
"""


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "spec.hstl"
    p.write_text(text)
    return p


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_plan_exit_0_json_and_plan_file(tmp_path, capsys):
    spec = write(tmp_path, DI + "horizon 10\nformula exists a, b. G[0, 10] (a.pos not in O) & F[0, 10] (a.pos in G)"
                 " & F[0, 10] (b.pos in G) & G[0, 10] (a.px - b.px <= 1 & b.px - a.px <= 1)\nmaximize robustness\n")
    out_csv = tmp_path / "plan.csv"
    code, out, err = run(capsys, "synth", spec, "--json", "--out", out_csv)
    assert code == 0, err
    doc = json.loads(out)
    assert doc["verdict"] == "plan" and doc["how"] == "witness" and doc["robustness"] > 0
    assert doc["milp"]["binaries"] > 0 and doc["milp"]["big_m_max"] > 0
    assert set(doc["traces"]) == {"a", "b"} and len(doc["plan"]["inputs"]) == 10
    # The plan file holds both traces with their inputs; its states are the inputs' rollout.
    sig = read_signals(out_csv, ("px", "py", "vx", "vy"), "traces")
    assert sig.ids == ("a", "b") and sig.values.shape == (2, 11, 4)
    u = np.array(doc["plan"]["inputs"])
    vel = np.cumsum(np.vstack([[0, 0], u]), axis=0)[:-1]
    assert np.allclose(sig.values[0, 1:, :2], np.array([1, 2]) + np.cumsum(vel, axis=0))


def test_plan_json_file(tmp_path, capsys):
    spec = write(tmp_path, DI + "horizon 6\nformula exists a. F[0, 6] (a.px >= 2)\n")
    out_json = tmp_path / "plan.json"
    code, _, _ = run(capsys, "synth", spec, "-q", "--out", out_json)
    assert code == 0
    doc = json.loads(out_json.read_text())
    assert doc["verdict"] == "plan" and np.array(doc["traces"]["a"]["states"])[:, 0].max() >= 2


def test_infeasible_exit_1_and_no_plan(tmp_path, capsys):
    spec = write(tmp_path, DI + "horizon 4\nformula exists a. F[0, 4] (a.pos in G)\n")
    out_csv = tmp_path / "plan.csv"
    code, out, _ = run(capsys, "synth", spec, "--out", out_csv)
    assert code == 1 and "infeasible" in out and "proved: exact MILP decisions" in out
    assert not out_csv.exists()


def test_report_shows_plan_table(tmp_path, capsys):
    spec = write(tmp_path, DI + "horizon 6\nformula exists a. F[0, 6] (a.px >= 2)\n")
    code, out, _ = run(capsys, "synth", spec)
    assert code == 0 and "inputs of a (plan)" in out and "MILP" in out


def test_forall_prefix_is_refused_with_a_clear_message(tmp_path, capsys):
    spec = write(tmp_path, DI + "horizon 4\nformula forall a. F[0, 4] (a.px >= 0)\n")
    code, out, err = run(capsys, "synth", spec)
    assert code == 2 and out == ""
    assert "starts with 'forall'" in err and "hypercheck verify" in err and "Traceback" not in err


@pytest.mark.parametrize("flag, value", [("--time-limit", "5"), ("--mip-gap", "0.01")])
def test_solver_options_from_the_command_line(tmp_path, capsys, flag, value):
    spec = write(tmp_path, DI + "horizon 6\nformula exists a. F[0, 6] (a.px >= 2)\n")
    code, out, _ = run(capsys, "synth", spec, flag, value, "--json")
    assert code == 0 and json.loads(out)["verdict"] == "plan"


@pytest.mark.parametrize("flag, value", [
    ("--time-limit", "0"), ("--time-limit", "-1"), ("--time-limit", "nan"), ("--time-limit", "inf"),
    ("--mip-gap", "-0.1"), ("--mip-gap", "nan"), ("--mip-gap", "5"), ("--iterations", "0"), ("--iterations", "-1"),
    ("--max-iterations", "0"), ("--max-iterations", "2.5"), ("--min-robustness", "-1"), ("--min-robustness", "inf"),
])
def test_unusable_limits_are_bad_input(tmp_path, capsys, flag, value):
    spec = write(tmp_path, DI + "horizon 6\nformula exists a. F[0, 6] (a.px >= 2)\n")
    with pytest.raises(SystemExit) as e:
        main(["synth", str(spec), flag, value])
    err = capsys.readouterr().err
    assert e.value.code == 2 and flag in err and "Traceback" not in err


def test_the_api_refuses_unusable_limits(tmp_path):
    from hypercheck import api
    from hypercheck.errors import UsageError

    spec = api.loads(DI + "horizon 6\nformula exists a. F[0, 6] (a.px >= 2)\n")
    for kw in ({"max_iterations": 0}, {"iterations": -3}, {"time_limit": float("nan")}, {"mip_gap": -1.0},
               {"mip_gap": 5.0}, {"min_robustness": -0.5}):
        with pytest.raises(UsageError):
            api.synth(spec, **kw)


def test_synth_maximises_robustness_to_the_known_optimum(capsys):
    # stlpy's ReachAvoid optimum is 0.5; a plan that merely satisfies the formula is not enough
    # when the spec says 'maximize robustness'.
    root = Path(__file__).resolve().parent.parent
    code, out, _ = run(capsys, "synth", root / "specs/stlpy/reach_avoid.hstl", "--json")
    assert code == 0 and abs(json.loads(out)["robustness"] - 0.5) < 1e-6


def test_the_solver_and_the_witness_can_be_chosen(tmp_path, capsys):
    # A literal implication the cheapest plan satisfies vacuously (a never reaches G) ...
    spec = write(tmp_path, DI + "horizon 10\nformula exists a. G[0, 4] (F[5, 6] (a.pos in G) -> G[0, 6] (a.pos not in O))"
                 "\nminimize pathlength(a.pos)\noption solver = scipy\n")
    code, out, _ = run(capsys, "synth", spec, "--json")
    doc = json.loads(out)
    assert code == 0 and doc["warnings"] and "vacuously" in doc["warnings"][0]
    # ... and with --non-vacuous a plan in which the premise holds at least once, on either backend.
    for solver in ("highs", "scipy"):
        code, out, _ = run(capsys, "synth", spec, "--json", "--non-vacuous", "--solver", solver)
        doc = json.loads(out)
        assert code == 0 and not doc["warnings"] and "non-vacuous" in doc["message"], doc
        states = np.array(doc["traces"]["a"]["states"])
        inside = (states[:, 0] >= 7) & (states[:, 0] <= 8) & (states[:, 1] >= 8) & (states[:, 1] <= 9)
        assert inside[5:11].any()  # the premise F[5, 6] (a.pos in G) holds at some t in [0, 4]


def test_non_vacuous_proves_when_no_premise_can_fire(tmp_path, capsys):
    # G is out of reach in 4 steps, so no plan makes the premise true: proved, and said so.
    spec = write(tmp_path, DI + "horizon 4\nformula exists a. (F[0, 4] (a.pos in G) -> G[0, 4] (a.pos not in O))\n")
    code, out, _ = run(capsys, "synth", spec, "--json")
    assert code == 0
    code, out, _ = run(capsys, "synth", spec, "--json", "--non-vacuous")
    doc = json.loads(out)
    assert code == 1 and doc["verdict"] == "infeasible" and "vacuously may exist" in doc["message"], doc
    with pytest.raises(SystemExit) as bad:
        main(["synth", str(spec), "--solver", "gurobi"])
    assert bad.value.code == 2 and "invalid choice: 'gurobi'" in capsys.readouterr().err


def test_a_plan_file_round_trips_through_simulate_and_monitor(tmp_path, capsys):
    # synth --out plan.csv then simulate --inputs plan.csv failed: the last row (the final state,
    # which has no input) has blank inputs.
    spec = Path(__file__).resolve().parent.parent / "specs/stlpy/reach_avoid.hstl"
    plan = tmp_path / "plan.csv"
    assert main(["synth", str(spec), "--out", str(plan), "-q"]) == 0
    sim = tmp_path / "sim.csv"
    assert main(["simulate", str(spec), "--inputs", str(plan), "-o", str(sim), "-q"]) == 0
    names = ("px", "py", "vx", "vy")
    assert np.array_equal(read_signals(sim, names, "traces").values, read_signals(plan, names, "traces").values)
    assert main(["monitor", str(spec), "--traces", str(plan), "-q"]) == 0
    # Blank inputs anywhere but the last row stay an error, with the line.
    lines = plan.read_text().splitlines()
    lines[3] = ",".join(lines[3].split(",")[:-2] + ["", ""])
    plan.write_text("\n".join(lines) + "\n")
    assert main(["simulate", str(spec), "--inputs", str(plan), "-q"]) == 2
    assert ":4:" in capsys.readouterr().err


def test_a_plan_in_npz_round_trips_too(tmp_path):
    # synth --out accepted .npz without saying so; it is documented now, and read back by the others.
    spec = Path(__file__).resolve().parent.parent / "specs/stlpy/reach_avoid.hstl"
    plan = tmp_path / "plan.npz"
    assert main(["synth", str(spec), "--out", str(plan), "-q"]) == 0
    with np.load(plan) as z:
        assert set(z.files) == {"traces", "ids", "inputs"} and z["inputs"].shape == (1, 10, 2)
        states = z["traces"]
    sim = tmp_path / "sim.npz"
    assert main(["simulate", str(spec), "--inputs", str(plan), "-o", str(sim), "-q"]) == 0
    with np.load(sim) as z:
        assert np.array_equal(z["traces"], states)
    assert main(["monitor", str(spec), "--traces", str(plan), "-q"]) == 0


def test_a_predicate_undefined_at_the_linearisation_point_is_reported_at_its_position(tmp_path, capsys):
    p = write(tmp_path, """
system s
  state x in [0, 10]
  input u in [-1, 1]
  next x = x + u
  init x = 0
end
horizon 3
formula exists a. F[0, 3] (log(a.x) >= 0)
""")
    code, out, err = run(capsys, "synth", p)
    assert code == 2
    first, line, caret = err.splitlines()[:3]
    assert first.startswith(f"{p}:9:28: error: the predicate 'log(a.x) >= 0' is not finite")
    assert line.strip() == "formula exists a. F[0, 3] (log(a.x) >= 0)"
    assert caret.strip() == "^" + "~" * (len("log(a.x) >= 0") - 1)
