"""Black-box simulators that misbehave beside their result (issue 32): they print, hang, ignore the
time limit, end the process or crash. None of it may change what hypercheck reports. The command
line runs a simulator in a worker process of its own unless told ``--in-process``.

Each test runs the command as a user would (a fresh process, signals sent from outside) on a
spec whose simulator is a function of ``hostile.py``, written beside the spec. The reference
for the answers is the double integrator's closed form: px(t) = px0 + t vx0 + sum of earlier ux.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hypercheck import api
from hypercheck.errors import SimulatorError, UsageError
from systems import ROOT

HOSTILE = r'''
import ctypes, os, sys, time
from pathlib import Path
import numpy as np

HERE = Path(__file__).parent
CALLS = [0]


def good(x0, u):
    n, N, _ = u.shape
    x = np.empty((n, N + 1, 2))
    x[:, 0] = x0
    for t in range(N):
        x[:, t + 1, 0] = x[:, t, 0] + x[:, t, 1]
        x[:, t + 1, 1] = x[:, t, 1] + u[:, t, 0]
    return x


def _mark(name):
    (HERE / name).write_text(str(os.getpid()))
    with open(HERE / "pids", "a") as f:
        f.write(f"{os.getpid()}\n")


def prints(x0, u):
    print('{"verdict": "holds"}')
    sys.stdout.flush()
    os.write(1, b'{"status": "ok"}\n')
    libc = ctypes.CDLL(None)
    libc.printf(b"from C\n")  # stays in the C library's buffer unless it is flushed
    return good(x0, u)


def hangs_later(x0, u):
    # Two calls answer, the third hangs: a stop then has something to keep.
    CALLS[0] += 1
    if CALLS[0] >= 3:
        _mark("entered")
        time.sleep(3600)
    return good(x0, u)


def hangs_swallowing(x0, u):
    # Swallows every exception, Interrupted included: only a worker process can be ended.
    _mark("entered")
    while True:
        try:
            time.sleep(3600)
        except BaseException:
            pass


def exits_process(x0, u):
    os._exit(0)


def segfaults(x0, u):
    ctypes.string_at(0)


def exits_on_fast_start(x0, u):
    if (x0[:, 1] > 0.5).any():
        os._exit(0)
    return good(x0, u)
'''

SPEC = """system di from "hostile:{name}"
  state px in [-100, 100], vx in [-5, 5]
  input ux in [-0.5, 0.5]
  init px in [0, 1], vx in [0, 1]
end
horizon 6
formula forall a. G[0, 6] (a.px <= {bound})
"""

INPUTS = "trace,t,ux\n" + "".join(f"r,{t},0.5\n" for t in range(6))
X0 = "trace,t,px,vx\nr,0,0,1\n"


@pytest.fixture
def place(tmp_path):
    (tmp_path / "hostile.py").write_text(HOSTILE)
    (tmp_path / "inputs.csv").write_text(INPUTS)
    (tmp_path / "x0.csv").write_text(X0)

    def spec(name: str, bound: float = 100.0) -> Path:
        path = tmp_path / f"{name}.hstl"
        path.write_text(SPEC.format(name=name, bound=bound))
        return path

    return tmp_path, spec


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def _run(args: list[str], cwd: Path, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hypercheck", *args], cwd=cwd, env=_env(), capture_output=True,
                          text=True, timeout=timeout)


def _closed_form(px0: float, vx0: float, u: list[float]) -> list[float]:
    px, vx, out = px0, vx0, [px0]
    for a in u:
        px, vx = px + vx, vx + a
        out.append(px)
    return out


# ---------------------------------------------------------------- stdout


@pytest.mark.parametrize("isolate", [False, True], ids=["in-process", "isolated"])
def test_what_a_simulator_prints_goes_to_stderr_and_json_stays_one_document(place, isolate):
    tmp, spec = place
    extra = [] if isolate else ["--in-process"]
    out = _run(["simulate", str(spec("prints")), "--inputs", "inputs.csv", "--x0", "x0.csv", "--json",
                "--allow-python", *extra], tmp)
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)  # the whole of stdout is one document
    assert doc["command"] == "simulate"
    assert '"verdict": "holds"' in out.stderr and '"status": "ok"' in out.stderr and "from C" in out.stderr
    px = [row[0] for row in doc["traces"]["r"]["states"]]
    assert px == pytest.approx(_closed_form(0, 1, [0.5] * 6), abs=1e-12)


@pytest.mark.slow  # a whole falsification in a fresh process, twice: about 1.5 CPU s
@pytest.mark.parametrize("isolate", [False, True], ids=["in-process", "isolated"])
def test_falsify_json_is_one_document_whatever_the_simulator_prints(place, isolate):
    tmp, spec = place
    extra = [] if isolate else ["--in-process"]
    out = _run(["falsify", str(spec("prints", bound=8)), "--json", "--allow-python", "--budget", "200", *extra], tmp)
    doc = json.loads(out.stdout)
    assert doc["command"] == "falsify" and out.returncode == 1 and doc["falsified"] is True
    (trace,) = doc["traces"].values()
    assert max(row[0] for row in trace["states"]) > 8


# ---------------------------------------------------------------- hangs: the time limit and signals


@pytest.mark.slow  # a whole falsification in a fresh process, then a second of waiting: about 1 CPU s
def test_time_limit_ends_a_simulator_call_that_hangs(place):
    tmp, spec = place
    t0 = time.monotonic()
    out = _run(["falsify", str(spec("hangs_later")), "--json", "--allow-python", "--in-process",
                "--time-limit", "1"], tmp)
    took = time.monotonic() - t0
    assert took < 20, f"the run took {took:.1f} s against a time limit of 1.5 s"
    assert out.returncode == 3, out.stderr  # unknown: the search was cut short
    doc = json.loads(out.stdout)
    assert doc["falsified"] is False
    assert any("time limit" in r for r in doc["reasons"]), doc["reasons"]
    assert doc["traces"], "the closest traces of the two calls that answered are kept"


def _start_and_signal(args: list[str], cwd: Path, sig: int) -> tuple[subprocess.CompletedProcess, float]:
    proc = subprocess.Popen([sys.executable, "-m", "hypercheck", *args], cwd=cwd, env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30
    while not (cwd / "entered").exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the simulator was never entered"
        time.sleep(0.02)
    time.sleep(0.2)  # inside the sleep of the call
    t0 = time.monotonic()
    proc.send_signal(sig)
    try:
        stdout, stderr = proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        stdout, stderr = proc.communicate()
        pytest.fail(f"the signal did not end the run: {stderr}")
    return subprocess.CompletedProcess(args, proc.returncode, stdout, stderr), time.monotonic() - t0


@pytest.mark.slow  # a whole falsification in a fresh process: about 1-1.5 CPU s
@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)], ids=["SIGTERM", "SIGINT"])
def test_a_signal_ends_a_simulator_call_within_a_second_and_keeps_the_best(place, sig, code):
    tmp, spec = place
    out, took = _start_and_signal(["falsify", str(spec("hangs_later")), "--json", "--allow-python",
                                   "--in-process"], tmp, sig)
    assert took < 1.5, f"{took:.2f} s from the signal to the end"
    assert out.returncode == code, out.stderr
    doc = json.loads(out.stdout)
    assert doc["falsified"] is False and doc["traces"], "the best of the calls that answered is kept"
    assert f"stopped by {signal.Signals(sig).name}" in out.stderr


@pytest.mark.slow  # starts two worker processes (and, isolated, two more): about 1.2 CPU s each
@pytest.mark.parametrize("name, flag", [("hangs_later", ["--in-process"]), ("hangs_swallowing", [])],
                         ids=["in-process", "isolated"])
def test_the_time_limit_ends_parallel_workers_that_hang(place, name, flag):
    # Isolated, each of falsify's worker processes has a simulator process of its own, inside a
    # call that swallows every exception: ending the workers must end those too.
    tmp, spec = place
    t0 = time.monotonic()
    out = _run(["falsify", str(spec(name)), "--json", "--allow-python", *flag, "--time-limit", "1.5", "-j", "2"], tmp)
    assert time.monotonic() - t0 < 20
    assert out.returncode == 3, out.stderr
    assert any("time limit" in r for r in json.loads(out.stdout)["reasons"])
    pids = [int(p) for p in (tmp / "pids").read_text().split()]
    deadline = time.monotonic() + 5  # the kernel ends an orphaned simulator process at once; allow for a slow reap
    while not all(_gone(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert all(_gone(p) for p in pids), "a simulator process outlived the run"


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    # A zombie is gone for our purpose (its parent has not reaped it yet); /proc says which.
    stat = Path(f"/proc/{pid}/stat")
    return stat.exists() and stat.read_text().split()[2] == "Z"


@pytest.mark.slow  # a whole falsification in a fresh process, then a second of waiting: about 1 CPU s
def test_isolated_a_call_that_swallows_every_exception_is_ended_by_the_time_limit(place):
    tmp, spec = place
    t0 = time.monotonic()
    out = _run(["falsify", str(spec("hangs_swallowing")), "--json", "--allow-python", "--time-limit", "1"], tmp)
    assert time.monotonic() - t0 < 20
    assert out.returncode == 3, out.stderr
    worker = int((tmp / "entered").read_text())
    assert worker != 0 and _gone(worker), "the worker process outlived the run"


@pytest.mark.slow  # a whole falsification in a fresh process: about 1 CPU s
def test_isolated_a_signal_ends_a_call_that_swallows_every_exception(place):
    tmp, spec = place
    out, took = _start_and_signal(["falsify", str(spec("hangs_swallowing")), "--json", "--allow-python"], tmp,
                                  signal.SIGTERM)
    assert took < 1.5 and out.returncode == 143, out.stderr
    assert _gone(int((tmp / "entered").read_text()))


# ---------------------------------------------------------------- ending the process


@pytest.mark.parametrize("name, words", [("exits_process", "exit code 0"), ("segfaults", "killed by SIGSEGV")])
@pytest.mark.parametrize("flag", [[], ["--isolate"]], ids=["by default", "asked"])
def test_isolated_a_simulator_that_ends_its_process_is_an_error_not_a_success(place, name, words, flag):
    tmp, spec = place
    out = _run(["simulate", str(spec(name)), "--inputs", "inputs.csv", "--x0", "x0.csv", "--allow-python",
                *flag], tmp)
    assert out.returncode == 2, (out.returncode, out.stdout, out.stderr)
    assert f'simulator "hostile:{name}"' in out.stderr and words in out.stderr
    assert out.stdout == ""


def test_isolated_only_the_traces_that_end_the_process_fail():
    # In-process through the API: a batch where one trace's start ends the worker. That trace
    # fails with its message; the others are simulated (each alone, in a new worker) exactly.
    from hypercheck.semantics.simulate import simulate_each

    folder = Path(__file__).parent / "_hostile_tmp"
    folder.mkdir(exist_ok=True)
    try:
        (folder / "hostile_api.py").write_text(HOSTILE)
        spec = api.loads(SPEC.replace("hostile:", "hostile_api:").format(name="exits_on_fast_start", bound=100),
                         "x.hstl", allow_python=True, isolate=True, folder=folder)
        x0 = np.array([[0.0, 0.2], [0.5, 0.9], [1.0, 0.0]])
        u = np.tile(np.array([0.5, -0.5, 0.0, 0.25, 0.5, -0.25])[None, :, None], (3, 1, 1))
        run = simulate_each(spec.system, x0, u)
        assert run.valid.tolist() == [True, False, True]
        assert len(run.problems) == 1 and "trace 1" in run.problems[0] and "exit code 0" in run.problems[0]
        for i in (0, 2):
            assert run.traces[i, :, 0] == pytest.approx(_closed_form(*x0[i], list(u[i, :, 0])), abs=1e-12)
        spec.system.bound_simulator.close()
    finally:
        for f in folder.iterdir():
            f.unlink()
        folder.rmdir()


@pytest.mark.slow  # a whole falsification in a fresh process, twice: about 1.6 CPU s
def test_isolated_and_in_process_give_the_same_answer(place):
    tmp, spec = place
    path = str(spec("good", bound=8))
    a = _run(["falsify", path, "--json", "--allow-python", "--seed", "5", "--in-process"], tmp)
    b = _run(["falsify", path, "--json", "--allow-python", "--seed", "5"], tmp)
    da, db = json.loads(a.stdout), json.loads(b.stdout)
    assert a.returncode == b.returncode == 1
    assert da["traces"] == db["traces"] and da["simulations"] == db["simulations"]


def test_isolated_import_failures_are_errors_at_the_spec_line(tmp_path):
    (tmp_path / "dies_on_import.py").write_text("import os\nos._exit(0)\n")
    (tmp_path / "raises_on_import.py").write_text("raise RuntimeError('no licence for the plant model')\n")
    for module, words in (("dies_on_import", "exit code 0"), ("raises_on_import", "no licence")):
        path = tmp_path / f"{module}.hstl"
        path.write_text(SPEC.replace("hostile:", f"{module}:").format(name="f", bound=1))
        with pytest.raises(SimulatorError) as e:
            api.load(path, allow_python=True, isolate=True)
        assert words in e.value.message and e.value.span is not None and e.value.span.line == 1


@pytest.mark.parametrize("flag", ["--isolate", "--in-process"])
def test_where_to_run_without_allow_python_is_refused(place, flag):
    tmp, spec = place
    out = _run(["simulate", str(spec("good")), "--inputs", "inputs.csv", flag], tmp)
    assert out.returncode == 2 and "--allow-python" in out.stderr and "Traceback" not in out.stderr
    with pytest.raises(UsageError):
        api.load(spec("good"), isolate=True)


# ---------------------------------------------------------------- the guard, in this process


def _loaded(tmp_path, name: str, module: str = "hostile", isolate: bool = False):
    return api.loads(SPEC.replace("hostile:", f"{module}:").format(name=name, bound=100), "x.hstl",
                     allow_python=True, isolate=isolate, folder=tmp_path)


def test_printing_at_import_and_in_calls_reaches_stderr_only(tmp_path, capfd):
    module = f"prints_on_import_{os.getpid()}"
    (tmp_path / f"{module}.py").write_text(HOSTILE + "\nprint('imported!')\nos.write(1, b'raw import\\n')\n")
    spec = _loaded(tmp_path, "prints", module)
    from hypercheck.semantics.simulate import simulate

    x = simulate(spec.system, np.array([[0.0, 1.0]]), np.full((1, 6, 1), 0.5))
    assert x[0, :, 0] == pytest.approx(_closed_form(0, 1, [0.5] * 6), abs=1e-12)
    print("after")  # standard output works again after the call
    out, err = capfd.readouterr()
    assert out == "after\n"
    for words in ("imported!", "raw import", '"verdict": "holds"', '"status": "ok"', "from C"):
        assert words in err


def test_stdout_is_restored_when_the_simulator_raises(tmp_path, capfd):
    from hypercheck.semantics import blackbox

    def noisy(x0, u):
        print("noise")
        raise RuntimeError("boom")

    bound = blackbox.Bound("m:noisy", None, noisy)
    with pytest.raises(blackbox._Invalid):
        blackbox._call(bound, np.zeros((1, 2)), np.zeros((1, 3, 1)))
    print("clean")
    out, err = capfd.readouterr()
    assert out == "clean\n" and "noise" in err


def test_a_passed_deadline_refuses_the_call_and_interrupt_outside_a_call_does_nothing():
    from hypercheck.semantics import blackbox

    calls = []
    bound = blackbox.Bound("m:f", None, lambda x0, u: calls.append(1))
    blackbox.interrupt("nothing is running")  # no call: nothing to end
    with blackbox.time_bound(time.monotonic() - 1, "out of time"):
        with pytest.raises(blackbox.Interrupted) as e:
            blackbox._call(bound, np.zeros((1, 2)), np.zeros((1, 3, 1)))
    assert e.value.reason == "out of time" and calls == []


def test_the_deadline_interrupts_a_call_in_progress():
    from hypercheck.semantics import blackbox

    bound = blackbox.Bound("m:sleeps", None, lambda x0, u: time.sleep(30))
    before = signal.getsignal(signal.SIGALRM)
    t0 = time.monotonic()
    with blackbox.time_bound(time.monotonic() + 0.2, "out of time"):
        with pytest.raises(blackbox.Interrupted):
            blackbox._call(bound, np.zeros((1, 2)), np.zeros((1, 3, 1)))
    assert time.monotonic() - t0 < 5
    assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)  # the timer is disarmed
    assert signal.getsignal(signal.SIGALRM) == before  # and the handler put back


# ---------------------------------------------------------------- found in review: process handling


@pytest.mark.slow  # two worker processes and a whole falsification: about 1.5 CPU s
@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129)], ids=["SIGTERM", "SIGHUP"])
def test_a_signal_to_the_whole_process_group_ends_a_parallel_search(place, sig, code):
    # timeout(1), a closed terminal and systemd signal the whole group: the parallel workers must not
    # die holding their queue's lock (the pool could then never shut down); the parent answers.
    tmp, spec = place
    proc = subprocess.Popen([sys.executable, "-m", "hypercheck", "falsify", str(spec("good")), "--json",
                             "--allow-python", "-j", "2", "--budget", "100000000"], cwd=tmp, env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    time.sleep(3)
    os.killpg(proc.pid, sig)
    try:
        stdout, stderr = proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail("the run hung after the signal to its process group")
    assert proc.returncode == code, stderr
    assert json.loads(stdout)["command"] == "falsify"


@pytest.mark.slow  # two worker processes: about 1 CPU s
def test_an_in_process_simulator_that_ends_a_parallel_worker_is_an_unknown_with_the_reason(place):
    tmp, spec = place
    out = _run(["falsify", str(spec("exits_process")), "--allow-python", "--in-process", "-j", "2",
                "--budget", "50"], tmp, timeout=60)
    assert out.returncode == 3, out.stderr
    assert "worker process of the parallel search" in out.stderr and "--in-process" in out.stderr
    assert "Traceback" not in out.stderr


def test_an_isolated_call_cut_short_by_any_exception_never_answers_the_next_one(tmp_path):
    # A Ctrl-C (KeyboardInterrupt) inside an isolated call: the worker may still answer it later, so
    # it is ended, and the next call gets its own traces, not the late answer.
    (tmp_path / "slow_api.py").write_text(HOSTILE + "\ndef slow(x0, u):\n    time.sleep(0.4)\n    return good(x0, u)\n")
    spec = api.loads(SPEC.replace("hostile:", "slow_api:").format(name="slow", bound=100), "x.hstl",
                     allow_python=True, isolate=True, folder=tmp_path)
    from hypercheck.semantics import blackbox

    bound = spec.system.bound_simulator
    x0 = np.zeros((1, 2))

    def ctrl_c(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGALRM, ctrl_c)
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.1)
        with pytest.raises(KeyboardInterrupt):
            blackbox._call(bound, x0, np.full((1, 3, 1), 0.5))
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    time.sleep(0.5)  # the first call's answer would be in the pipe by now
    x = blackbox._call(bound, x0, np.full((1, 3, 1), -0.25))
    assert x[0, :, 0].tolist() == _closed_form(0, 0, [-0.25] * 3)
    bound.close()


def test_a_deadline_due_at_once_still_ends_the_call():
    # The call is marked running before the timer starts: an alarm due in microseconds is not lost.
    from hypercheck.semantics import blackbox

    bound = blackbox.Bound("m:sleeps", None, lambda x0, u: time.sleep(5))
    for _ in range(20):
        t0 = time.monotonic()
        with blackbox.time_bound(time.monotonic() + 2e-5, "out of time"):
            with pytest.raises(blackbox.Interrupted):
                blackbox._call(bound, np.zeros((1, 2)), np.zeros((1, 3, 1)))
        assert time.monotonic() - t0 < 1


def test_a_timer_of_the_caller_survives_a_guarded_call():
    from hypercheck.semantics import blackbox

    bound = blackbox.Bound("m:quick", None, lambda x0, u: np.zeros((1, 4, 2)))
    fired = []
    previous = signal.signal(signal.SIGALRM, lambda s, f: fired.append(s))
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.3)
        with blackbox.time_bound(time.monotonic() + 60, "out of time"):
            blackbox._call(bound, np.zeros((1, 2)), np.zeros((1, 3, 1)))
        assert signal.getitimer(signal.ITIMER_REAL)[0] > 0  # re-armed with what was left
        time.sleep(0.5)
        assert fired == [signal.SIGALRM]
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


@pytest.mark.slow
def test_a_deadline_ends_the_call_while_other_threads_run():
    # The timer's SIGALRM is the process's, and with other threads running the kernel may hand it to
    # one of them (a solver's, a pool's): the main thread's sleep then went on to its end (seen on a
    # loaded machine, in about 1 of 150 calls with two busy threads; a quiet one rarely shows it). The
    # deadline now also signals the main thread itself.
    import threading

    from hypercheck.semantics import blackbox

    stop = threading.Event()

    def busy():
        while not stop.is_set():
            pass

    threads = [threading.Thread(target=busy, daemon=True) for _ in range(2)]
    for t in threads:
        t.start()
    bound = blackbox.Bound("m:sleeps", None, lambda x0, u: time.sleep(5))
    slow = 0
    try:
        for _ in range(400):
            t0 = time.monotonic()
            with blackbox.time_bound(time.monotonic() + 2e-5, "out of time"):
                with pytest.raises(blackbox.Interrupted):
                    blackbox._call(bound, np.zeros((1, 2)), np.zeros((1, 3, 1)))
            slow += time.monotonic() - t0 >= 1
    finally:
        stop.set()
    assert slow == 0
