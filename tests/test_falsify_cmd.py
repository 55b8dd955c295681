"""``hypercheck falsify`` (issue 16): known answers, the budget, the verdict words, exit codes, the document.

The walker ``next x = x + u``, ``u in [-1, 1]``, ``x[0] = 0`` reaches at most ``x = t``, so the
least robustness of ``forall a. G[0, N] (a.x <= c)`` is ``c - N`` in closed form: negative (it is
violated) when ``c < N`` and at least 0 when ``c >= N``. With two traces from ``x[0] in [-1, 1]``,
``a.x - b.x`` reaches at most ``2 + 2N``. The falsification-rate assertions are statistical over a
fixed seed set (deterministic given the seeds, no timing).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from hypercheck import api
from hypercheck.cli import main
from hypercheck.semantics import simulate as sim_module
from hypercheck.solve import falsify as falsify_module
from hypercheck.solve.progress import listening
from hypercheck.solve.verdict import Certainty, TraceRole, Verdict
from test_reports import SCHEMA, _check

N = 10
WALK = """system walk
  state x in [-100, 100]
  input u in [-1, 1]
  next x = x + u
  init x = 0
end
horizon 10
formula forall a. G[0, 10] (a.x <= {c})
"""
PAIR = """system walk
  state x in [-100, 100]
  input u in [-1, 1]
  next x = x + u
  init x in [-1, 1]
end
horizon 10
formula forall a. forall b. G[0, 10] (a.x - b.x <= {c})
"""
SEEDS = range(10)
# Per optimizer: a threshold c (least robustness c - N < 0) and a budget within which it falsifies
# for at least 8 of the 10 seeds (measured: all 10, most well inside the budget).
KNOWN = {"de": (8, 300), "dual_annealing": (8, 300), "cma": (8, 300), "random": (5, 300)}

pytest.importorskip("cma")  # the cma extra is part of the test extra


def walk(c) -> object:
    return api.loads(WALK.format(c=c), "walk.hstl")


def rollout_by_hand(x0: float, u: np.ndarray) -> np.ndarray:
    """The walker's states, independently of the simulator: x0 followed by the running sums of u."""
    return np.concatenate([[x0], x0 + np.cumsum(u)])


@pytest.mark.parametrize("optimizer", sorted(KNOWN))
def test_known_answer_falsified_for_most_seeds_within_the_budget(optimizer):
    c, budget = KNOWN[optimizer]
    spec = walk(c)
    hits = 0
    for seed in SEEDS:
        out = api.falsify(spec, optimizer=optimizer, seed=seed, budget=budget)
        assert out.simulations <= budget
        # Never below the closed-form least robustness: the monitor's values are of real traces.
        assert out.robustness is not None and out.robustness >= c - N - 1e-9
        if out.falsified:
            hits += 1
            assert out.verdict is Verdict.VIOLATED and out.certainty is Certainty.WITNESS
            assert out.roles == (TraceRole.COUNTEREXAMPLE,)
            u = out.inputs[0, :, 0]
            assert np.all(np.abs(u) <= 1 + 1e-12)
            x = rollout_by_hand(0.0, u)
            assert np.allclose(out.traces[0, :, 0], x)
            assert x.max() > c  # really violates G (x <= c)
            assert out.robustness == pytest.approx(c - x.max())
            assert out.simulations_to_falsify <= out.simulations - 1
    assert hits >= 8, f"{optimizer} falsified {hits} of {len(SEEDS)} seeds within {budget} simulations"


def test_two_universal_traces_and_a_box_initial_set():
    # Least robustness 19 - 22 = -3: both initial states and both input sequences are searched.
    spec = api.loads(PAIR.format(c=19), "pair.hstl")
    hits = 0
    for seed in range(5):
        out = api.falsify(spec, seed=seed, budget=1500)
        assert out.simulations <= 1500 and out.simulations % 2 == 0  # a candidate is two rollouts
        if out.falsified:
            hits += 1
            a, b = out.traces[:, :, 0]
            assert np.all(np.abs(out.traces[:, 0, 0]) <= 1 + 1e-9)
            assert np.allclose(a, rollout_by_hand(a[0], out.inputs[0, :, 0]))
            assert np.allclose(b, rollout_by_hand(b[0], out.inputs[1, :, 0]))
            assert (a - b).max() > 19
    assert hits >= 4


@pytest.mark.parametrize("optimizer", sorted(KNOWN))
@pytest.mark.parametrize("c", [10, 10.5])
def test_a_property_that_holds_is_never_falsified(optimizer, c):
    # c = 10 holds with robustness 0 on the trace u = 1, 1, ... (a boundary: the Boolean semantics decides).
    spec = walk(c)
    for seed in range(5):
        out = api.falsify(spec, optimizer=optimizer, seed=seed, budget=200)
        assert not out.falsified and out.verdict is Verdict.UNKNOWN and out.certainty is Certainty.NOT_PROVED
        assert "not falsified" in out.message and out.roles == (TraceRole.CLOSEST,)
        assert out.robustness >= c - N - 1e-12
        assert out.simulations <= 200


class _Counter:
    """Counts the rollouts the simulator runs (rows of each batch), beside the search's own count."""

    def __init__(self, monkeypatch):
        self.n = 0
        real = sim_module.simulate

        def counting(system, x0, inputs):
            self.n += int(np.prod(np.shape(x0)[:-1]))
            return real(system, x0, inputs)

        monkeypatch.setattr(sim_module, "simulate", counting)
        monkeypatch.setattr(falsify_module, "simulate", counting)


@pytest.mark.parametrize("optimizer", sorted(KNOWN))
@pytest.mark.parametrize("budget", [2, 3, 7, 41, 150])
def test_the_budget_is_never_exceeded(monkeypatch, optimizer, budget):
    for text, m in ((WALK.format(c=10.5), 1), (PAIR.format(c=30), 2)):
        if budget < 2 * m:
            continue
        counter = _Counter(monkeypatch)
        out = api.falsify(api.loads(text), optimizer=optimizer, budget=budget, seed=3)
        assert counter.n == out.simulations <= budget
        assert budget - out.simulations < 2 * m  # it used what it had (one candidate's worth may stay unused)


@pytest.mark.parametrize("optimizer", sorted(KNOWN))
@pytest.mark.parametrize("budget", [2, 3, 5])
def test_the_confirmation_fits_in_the_budget(monkeypatch, optimizer, budget):
    # x[0] = 0 > -1: every candidate violates at once, so the search stops at its first one and
    # the confirmation's rollout must still fit.
    counter = _Counter(monkeypatch)
    out = api.falsify(walk(-1), optimizer=optimizer, budget=budget, seed=0)
    assert out.falsified and counter.n == out.simulations <= budget


def test_the_confirmation_is_counted(monkeypatch):
    counter = _Counter(monkeypatch)
    out = api.falsify(walk(2), budget=100, optimizer="random", seed=0)
    assert out.falsified and counter.n == out.simulations
    assert out.simulations > out.simulations_to_falsify  # the confirmation rollout came after it


@pytest.mark.parametrize("optimizer", ["de", "random", "cma"])
def test_a_requirement_every_input_violates_ends_after_one_candidate_and_its_confirmation(monkeypatch, optimizer):
    """The first population is rolled out a candidate at a time, doubling: with x[0] = 0 > -1 the
    first candidate violates, so the run costs 2 rollouts (it was the whole population, 10, and the
    confirmation: 11), counted in the simulator."""
    if optimizer == "cma":
        pytest.importorskip("cma")
    counter = _Counter(monkeypatch)
    out = api.falsify(walk(-1), optimizer=optimizer, budget=100, seed=0)
    assert out.falsified and out.simulations_to_falsify == 1 and counter.n == out.simulations == 2


def test_an_easy_requirement_costs_a_few_rollouts_not_a_population():
    """x <= 2 throughout: most inputs violate it, not all. The first batches of 1, 2, 4 find a
    counterexample within a handful of rollouts at the median over seeds (a whole first population
    of 10 cost 11 each time), and never more than the population and its confirmation."""
    text = WALK.format(c=2)
    sims = []
    for seed in range(12):
        out = api.falsify(api.loads(text), optimizer="de", budget=200, seed=seed)
        if out.falsified:
            sims.append(out.simulations)
    assert len(sims) == 12 and sorted(sims)[len(sims) // 2] <= 6 and max(sims) <= 11, sims


def test_a_budget_below_one_candidate_and_its_confirmation_is_refused(capsys, tmp_path):
    f = tmp_path / "pair.hstl"
    f.write_text(PAIR.format(c=30))
    assert main(["falsify", str(f), "--budget", "3"]) == 2
    assert "at least 4" in capsys.readouterr().err


@pytest.mark.parametrize("formula,where", [
    ("exists a. G[0, 10] (a.x <= 9)", "starts with 'exists'"),
    ("forall a. exists b. G[0, 10] (a.x <= b.x)", "has 'exists' after"),
])
def test_a_prefix_with_exists_is_refused_pointing_to_verify(capsys, tmp_path, formula, where):
    f = tmp_path / "e.hstl"
    f.write_text(WALK.format(c=9).replace("forall a. G[0, 10] (a.x <= 9)", formula))
    assert main(["falsify", str(f)]) == 2
    err = capsys.readouterr().err
    assert where in err and "hypercheck verify" in err
    assert main(["falsify", str(f), "--json"]) == 2
    doc = json.loads(capsys.readouterr().out)
    assert doc["verdict"] == "error" and doc["command"] == "falsify" and _check(doc, SCHEMA) == []


def _run_json(args, capsys):
    code = main(args)
    return code, json.loads(capsys.readouterr().out)


@pytest.fixture
def walk_files(tmp_path):
    bad, good = tmp_path / "bad.hstl", tmp_path / "good.hstl"
    bad.write_text(WALK.format(c=7))
    good.write_text(WALK.format(c=10.5))
    return bad, good


def test_exit_codes_and_documents_follow_the_schema(capsys, walk_files):
    bad, good = walk_files
    code, doc = _run_json(["falsify", str(bad), "--json", "--budget", "300"], capsys)
    assert code == 1 and _check(doc, SCHEMA) == []
    assert doc["verdict"] == "violated" and doc["falsified"] and doc["robustness"] < 0
    assert doc["traces"]["a"]["role"] == "counterexample"
    assert doc["progress"][-1]["robustness"] == doc["robustness"]
    assert all(p["simulations"] <= doc["simulations"] for p in doc["progress"])
    code, doc = _run_json(["falsify", str(good), "--json", "--budget", "100", "--optimizer", "random"], capsys)
    assert code == 3 and _check(doc, SCHEMA) == []
    assert doc["verdict"] == "unknown" and doc["certainty"] == "no counterexample found" and not doc["falsified"]
    assert doc["simulations_to_falsify"] is None and doc["traces"]["a"]["role"] == "closest"
    assert main(["falsify", str(good), "--budget", "100"]) == 3
    assert "not falsified" in capsys.readouterr().out


def _without_timings(doc: dict) -> dict:
    return {k: v for k, v in doc.items() if k != "timings"}


@pytest.mark.parametrize("optimizer", sorted(KNOWN))
def test_the_same_seed_gives_the_same_document(capsys, walk_files, optimizer):
    bad, _ = walk_files
    args = ["falsify", str(bad), "--json", "--budget", "200", "--seed", "5", "--optimizer", optimizer]
    _, one = _run_json(args, capsys)
    _, two = _run_json(args, capsys)
    assert json.dumps(_without_timings(one)) == json.dumps(_without_timings(two))
    _, other = _run_json(args[:-4] + ["--seed", "6", "--optimizer", optimizer], capsys)
    assert other["seed"] == 6


def test_parallel_evaluation_gives_the_same_answer(capsys, walk_files):
    bad, _ = walk_files
    args = ["falsify", str(bad), "--json", "--budget", "200"]
    _, one = _run_json(args, capsys)
    _, par = _run_json(args + ["-j", "2"], capsys)
    assert json.dumps(_without_timings(one)) == json.dumps(_without_timings(par))


def test_piecewise_constant_inputs_hold_between_control_points():
    out = api.falsify(walk(7), budget=300, control_points=2, interpolation="constant", seed=1)
    assert out.falsified and out.control_points == 2
    u = out.inputs[0, :, 0]
    assert np.all(u[:5] == u[0]) and np.all(u[5:] == u[5])


def test_out_and_plot_write_the_counterexample(capsys, tmp_path, walk_files):
    pytest.importorskip("matplotlib")
    bad, _ = walk_files
    csv, png = tmp_path / "cx.csv", tmp_path / "cx.png"
    assert main(["falsify", str(bad), "--out", str(csv), "--plot", str(png)]) == 1
    assert png.read_bytes().startswith(b"\x89PNG")
    from hypercheck.traceio import read_signals

    spec = api.load(bad)
    states = read_signals(csv, spec.system.state_names, "traces")
    code = main(["monitor", str(bad), "--traces", str(csv)])
    assert code == 1 and states.values[0, :, 0].max() > 7  # the written trace is violated, per the monitor


def test_closest_traces_are_not_written_to_a_csv(capsys, tmp_path, walk_files):
    _, good = walk_files
    csv = tmp_path / "c.csv"
    assert main(["falsify", str(good), "--budget", "60", "--out", str(csv)]) == 3
    text = " ".join(capsys.readouterr().out.split())
    assert not csv.exists() and f"{csv} not written" in text


def test_progress_events_report_the_lowest_robustness_by_simulations():
    events = []
    with listening(events.append):
        out = api.falsify(walk(10.5), budget=120, seed=2)
    sims = [e.simulations for e in events if e.kind == "falsify"]
    lows = [e.best for e in events if e.kind == "falsify"]
    assert sims == sorted(sims) and sims[-1] == out.simulations <= 120
    assert all(a >= b for a, b in zip(lows, lows[1:])) and lows[-1] == out.robustness


def test_cma_without_the_package_is_a_clear_error(monkeypatch, capsys, walk_files):
    import sys

    bad, _ = walk_files
    monkeypatch.setitem(sys.modules, "cma", None)  # as if not installed
    assert main(["falsify", str(bad), "--optimizer", "cma"]) == 2
    err = capsys.readouterr().err
    assert "needs the cma package" in err and "hypercheck[cma]" in err


def test_bad_api_arguments_are_usage_errors():
    from hypercheck.errors import UsageError

    for kw in ({"budget": 0}, {"optimizer": "nelder"}, {"interpolation": "cubic"}, {"control_points": 0},
               {"jobs": 0}):
        with pytest.raises(UsageError):
            api.falsify(walk(7), **kw)


def test_the_report_says_what_was_found_and_how_many_simulations_it_took():
    out = api.falsify(walk(10.5), budget=50, seed=0)
    text = " ".join(api.report(out, width=200).split())
    assert "unknown: not falsified within the budget" in text and f"{out.simulations} of 50" in text
    assert "NOT proved" in text and "closest" in text
    out = api.falsify(walk(7), budget=300, seed=0)
    text = " ".join(api.report(out, width=200).split())
    assert "violated: falsified" in text and f"({out.simulations_to_falsify} to the counterexample)" in text


_LEAVES = """system jump{source}
  state x in [0, 1]
  input u in [0, 1]
{next}  init x = 0
end
horizon 4
formula forall a. G[0, 4] (a.x <= 0.5)
"""


def test_when_every_rollout_leaves_the_bounds_falsify_says_where(tmp_path, capsys):
    """x jumps by 5 + u at the first step, past its bound of 1: no rollout is a trace of the system.
    The report used to say 'robustness none (no trace of the system reached)' and the JSON had no
    warning; now the warning names the trace, the state, the step and the value, and says to widen."""
    spec = tmp_path / "jump.hstl"
    spec.write_text(_LEAVES.format(source="", next="  next x = x + 5 + u\n"))
    code = main(["falsify", str(spec), "--budget", "60", "--seed", "1", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 3 and doc["verdict"] == "unknown" and doc["robustness"] is None, doc  # not falsified, not proved
    (w,) = [w for w in doc["warnings"] if "stayed in the state bounds" in w]
    assert "trace a, state x at step 1: " in w and "> 1" in w and "widen the bounds" in w, w
    value = float(w.split("step 1: ")[1].split(" >")[0])
    assert 5 <= value <= 6, w  # x = 0 + 5 + u with u in [0, 1]


def test_a_black_box_is_not_sent_to_verify(tmp_path, capsys):
    """verify refuses a black box, so falsify's 'not proved' does not point there for one."""
    (tmp_path / "jumpy.py").write_text(
        "import numpy as np\n"
        "def jump(x0, u):\n"
        "    n, N, _ = u.shape\n"
        "    x = np.empty((n, N + 1, 1)); x[:, 0] = x0\n"
        "    for t in range(N):\n"
        "        x[:, t + 1] = x[:, t] + 5 + u[:, t]\n"
        "    return x\n")
    spec = tmp_path / "jump.hstl"
    spec.write_text(_LEAVES.format(source=' from "jumpy:jump"', next="  step 1\n"))
    code = main(["falsify", str(spec), "--budget", "30", "--seed", "1", "--allow-python"])
    out = capsys.readouterr().out
    assert code == 3, out  # a black box's search that finds nothing is not a verdict
    out = " ".join(out.replace("│", " ").split())
    assert "a black box cannot be verified" in out and "'hypercheck verify' can prove it" not in out, out
    assert "stayed in the state bounds" in out, out


def test_the_first_bound_violation_is_the_earliest_step_over_the_traces():
    from hypercheck.semantics.traces import first_bound_violation

    spec = api.loads(_LEAVES.format(source="", next="  next x = x + 5 + u\n").replace(
        "state x in [0, 1]", "state x in [0, 1], y in [-2, 2]").replace("next x", "next y = y\n  next x").replace(
        "init x = 0", "init x = 0, y = 0"), "two.hstl")
    s = np.zeros((2, 5, 2))
    assert first_bound_violation(spec.system, s, ["a", "b"]) is None
    s[0, 3, 0] = 7.5  # a leaves at step 3 ...
    s[1, 2, 1] = -3.0  # ... b earlier, at step 2, below its bound
    assert first_bound_violation(spec.system, s, ["a", "b"]) == "trace b, state y at step 2: -3 < -2"
    s[1, 2, 1] = 0.0
    s[0, 1, 1] = np.nan
    assert first_bound_violation(spec.system, s, ["a", "b"]) == "trace a, state y at step 1: not finite"
