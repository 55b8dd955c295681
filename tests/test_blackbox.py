"""Black-box systems (``system NAME from "module:attribute"``): the --allow-python gate, equal answers to the
equation versions of the same systems, and a message for every way a simulator can go wrong."""

from __future__ import annotations

import json
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import blackbox_models
from hypercheck import api
from hypercheck.errors import SimulatorError, SpecErrors, UnsupportedSpec
from hypercheck.lang.parse import parse
from hypercheck.lang.printer import to_text
from hypercheck.semantics import blackbox
from hypercheck.semantics.simulate import rollout, simulate, simulate_each, step
from hypercheck.traceio import SignalSet
from systems import ROOT

MODELS = Path(blackbox_models.__file__)


def black_box(text: str, reference: str, keep_equations: bool = False) -> str:
    """``text`` with its system named by ``reference``, and without its equations unless ``keep_equations``."""
    out = []
    for line in text.split("\n"):
        if line.startswith("system "):
            line += f' from "{reference}"'
        elif line.strip().startswith(("next ", "der ")) and not keep_equations:
            continue
        out.append(line)
    return "\n".join(out)


REACH = (ROOT / "specs/stlpy/reach_avoid.hstl").read_text()
UNICYCLE = (ROOT / "specs/unicycle/reaches_px4.hstl").read_text()
PAIRS = {"double_integrator": REACH, "unicycle": UNICYCLE}

DI = """system di from "blackbox_models:{name}"
  state px in [-100, 100], py in [-100, 100], vx in [-5, 5], vy in [-5, 5]
  input ux in [-0.5, 0.5], uy in [-0.5, 0.5]
  init px in [0, 1], py = 0, vx in [0, 1], vy = 0
end
horizon 5
formula forall a. G[0, 5] (a.px <= 50)
"""
DI_EQUATIONS = DI.replace(' from "blackbox_models:{name}"', "").replace(
    "  init", "  next px = px + vx\n  next py = py + vy\n  next vx = vx + ux\n  next vy = vy + uy\n  init")


def di(name: str, allow: bool = True):
    return api.loads(DI.format(name=name), "di.hstl", allow_python=allow)


def _inputs(spec, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo = np.array([u.lo for u in spec.system.inputs])
    hi = np.array([u.hi for u in spec.system.inputs])
    return rng.uniform(lo, hi, size=(n, spec.horizon, len(lo)))


def _span_text(text: str, span) -> str:
    return text.split("\n")[span.line - 1][span.column - 1 : span.end_column - 1]


# ---------------------------------------------------------------- the same system, two ways


@pytest.mark.parametrize("model", sorted(PAIRS))
def test_black_box_and_equation_versions_give_identical_traces_and_verdicts(model):
    equations = api.loads(PAIRS[model])
    boxed = api.loads(black_box(PAIRS[model], f"blackbox_models:{model}"), allow_python=True)
    assert boxed.system.update == () and equations.system.update  # the box really has no equations
    u = _inputs(equations, 25)
    if model == "unicycle":
        u[::2] = [equations.system.inputs[0].hi, equations.system.inputs[1].lo]  # full speed, turning right
    a, b = api.simulate(equations, u), api.simulate(boxed, u)
    assert np.array_equal(a.traces.values, b.traces.values)
    # monitor the whole set both ways: every quantifier ranges over all 25 traces
    ma, mb = api.monitor(equations, a.traces), api.monitor(boxed, b.traces)
    assert (ma.satisfied, ma.robustness) == (mb.satisfied, mb.robustness)
    # and trace by trace, so that both verdicts occur
    verdicts = [(api.monitor(equations, a.traces.values[i : i + 1]).satisfied,
                 api.monitor(boxed, b.traces.values[i : i + 1]).satisfied) for i in range(25)]
    assert all(x == y for x, y in verdicts)
    if model == "unicycle":  # the full-speed ones reach px > 4, the others do not
        assert {x for x, _ in verdicts} == {True, False}


def test_step_and_rollout_of_a_black_box_agree_with_the_equations():
    boxed, equations = di("double_integrator"), api.loads(DI_EQUATIONS)
    x = np.array([[0.5, 0.0, 0.25, 0.0], [1.0, 0.0, 1.0, 0.0]])
    u = np.array([[0.5, -0.5], [0.1, 0.2]])
    assert np.array_equal(step(boxed.system, x, u), step(equations.system, x, u))
    U = _inputs(equations, 2)
    got = [t.states for t in rollout(boxed.system, x, U)]
    assert np.array_equal(np.stack(got), simulate(equations.system, x, U))


def test_a_system_with_equations_and_a_simulator_simulates_with_the_simulator_and_decides_with_the_equations():
    text = black_box(DI_EQUATIONS, "blackbox_models:counted", keep_equations=True)
    spec = api.loads(text, allow_python=True)
    assert spec.system.update and spec.system.simulator == "blackbox_models:counted"
    blackbox_models.CALLS.clear()
    api.simulate(spec, _inputs(spec, 3), np.zeros((3, 4)))
    assert blackbox_models.CALLS == [3]
    # verify runs on the equations: no call of the simulator, and the verdict of the plain spec
    plain = api.loads(black_box(UNICYCLE, "nowhere_to_be_found:f", keep_equations=True))
    out = api.verify(plain, node_limit=1000)
    assert out.verdict == api.verify(api.loads(UNICYCLE), node_limit=1000).verdict == "violated"
    assert out.spec.system.simulator is None
    assert blackbox_models.CALLS == [3]


# ---------------------------------------------------------------- the gate


def test_without_allow_python_simulating_is_refused_at_the_from_string():
    text = DI.format(name="double_integrator")
    spec = api.loads(text)
    assert spec.system.bound_simulator is None
    x0, u = np.zeros((1, 4)), np.zeros((1, 5, 2))
    for run in (lambda: api.simulate(spec, u, x0), lambda: simulate(spec.system, x0, u),
                lambda: rollout(spec.system, x0, u), lambda: simulate_each(spec.system, x0, u)):
        with pytest.raises(SimulatorError) as e:
            run()
        assert "--allow-python" in e.value.message and "allow_python=True" in e.value.message
        assert _span_text(text, e.value.span) == '"blackbox_models:double_integrator"'


@pytest.mark.slow
def test_check_and_monitor_need_no_flag_and_never_import_the_module(tmp_path):
    marker = tmp_path / "imported"
    (tmp_path / "tripwire_mod.py").write_text(
        f"open({str(marker)!r}, 'w').close()\n"
        "import numpy as np\n"
        "def f(x0, u):\n    return np.repeat(x0[:, None, :], u.shape[1] + 1, axis=1)\n")
    spec_path = tmp_path / "spec.hstl"
    spec_path.write_text(DI.replace("blackbox_models:{name}", "tripwire_mod:f"))
    traces = tmp_path / "traces.csv"
    traces.write_text("trace,t,px,py,vx,vy\n" + "".join(f"a,{t},{t},0,1,0\n" for t in range(6)))
    cli = [sys.executable, "-m", "hypercheck"]
    r = subprocess.run([*cli, "check", str(spec_path)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    r = subprocess.run([*cli, "monitor", str(spec_path), "--traces", str(traces)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr  # px reaches 5 <= 50: holds
    spec = api.load(spec_path)
    assert api.monitor(spec, np.zeros((1, 6, 4))).satisfied
    assert not marker.exists() and "tripwire_mod" not in sys.modules
    # the tripwire works: allowing Python imports it
    r = subprocess.run([*cli, "simulate", str(spec_path), "--allow-python", "--inputs", str(traces_inputs(tmp_path)),
                        "--x0", str(traces)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert marker.exists()


def traces_inputs(folder: Path) -> Path:
    p = folder / "inputs.csv"
    p.write_text("trace,t,ux,uy\n" + "".join(f"a,{t},0.5,-0.25\n" for t in range(5)))
    return p


@pytest.mark.slow
def test_the_command_line_refuses_without_the_flag_and_simulates_with_it_from_the_specs_folder(tmp_path):
    shutil.copy(MODELS, tmp_path / "bbm_cli.py")  # found in the spec's folder, not on the test's sys.path
    boxed = tmp_path / "di.hstl"
    boxed.write_text(DI.replace("blackbox_models:{name}", "bbm_cli:double_integrator"))
    plain = tmp_path / "plain.hstl"
    plain.write_text(DI_EQUATIONS)
    inputs, x0 = traces_inputs(tmp_path), tmp_path / "x0.csv"
    x0.write_text("trace,t,px,py,vx,vy\na,0,0.5,0,0.75,0\n")
    cli = [sys.executable, "-m", "hypercheck", "simulate", "--inputs", str(inputs), "--x0", str(x0)]
    r = subprocess.run([*cli, str(boxed)], capture_output=True, text=True, cwd=tmp_path.parent)
    assert r.returncode == 2
    assert r.stderr.startswith(f"{boxed}:1:16: error: system 'di' is simulated by Python code")
    assert "runs only with --allow-python" in r.stderr and '^~~~' in r.stderr and "Traceback" not in r.stderr
    r = subprocess.run([*cli, str(boxed), "--allow-python", "--json"], capture_output=True, text=True,
                       cwd=tmp_path.parent)
    assert r.returncode == 0, r.stderr
    want = subprocess.run([*cli, str(plain), "--json"], capture_output=True, text=True)
    assert json.loads(r.stdout)["traces"] == json.loads(want.stdout)["traces"]


@pytest.mark.slow
def test_verify_and_synth_refuse_a_black_box_without_equations(tmp_path):
    text = black_box(UNICYCLE, "blackbox_models:unicycle")
    for allow in (False, True):
        spec = api.loads(text, allow_python=allow)
        for run in (api.verify, api.synth):
            with pytest.raises(UnsupportedSpec) as e:
                run(spec)
            assert "needs the system's equations" in e.value.message and "black box" in e.value.message
            assert _span_text(text, e.value.span) == '"blackbox_models:unicycle"'
    path = tmp_path / "u.hstl"
    path.write_text(text)
    r = subprocess.run([sys.executable, "-m", "hypercheck", "verify", str(path)], capture_output=True, text=True)
    assert r.returncode == 2 and f"{path}:3:22: error: verify needs the system's equations" in r.stderr, r.stderr


# ---------------------------------------------------------------- bad simulators

X0 = np.array([[0.5, 0, 0.25, 0], [0.5, 0, 0.75, 0], [1.0, 0, 0.0, 0]])


def _bad_inputs():
    u = np.zeros((3, 5, 2))
    u[1, 2, 0] = 0.5  # full throttle for trace b at t=2 (nan_after_full_throttle: nan from t=3)
    return SignalSet(("a", "b", "c"), ("ux", "uy"), u)


@pytest.mark.parametrize("name, trace, says", [
    ("raises", "a", "raised RuntimeError: the plant model diverged"),
    ("raises_on_fast_start", "b", "raised ValueError: initial speed too high"),
    ("wrong_shape", "a", "returned an array of shape (1, 5, 4) for 1 trace(s) of 5 step(s), not (1, 6, 4)"),
    ("returns_list", "a", "returned a list, not a numpy array of shape (1, 6, 4)"),
    ("complex_dtype", "a", "returned an array of dtype complex128, not of real numbers"),
    ("nan_after_full_throttle", "b", "returned nan for state 'px' at t=3 (and 2 more value(s) that are not finite)"),
    ("inf_in_vy", "c", "returned inf for state 'vy' at t=2"),
    ("wrong_start", "a", "its trace starts with state 'py' = 1, not at the initial state given to it (0)"),
    ("exits", "a", "raised SystemExit: 3"),
])
def test_a_bad_simulator_gets_a_message_naming_it_and_the_trace(name, trace, says):
    text = DI.format(name=name)
    spec = api.loads(text, allow_python=True)
    with pytest.raises(SimulatorError) as e:
        api.simulate(spec, _bad_inputs(), X0)
    assert e.value.message.startswith(f'simulator "blackbox_models:{name}", trace {trace}: {says}')
    assert _span_text(text, e.value.span) == f'"blackbox_models:{name}"'


def test_simulate_each_marks_the_bad_traces_and_keeps_the_good_ones():
    boxed, plain = di("nan_after_full_throttle"), api.loads(DI_EQUATIONS)
    u = _bad_inputs().values
    run = simulate_each(boxed.system, X0, u, labels=("a", "b", "c"))
    assert run.valid.tolist() == [True, False, True]
    assert np.isnan(run.traces[1]).all()
    assert np.array_equal(run.traces[[0, 2]], simulate(plain.system, X0, u)[[0, 2]])
    assert run.problems == ('simulator "blackbox_models:nan_after_full_throttle", trace b: returned nan for state'
                            " 'px' at t=3 (and 2 more value(s) that are not finite)",)
    # a batch that raises as a whole is split: only the trace that raises on its own is lost
    run = simulate_each(di("raises_on_fast_start").system, X0, u)
    assert run.valid.tolist() == [True, False, True] and "trace 1: raised ValueError" in run.problems[0]


def test_a_simulator_that_takes_one_trace_per_call_still_simulates_a_batch():
    u = _inputs(api.loads(DI_EQUATIONS), 4)
    x0 = np.tile(X0[:1], (4, 1))
    assert np.array_equal(simulate(di("one_at_a_time").system, x0, u),
                          simulate(api.loads(DI_EQUATIONS).system, x0, u))


def test_simulate_each_marks_equations_that_overflow():
    spec = api.loads("system s\n state x in [-1e300, 1e300]\n input u in [0, 1]\n next x = x * 1e200 + u\n"
                     " init x = 1\nend\nhorizon 3\n")
    run = simulate_each(spec.system, np.ones((2, 1)), np.array([[[0.0]] * 3, [[1.0]] * 3]) * 0)
    assert run.valid.tolist() == [False, False]
    assert run.problems[0] == "trace 0: state 'x' is inf at t=2 (the dynamics overflow)"
    ok = simulate_each(spec.system, np.zeros((1, 1)), np.zeros((1, 3, 1)))
    assert ok.valid.tolist() == [True] and ok.problems == ()


@pytest.mark.parametrize("reference, says", [
    ("no_such_module_xyz:f", "cannot import the simulator \"no_such_module_xyz:f\": ModuleNotFoundError"),
    ("blackbox_models:missing", "cannot find the simulator \"blackbox_models:missing\": AttributeError"),
    ("blackbox_models:NOT_CALLABLE", "the simulator \"blackbox_models:NOT_CALLABLE\" is a int, not a function"),
])
def test_a_simulator_that_cannot_be_bound_is_an_error_at_the_reference(reference, says):
    text = DI.replace("blackbox_models:{name}", reference)
    with pytest.raises(SimulatorError) as e:
        api.loads(text, allow_python=True)
    assert e.value.message.startswith(says)
    assert e.value.span.line == 1 and e.value.span.column == 16
    api.loads(text)  # without the flag nothing is imported, so nothing fails


def test_the_specs_folder_is_searched_first_and_a_module_that_fails_to_import_is_reported(tmp_path):
    (tmp_path / "bbm_folder.py").write_text(MODELS.read_text())
    (tmp_path / "broken_mod.py").write_text("raise ImportError('needs the plant library')\n")
    path = tmp_path / "di.hstl"
    path.write_text(DI.replace("blackbox_models:{name}", "bbm_folder:double_integrator"))
    with pytest.raises(SimulatorError) as e:
        api.loads(path.read_text(), str(path), allow_python=True)  # no folder given: only sys.path
    assert "ModuleNotFoundError" in e.value.message
    spec = api.load(path, allow_python=True)
    assert str(tmp_path) not in sys.path  # the folder was searched, not added for good
    assert np.array_equal(simulate(spec.system, X0, _bad_inputs().values),
                          simulate(api.loads(DI_EQUATIONS).system, X0, _bad_inputs().values))
    path.write_text(DI.replace("blackbox_models:{name}", "broken_mod:f"))
    with pytest.raises(SimulatorError) as e:
        api.load(path, allow_python=True)
    assert e.value.message == 'cannot import the simulator "broken_mod:f": ImportError: needs the plant library'
    assert str(tmp_path) in e.value.hint


def test_a_bound_system_pickles_as_its_reference_and_is_reimported():
    spec = di("double_integrator")
    again = pickle.loads(pickle.dumps(spec))
    assert again == spec and isinstance(again.system.bound_simulator, blackbox.Bound)
    assert again.system.bound_simulator.function is blackbox_models.double_integrator
    u = _bad_inputs().values
    assert np.array_equal(simulate(again.system, X0, u), simulate(spec.system, X0, u))


# ---------------------------------------------------------------- the language


def test_the_reference_round_trips_through_the_printer():
    text = DI.format(name="double_integrator")
    tree = parse(text)
    assert tree.items[0].simulator.reference == "blackbox_models:double_integrator"
    assert parse(to_text(tree)) == tree


def test_a_continuous_time_black_box_declares_its_period_with_step_alone():
    text = DI.format(name="double_integrator").replace("  init", "  step 0.1\n  init")
    s = api.loads(text).system
    assert (s.time, s.step, s.method, s.update) == ("continuous", 0.1, None, ())
    with pytest.raises(SpecErrors) as e:
        api.loads(text.replace("step 0.1", "step 0.1 method rk4"))
    assert "'method' applies to 'der' equations" in e.value.message
    assert (e.value.span.line, e.value.span.column) == (4, 19)


@pytest.mark.parametrize("reference", ["car", "mypkg.models:", ":car", "1pkg:car", "pkg..m:car", "a:b:c",
                                       "pkg/models.py:car", "my pkg:car", ""])
def test_a_malformed_reference_is_a_positioned_error(reference):
    text = DI.replace("blackbox_models:{name}", reference)
    with pytest.raises(SpecErrors) as e:
        api.loads(text)
    assert e.value.message == f'a simulator is named "module.path:attribute" (Python names), not "{reference}"'
    assert (e.value.span.line, e.value.span.column) == (1, 16)


def test_equations_given_with_a_simulator_must_cover_every_state():
    text = DI.format(name="double_integrator").replace("  init", "  next px = px + vx\n  init")
    with pytest.raises(SpecErrors) as e:
        api.loads(text)
    assert "state 'py' has no update" in [x.message for x in e.value.errors]


def test_check_summarises_the_simulator():
    text = DI.format(name="double_integrator")
    from hypercheck.present.summary import spec_summary

    system = spec_summary(api.loads(text))["system"]
    assert (system["simulator"], system["equations"], system["time"]) == (
        "blackbox_models:double_integrator", False, "discrete")
    assert "simulator" not in spec_summary(api.loads(DI_EQUATIONS))["system"]


def test_a_bad_simulator_on_the_command_line_is_exit_2_with_its_message_never_a_traceback(tmp_path):
    shutil.copy(MODELS, tmp_path / "bbm_bad.py")
    spec = tmp_path / "di.hstl"
    spec.write_text(DI.replace("blackbox_models:{name}", "bbm_bad:nan_after_full_throttle"))
    inputs = tmp_path / "inputs.csv"
    inputs.write_text("trace,t,ux,uy\n" + "".join(f"{k},{t},{0.5 if (k, t) == ('run2', 1) else 0},0\n"
                                                   for k in ("run1", "run2") for t in range(5)))
    x0 = tmp_path / "x0.csv"
    x0.write_text("trace,t,px,py,vx,vy\nrun1,0,0,0,0,0\nrun2,0,0,0,0,0\n")
    r = subprocess.run([sys.executable, "-m", "hypercheck", "simulate", str(spec), "--allow-python", "--inputs",
                        str(inputs), "--x0", str(x0)], capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.startswith(f'{spec}:1:16: error: simulator "bbm_bad:nan_after_full_throttle", trace run2:'
                               " returned nan for state 'px' at t=2")


def test_the_shipped_example_runs_its_model_from_the_specs_folder():
    path = ROOT / "specs/examples/blackbox_car.hstl"
    assert "car_model" not in sys.modules
    spec = api.load(path, allow_python=True)
    from hypercheck.traceio import read_signals

    inputs = read_signals(ROOT / "specs/examples/car_inputs.csv", spec.system.input_names, "inputs")
    out = api.simulate(spec, inputs)
    v = out.traces.values[:, :, 1]
    assert out.traces.ids == ("cruise", "floored")
    # full throttle: the speed rises towards the drag's limit sqrt(2 / 0.01) = 14.1 and passes the 12 of the formula
    assert (np.diff(v[1]) > 0).all() and 12 < v[1, -1] < np.sqrt(200)
    assert [api.monitor(spec, out.traces.values[i : i + 1]).satisfied for i in range(2)] == [True, False]


# ---------------------------------------------------------------- falsify on a black box


FALSIFIABLE = DI.replace("G[0, 5] (a.px <= 50)", "G[0, 5] (a.px <= 4)")  # px reaches 1 + 5 + 0.5 * 10 = 11 at most


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_falsify_finds_the_same_counterexample_on_the_black_box_and_on_the_equations(seed):
    """Same search, same seed: the black box and the equations give the same traces and verdict."""
    boxed = api.loads(FALSIFIABLE.format(name="double_integrator"), "di.hstl", allow_python=True)
    plain = api.loads(FALSIFIABLE.replace(' from "blackbox_models:{name}"', "").replace(
        "  init", "  next px = px + vx\n  next py = py + vy\n  next vx = vx + ux\n  next vy = vy + uy\n  init"))
    a = api.falsify(boxed, budget=400, seed=seed)
    b = api.falsify(plain, budget=400, seed=seed)
    assert a.falsified and b.falsified
    assert a.simulations == b.simulations and a.robustness == b.robustness
    np.testing.assert_array_equal(a.traces, b.traces)
    # The counterexample is a real one: px above 4 at some step, checked here by hand.
    assert (a.traces[0, :, 0] > 4).any()


def test_falsify_skips_the_rollouts_a_simulator_gets_wrong_and_goes_on():
    """nan after full throttle: those rollouts are not traces; the search still falsifies without them."""
    spec = api.loads(FALSIFIABLE.format(name="nan_after_full_throttle"), "di.hstl", allow_python=True)
    out = api.falsify(spec, budget=1000, seed=0)
    assert out.falsified
    assert np.isfinite(out.traces).all() and (out.traces[0, :, 0] > 4).any()
    assert (out.inputs[0, :, 0] < 0.5).all()  # the counterexample is one the simulator got right
    note = [w for w in out.warnings if "got" in w and "wrong" in w]
    assert note and "nan_after_full_throttle" in note[0], out.warnings


def test_falsify_without_allow_python_is_refused_at_the_from_string(tmp_path, capsys):
    from hypercheck.cli import main

    path = tmp_path / "di.hstl"
    path.write_text(FALSIFIABLE.format(name="double_integrator"))
    assert main(["falsify", str(path)]) == 2
    err = capsys.readouterr().err
    assert "--allow-python" in err and err.startswith(f"{path}:1:")
