"""The run's budget and stops: a total time limit, a per-solve one, SIGINT/SIGTERM, atomic files, closed pipes.

Nothing here measures time: a spent budget is a deadline already in the past, and a
stop is requested from inside a solve, so every assertion is about what the run did.
"""

from __future__ import annotations

import dataclasses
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
from hypercheck.cli import main
from hypercheck.errors import UsageError
from hypercheck.solve import backends, engine
from hypercheck.solve.backends import SolveStatus, SolverBackend
from hypercheck.solve.backends.highs import Highs, _Watch
from hypercheck.solve.encode import Linearised, Margins, Reference, encode
from hypercheck.solve.limits import Limits, clear_stop, request_stop, stop_requested
from hypercheck.solve.problem import Problem
from hypercheck.solve.progress import listening
from hypercheck.solve.verdict import SynthStatus, TraceRole, Verdict
from hypercheck.traceio import replacing, write_text

ROOT = Path(__file__).resolve().parent.parent
REACH = ROOT / "specs/stlpy/reach_avoid.hstl"
ANON = ROOT / "specs/paper/anonymity3.hstl"


@pytest.fixture(autouse=True)
def no_stop_left_over():
    clear_stop()
    yield
    clear_stop()


class Counting(SolverBackend):
    """A backend that counts its solves, and may run a hook before one (e.g. to request a stop)."""

    name = "counting"

    def __init__(self, inner: SolverBackend, before=None, after=None):
        self.inner = inner
        self.calls = 0
        self.before = before
        self.after = after

    def solve(self, problem, limits, *, hint=None):
        self.calls += 1
        if self.before is not None:
            self.before(self.calls)
        res = self.inner.solve(problem, limits, hint=hint)
        if self.after is not None:
            self.after(self.calls)
        return res

    def feasible_point(self, A, b, lo, hi):
        return self.inner.feasible_point(A, b, lo, hi)


# ---------------------------------------------------------------------------- Limits


def test_each_solve_gets_what_is_left_of_the_run_and_at_most_its_own_limit():
    spec = api.load(REACH)
    lim = Limits.of(spec.options, time_limit=100.0, solve_time_limit=5.0)
    assert lim.solve_seconds() == 5.0  # not started: the whole budget is left
    assert Limits.of(spec.options, time_limit=3.0).solve_seconds() == 3.0
    started = lim.started()
    assert started.started() is started  # the deadline is fixed once
    assert 99.0 < started.remaining() <= 100.0
    nearly = dataclasses.replace(lim, deadline=time.monotonic() + 0.5)
    assert nearly.solve_seconds() <= 0.5  # less left than the per-solve limit
    spent = dataclasses.replace(lim, deadline=time.monotonic() - 1.0)
    assert spent.solve_seconds() > 0  # never 0, which HiGHS refuses
    assert "100 s for the whole run ran out" in spent.stop_reason()
    assert Limits.of(spec.options).solve_seconds() is None
    assert Limits.of(spec.options).stop_reason() is None


@pytest.mark.parametrize("bad", [-1.0, 0.0, float("nan"), float("inf"), True, "5"])
def test_a_limit_that_is_not_a_positive_number_of_seconds_is_refused(bad):
    spec = api.load(REACH)
    for name in ("time_limit", "solve_time_limit"):
        with pytest.raises(UsageError, match=name):
            Limits.of(spec.options, **{name: bad})


def test_a_requested_stop_is_a_stop_reason_until_cleared():
    spec = api.load(REACH)
    lim = Limits.of(spec.options)
    request_stop("interrupted by SIGINT")
    assert stop_requested() and lim.stop_reason() == "interrupted by SIGINT"
    clear_stop()
    assert lim.stop_reason() is None


def test_the_spec_option_solve_time_limit_is_checked_like_time_limit(tmp_path):
    text = REACH.read_text() + "\noption solve_time_limit = 0\n"
    with pytest.raises(Exception, match="solve_time_limit must be positive"):
        api.loads(text, "x.hstl")
    spec = api.loads(REACH.read_text() + "\noption solve_time_limit = 2.5\n", "x.hstl")
    assert spec.options.solve_time_limit == 2.5 and spec.options.time_limit is None


# ---------------------------------------------------------------------------- the engine under a budget


def test_a_spent_budget_gives_unknown_without_solving():
    spec = api.load(REACH)
    spent = dataclasses.replace(Limits.of(spec.options, time_limit=7.0), deadline=time.monotonic() - 1.0)
    counting = Counting(backends.get("highs"))
    out = engine.synthesise(spec, spent, counting)
    assert counting.calls == 0
    assert out.status is SynthStatus.UNKNOWN
    assert any("7 s for the whole run ran out" in r for r in out.reasons)
    assert out.wall_clock_limited and any("wall-clock time limit" in w for w in out.warnings)
    v = engine.model_check(spec, spent, counting)
    assert counting.calls == 0 and v.verdict is Verdict.UNKNOWN


def test_a_stop_during_a_run_ends_it_at_the_next_solve_with_the_best_candidate():
    # 3-anonymity takes about 20 solves; a stop requested during the fourth leaves no more.
    spec = api.load(ANON)
    counting = Counting(backends.get("highs"), before=lambda n: n == 4 and request_stop("interrupted by SIGTERM"))
    out = engine.synthesise(spec, Limits.of(spec.options), counting)
    assert counting.calls == 4
    assert out.status is SynthStatus.UNKNOWN
    assert any("interrupted by SIGTERM" in r for r in out.reasons)
    assert "interrupted by SIGTERM" in out.message
    assert not out.wall_clock_limited  # a signal is not a time limit
    if out.traces is not None:  # a candidate reached is kept, and labelled as one
        assert set(out.roles) == {TraceRole.CANDIDATE}


def test_an_exact_answer_reached_before_the_stop_stands():
    spec = api.load(REACH)  # one MILP decides it; the stop comes once it has
    counting = Counting(backends.get("highs"), after=lambda n: request_stop("interrupted by SIGINT"))
    out = engine.synthesise(spec, Limits.of(spec.options), counting)
    assert counting.calls == 1
    assert out.status is SynthStatus.PLAN and out.traces is not None


def _anonymity_milp():
    from hypercheck.semantics.simulate import rollout
    from tests.test_backends import instances_of

    spec = api.load(ANON)
    n, inst = instances_of(spec, {})
    u = np.full((n, spec.horizon, 2), 0.5)
    x0 = np.tile(np.array(spec.system.init.lo), (n, 1))
    ref = Reference(np.stack([t.states for t in rollout(spec.system, x0, u)]), u)
    return spec, encode(Problem(spec, spec.body, n, inst), mode=Linearised(ref), margins=Margins("shared")).milp


def test_highs_stops_a_running_solve_when_a_stop_is_requested():
    spec, milp = _anonymity_milp()  # far from solved in its first callback
    request_stop("interrupted by SIGINT")
    res = Highs().solve(milp, Limits.of(spec.options))
    assert res.status is SolveStatus.INTERRUPTED  # neither infeasible nor a time limit


def test_a_per_solve_limit_is_a_time_limit_not_infeasibility():
    spec, milp = _anonymity_milp()
    res = Highs().solve(milp, Limits.of(spec.options, solve_time_limit=0.05))
    assert res.status is SolveStatus.TIME_LIMIT


@pytest.mark.slow
def test_a_running_milp_reports_incumbent_bound_gap_and_nodes(monkeypatch):
    spec, milp = _anonymity_milp()
    monkeypatch.setattr(_Watch, "EVERY", 0.0)
    seen = []
    with listening(seen.append):
        Highs().solve(milp, Limits.of(spec.options, solve_time_limit=0.5))
    milps = [e for e in seen if e.kind == "milp"]
    assert milps and all(e.nodes is not None and e.nodes >= 0 for e in milps)
    both = [e for e in milps if e.incumbent is not None and e.bound is not None]
    assert all(e.bound <= e.incumbent + 1e-6 * max(1.0, abs(e.incumbent)) for e in both)  # minimised
    assert all(e.gap is None or e.gap >= 0 for e in milps)


def test_the_status_line_words_of_a_running_milp():
    from hypercheck.present.report import milp_progress
    from hypercheck.solve.progress import Event

    assert milp_progress(Event("milp", "", incumbent=-0.5, bound=-0.75, gap=0.5, nodes=12)) == \
        "incumbent -0.5, bound -0.75, gap 50%, 12 nodes"
    assert milp_progress(Event("milp", "", bound=-1.0, nodes=0)).startswith("no solution yet, bound -1")


# ---------------------------------------------------------------------------- the command line


def test_time_limit_flags_are_checked(capsys):
    for flag, value in (("--time-limit", "-1"), ("--solve-time-limit", "0"), ("--solve-time-limit", "nan"),
                        ("--time-limit", "inf")):
        with pytest.raises(SystemExit) as exc:
            main(["synth", str(REACH), flag, value])
        assert exc.value.code == 2
        assert "positive number of seconds" in capsys.readouterr().err


def test_sigterm_during_synth_prints_the_candidate_writes_out_whole_and_exits_143(tmp_path, capsys, monkeypatch):
    out_file = tmp_path / "plan.json"
    real = Highs.solve
    calls = []

    def solve_then_signal(self, problem, limits, *, hint=None):
        calls.append(1)
        if len(calls) == 3:  # as if SIGTERM came while this solve ran
            os.kill(os.getpid(), signal.SIGTERM)
        return real(self, problem, limits, hint=hint)

    monkeypatch.setattr(Highs, "solve", solve_then_signal)
    before = signal.getsignal(signal.SIGTERM)
    code = main(["synth", str(ANON), "--out", str(out_file)])
    out, err = capsys.readouterr()
    assert code == 143
    assert signal.getsignal(signal.SIGTERM) is before  # the handler is put back
    assert "stopped by SIGTERM" in err
    assert "interrupted by SIGTERM" in " ".join(out.split())
    assert len(calls) <= 4  # the solve running when the signal came, at most (HiGHS's own re-check)
    doc = json.loads(out_file.read_text())
    assert doc["verdict"] == "unknown"
    assert [p.name for p in tmp_path.iterdir()] == ["plan.json"]  # no temporary file left behind


def test_a_second_sigint_stops_at_once(capsys, monkeypatch):
    real = Highs.solve

    def solve_then_signal(self, problem, limits, *, hint=None):
        os.kill(os.getpid(), signal.SIGINT)
        os.kill(os.getpid(), signal.SIGINT)
        return real(self, problem, limits, hint=hint)

    monkeypatch.setattr(Highs, "solve", solve_then_signal)
    assert main(["synth", str(ANON)]) == 130
    assert "interrupted" in capsys.readouterr().err


def test_a_file_is_replaced_whole_or_not_at_all(tmp_path):
    target = tmp_path / "plan.csv"
    target.write_text("old\n")
    with pytest.raises(RuntimeError):
        with replacing(target) as tmp:
            tmp.write_text("half of a new fi")
            raise RuntimeError("interrupted while writing")
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["plan.csv"]
    write_text(target, "new\n")
    assert target.read_text() == "new\n"
    assert (target.stat().st_mode & 0o777) == 0o666 & ~_umask()


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


LONG = """
system walker
  state x in [-100000, 100000]
  input u in [-1, 1]
  next x = x + u
  init x = 0
end
horizon 3000
formula exists a. F[0, 3000] (a.x >= 1)
"""


@pytest.mark.slow
@pytest.mark.parametrize("command", ["simulate", "synth"])
def test_a_closed_stdout_ends_quietly_with_status_141(tmp_path, command):
    spec = tmp_path / "long.hstl"
    spec.write_text(LONG)
    inputs = tmp_path / "u.csv"
    inputs.write_text("trace,t,u\n" + "".join(f"0,{t},1\n" for t in range(3000)))
    argv = [sys.executable, "-m", "hypercheck", command, str(spec)]
    argv += ["--inputs", str(inputs)] if command == "simulate" else ["--json"]
    p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    p.stdout.readline()
    p.stdout.close()  # the reader goes away, as `| head -1` does; the output is far larger than a pipe holds
    err = p.stderr.read().decode()
    assert p.wait(timeout=300) == 141
    assert err.strip() == ""  # neither a traceback nor "internal error"


def test_the_terminal_status_line_shows_the_running_milp(monkeypatch):
    import io

    from rich.console import Console

    from hypercheck.present.report import live_progress
    from hypercheck.solve.progress import Event, emit

    buf = io.StringIO()
    console = Console(file=buf, force_terminal=True, width=160)
    with live_progress(console):
        emit(Event("solve", "max robustness", 0.25, 0.1))
        emit(Event("start", "linearised 1"))
        emit(Event("milp", "", incumbent=-0.5, bound=-0.75, gap=0.5, nodes=12))
    shown = buf.getvalue()
    assert "max robustness: true robustness 0.25; running linearised 1: incumbent -0.5, bound -0.75, gap 50%," \
           " 12 nodes" in shown


# ---------------------------------------------------------------------------- reproducible limits


@pytest.mark.slow
@pytest.mark.parametrize("name", ["highs", "scipy"])
def test_a_node_limit_stops_a_solve_without_calling_it_infeasible(name):
    # stlpy's SteppingStones takes a few hundred nodes to solve; at 5 it stops at a limit. (Through
    # scipy it used to be solved to the end: scipy reports HiGHS's node limit as an unknown status,
    # which was retried as numerical trouble, without the limit, which scipy had popped.)
    from hypercheck.solve.plan import instances_of

    spec = api.load(ROOT / "specs/stlpy/stepping_stones.hstl")
    n, inst = instances_of(spec, {})
    milp = encode(Problem(spec, spec.body, n, inst), margins=Margins("shared", 0.0), phase_one=True).milp
    res = backends.get(name).solve(milp, Limits.of(spec.options, node_limit=5))
    assert res.status is SolveStatus.ITERATION_LIMIT
    assert res.nodes is not None and res.nodes <= 6


def test_node_limit_is_checked_in_specs_and_overrides():
    with pytest.raises(Exception, match="option node_limit"):
        api.loads(REACH.read_text() + "\noption node_limit = 0\n", "x.hstl")
    spec = api.loads(REACH.read_text() + "\noption node_limit = 50\n", "x.hstl")
    assert spec.options.node_limit == 50 and Limits.of(spec.options).node_limit == 50
    for bad in (0, -3, 2.5, True):
        with pytest.raises(UsageError, match="node_limit"):
            Limits.of(spec.options, node_limit=bad)


def test_a_run_no_time_limit_cut_is_not_marked_and_solves_report_their_nodes():
    spec = api.load(REACH)
    out = api.synth(spec, node_limit=10_000)
    assert out.status is SynthStatus.PLAN and not out.wall_clock_limited
    assert not any("wall-clock" in w for w in out.warnings)
    assert all(r.nodes is not None and r.nodes >= 0 for r in out.solves)


def _without_timings(x):
    if isinstance(x, dict):
        return {k: _without_timings(v) for k, v in x.items()
                if k not in ("seconds", "encode_seconds", "validate_seconds", "timings", "wall_seconds")}
    if isinstance(x, list):
        return [_without_timings(v) for v in x]
    return x


BURN = "import time\nt = time.time()\nwhile time.time() - t < 120: pass\n"


@pytest.mark.slow
@pytest.mark.parametrize("argv", [["synth", "specs/paper/anonymity3.hstl"],
                                  ["verify", "specs/unicycle/leader_stays_ahead.hstl"]])
def test_a_spec_under_node_limits_gives_the_same_json_under_any_load(argv):
    # The shipped spec limits its solves by nodes; a run on a loaded machine (busy processes
    # competing for the CPU) must give the same document, apart from the timings.
    cmd = [sys.executable, "-m", "hypercheck", *argv, "--json"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}

    def run():
        p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
        assert p.returncode in (0, 1, 3), p.stderr
        return json.loads(p.stdout)

    quiet = run()
    burners = [subprocess.Popen([sys.executable, "-c", BURN]) for _ in range(max(2, os.cpu_count() or 2))]
    try:
        loaded = run()
    finally:
        for b in burners:
            b.kill()
            b.wait()
    assert not quiet["wall_clock_limited"] and not loaded["wall_clock_limited"]
    assert _without_timings(quiet) == _without_timings(loaded)


# ---------------------------------------------------------------------------- signals in a real process (issue 15)

# Run in a subprocess: the code sends itself the signal from inside the third MILP solve (as
# if it came while that solve ran), then the command line runs as `python -m hypercheck`.
SIGNAL_IN_SOLVE = """
import os, runpy, signal, sys
from hypercheck.solve.backends.highs import Highs
real, calls, stop = Highs.solve, [], getattr(signal, sys.argv.pop(1))
def solve_then_signal(self, problem, limits, *, hint=None):
    calls.append(1)
    if len(calls) == 3:
        os.kill(os.getpid(), stop)
    return real(self, problem, limits, hint=hint)
Highs.solve = solve_then_signal
sys.argv[0] = "hypercheck"
runpy.run_module("hypercheck", run_name="__main__", alter_sys=True)
"""


def _python(code: str, *argv) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code, *map(str, argv)], capture_output=True, text=True, cwd=ROOT,
                          env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=600)


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(signal, "SIGHUP"), reason="no SIGHUP on this platform")
@pytest.mark.parametrize("name", ["SIGHUP", "SIGTERM", "SIGINT"])
def test_a_stop_signal_keeps_the_candidate_writes_out_and_exits_128_plus_its_number(name, tmp_path):
    out_file = tmp_path / "plan.json"
    p = _python(SIGNAL_IN_SOLVE, name, "synth", ANON, "--out", out_file)
    assert p.returncode == 128 + getattr(signal, name), p.stderr
    assert f"hypercheck: stopped by {name}" in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert f"interrupted by {name}" in " ".join(p.stdout.split())
    doc = json.loads(out_file.read_text())
    assert doc["verdict"] == "unknown" and doc["traces"]  # the best candidate, kept
    assert [f.name for f in tmp_path.iterdir()] == ["plan.json"]


# Sends SIGINT to itself when the named module is first looked for: a Ctrl-C during start-up,
# at a chosen import rather than at a chosen moment.
SIGINT_AT_IMPORT = """
import os, runpy, signal, sys
target = sys.argv.pop(1)
class Interrupt:
    fired = False
    def find_spec(self, name, path=None, target_=None):
        if name == target and not Interrupt.fired:
            Interrupt.fired = True
            os.kill(os.getpid(), signal.SIGINT)
        return None
sys.meta_path.insert(0, Interrupt())
sys.argv[0] = "hypercheck"
if sys.argv.pop(1) == "module":
    runpy.run_module("hypercheck", run_name="__main__", alter_sys=True)   # python -m hypercheck
else:
    from hypercheck.cli import run                                         # the console script
    run()
"""


@pytest.mark.parametrize("entry", ["module", "script"])
@pytest.mark.parametrize("module", ["numpy", "numpy._core._multiarray_umath", "lark", "hypercheck.api"])
def test_ctrl_c_during_start_up_exits_130_without_a_traceback(module, entry):
    p = _python(SIGINT_AT_IMPORT, module, entry, "check", ROOT / "specs/examples/grid_walker.hstl")
    assert p.returncode == 130, p.stderr
    assert p.stderr == "hypercheck: interrupted\n" and p.stdout == "", p.stderr


def test_an_interrupt_wrapped_by_an_import_is_an_interruption_not_an_internal_error(capsys, monkeypatch):
    """An extension module's import can turn a KeyboardInterrupt into its own ImportError: still exit 130."""
    from hypercheck.cli import commands

    def wrapped(args):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as e:
            raise ImportError("numpy._core.multiarray failed to import") from e

    monkeypatch.setitem(commands.COMMANDS, "check", wrapped)
    assert main(["check", str(REACH)]) == 130
    err = capsys.readouterr().err
    assert err == "hypercheck: interrupted\n", err
