"""Tests for hypercheck.cli.distributed: ``hypercheck test`` and ``monitor`` on a Dask cluster.

The pieces of a trace set and their combination are checked without a cluster (a
brute-force reference for the restricted outermost quantifier, and the local monitor
for the combination, over random formulas and traces); then one LocalCluster per
module runs the command line, whose results, order and exit codes must be those of
a local run, and one of whose workers is killed by a spec.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hypercheck import api
from hypercheck.cli import distributed as D
from hypercheck.cli.commands import main
from hypercheck.core import QuantifierKind, traces_used
from hypercheck.semantics.monitor import ChoiceRole, evaluate_trace_set
from test_monitor import Reference, problems, reference_trace_set
import lanes

ROOT = Path(__file__).resolve().parent.parent

WALKER = """
system walker
  state x in [-5, 5]
  input u in int [-1, 1]
  next x = x + u
  init x = 0
end
horizon 3
"""
SYNTH_SPEC = WALKER + "formula exists a. G[3, 3] (a.x >= 2.5)\nexpect sat\n"
VERIFY_SPEC = WALKER + "formula forall a. G[0, 3] (a.x >= -2.5)\nexpect violated\n"
DIES = "dies.hstl"  # the spec whose worker the test plugin kills


def same_result(got, want) -> bool:
    """Identical robustness (nan equal to nan), truth and choices."""
    r = got.robustness == want.robustness or (math.isnan(got.robustness) and math.isnan(want.robustness))
    return r and got.satisfied == want.satisfied and got.choices == want.choices


# ---------------------------------------------------------------------------
# The pieces and their combination (no cluster)


def reference_restricted(prefix, body, traces, outer):
    """``(robustness, satisfied, outermost choice)`` by brute force, the outermost position over ``outer`` only."""
    n, k = len(traces), len(prefix)

    def value(fixed):
        if len(fixed) == k:
            ref = Reference(tuple(traces[j] for j in fixed))
            return ref.rho(body, 0), ref.sat(body, 0)
        vals = [value(fixed + (i,)) for i in (outer if not fixed else range(n))]
        if prefix[len(fixed)].kind is QuantifierKind.EXISTS:
            return max(r for r, _ in vals), any(s for _, s in vals)
        return min(r for r, _ in vals), all(s for _, s in vals)

    # The outermost choice over the restricted range, by the definitions (lowest index on ties).
    vals = {i: value((i,)) for i in outer}
    sats = [i for i in outer if vals[i][1]]
    unsats = [i for i in outer if not vals[i][1]]
    if prefix[0].kind is QuantifierKind.EXISTS:
        first = max(sats or outer, key=lambda j: vals[j][0])
    else:
        first = min(unsats or outer, key=lambda j: vals[j][0])
    return (*value(()), first)


@settings(max_examples=lanes.examples(80), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems(max_n=4), st.data())
def test_outer_restricts_the_outermost_quantifier_only(problem, data):
    prefix, body, traces = problem
    n = len(traces)
    lo = data.draw(st.integers(0, n - 1))
    hi = data.draw(st.integers(lo + 1, n))
    got = evaluate_trace_set(prefix, body, traces, outer=range(lo, hi))
    if 0 not in traces_used(body):  # the outermost trace does not matter: the whole set's answer
        want = evaluate_trace_set(prefix, body, traces)
        assert same_result(got, want)
        return
    rho, sat, first = reference_restricted(prefix, body, traces, range(lo, hi))
    assert got.satisfied == sat
    assert got.robustness == pytest.approx(rho, abs=1e-12, nan_ok=True)
    assert got.choices[0].trace == first and lo <= first < hi  # indices into the whole set
    if hi - lo == n:
        assert same_result(got, evaluate_trace_set(prefix, body, traces))


def test_outer_must_be_a_range_inside_the_set():
    prefix, body, traces = _walker_problem()
    for bad in (range(0, 0), range(2, 9), range(0, 4, 2)):
        with pytest.raises(ValueError, match="outer must be"):
            evaluate_trace_set(prefix, body, traces, outer=bad)


def _walker_problem():
    spec = api.loads(WALKER + "formula forall a. exists b. G[0, 3] (b.x >= a.x)\n", "w.hstl")
    traces = np.array([[[0.0], [1.0], [2.0], [3.0]], [[0.0], [-1.0], [0.0], [1.0]],
                       [[0.0], [1.0], [1.0], [1.0]], [[0.0], [0.0], [0.0], [0.0]]])
    return spec.prefix, spec.body, traces


@settings(max_examples=lanes.examples(80), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems(max_n=5), st.integers(1, 5))
def test_pieces_combine_to_the_local_result_exactly(problem, pieces):
    """Split the outermost traces, evaluate each piece as a worker would, combine: the local monitor's answer."""
    prefix, body, traces = problem
    parts = [D._piece(prefix, body, traces, r.start, r.stop) for r in D.split(len(traces), pieces)]
    got = D.combine(prefix[0].kind, parts)
    assert same_result(got, evaluate_trace_set(prefix, body, traces))
    r, s, choices = reference_trace_set(prefix, body, traces)  # and the brute force agrees
    assert got.satisfied == s and tuple(c.trace for c in got.choices) == tuple(c.trace for c in choices)


def test_combination_keeps_the_lowest_trace_of_tied_pieces():
    """Traces 1 and 3 are equally bad counterexamples, in different pieces: the first one is chosen."""
    spec = api.loads(WALKER + "formula forall a. G[0, 3] (a.x >= -0.5)\n", "w.hstl")
    traces = np.array([[[0.0], [1.0], [2.0], [3.0]], [[0.0], [-1.0], [0.0], [1.0]],
                       [[0.0], [1.0], [1.0], [1.0]], [[0.0], [-1.0], [-1.0], [1.0]]])
    parts = [D._piece(spec.prefix, spec.body, traces, r.start, r.stop) for r in D.split(4, 2)]
    got = D.combine(QuantifierKind.FORALL, parts)
    assert got.robustness == -0.5 and not got.satisfied
    assert [(c.trace, c.role) for c in got.choices] == [(1, ChoiceRole.COUNTEREXAMPLE)]


def test_split_covers_the_traces_in_order():
    for n, k in itertools.product(range(1, 9), range(1, 11)):
        parts = D.split(n, k)
        assert [i for r in parts for i in r] == list(range(n))
        assert len(parts) == min(n, k) and all(len(r) > 0 for r in parts)


# ---------------------------------------------------------------------------
# Without Dask


def test_scheduler_without_dask_names_the_extra(monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(sys.modules, "distributed", None)  # 'import distributed' raises ImportError
    (tmp_path / "a.hstl").write_text(SYNTH_SPEC)
    assert main(["test", str(tmp_path), "--scheduler", "local"]) == 2
    assert "pip install 'hypercheck[cluster]'" in capsys.readouterr().err
    args = ["monitor", "specs/examples/grid_walker.hstl", "--traces", "specs/examples/walker_traces.csv"]
    assert main(args + ["--scheduler", "tcp://127.0.0.1:8786"]) == 2
    assert "pip install 'hypercheck[cluster]'" in capsys.readouterr().err
    assert main(args) == 0  # without --scheduler nothing needs Dask


@pytest.mark.slow
def test_dask_is_imported_only_when_a_scheduler_is_asked_for():
    code = ("import sys; from hypercheck.cli.commands import main\n"
            "main(['test', 'specs/unicycle/stays_near_start.hstl', '-q'])\n"
            "main(['monitor', 'specs/examples/grid_walker.hstl', '--traces', 'specs/examples/walker_traces.csv', '-q'])\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert out.stdout.strip().splitlines()[-1] == "[]"


def test_jobs_with_a_remote_scheduler_is_refused(capsys, tmp_path):
    (tmp_path / "a.hstl").write_text(SYNTH_SPEC)
    assert main(["test", str(tmp_path), "--scheduler", "tcp://127.0.0.1:8786", "-j", "2"]) == 2
    assert "-j sets the number of local worker processes" in capsys.readouterr().err
    args = ["monitor", "specs/examples/grid_walker.hstl", "--traces", "specs/examples/walker_traces.csv"]
    assert main(args + ["--scheduler", "tcp://127.0.0.1:8786", "-j", "2"]) == 2
    assert "a Dask cluster at an address has the workers it has" in capsys.readouterr().err
    assert main(args + ["-j", "2"]) == 2  # without a scheduler there is nothing for N processes to do
    assert "without --scheduler the traces are monitored in this process" in capsys.readouterr().err


@pytest.mark.slow
def test_monitor_takes_jobs_as_the_readme_writes_it(capsys):
    """'hypercheck monitor ... --scheduler local -j 1' failed with "unrecognized arguments: -j 1"."""
    pytest.importorskip("distributed")
    args = ["monitor", "specs/examples/grid_walker.hstl", "--traces", "specs/examples/walker_traces.csv", "--json"]
    assert main(args) == 0
    alone = json.loads(capsys.readouterr().out)
    assert main(args + ["--scheduler", "local", "-j", "1"]) == 0
    on_cluster = json.loads(capsys.readouterr().out)
    assert on_cluster["verdict"] == alone["verdict"] and on_cluster["robustness"] == alone["robustness"]


# ---------------------------------------------------------------------------
# On a LocalCluster

def kill_plugin():
    """A worker plugin: the worker process exits (as if killed) when it is asked to run the spec ``DIES``."""
    from distributed import WorkerPlugin

    class KillOn(WorkerPlugin):
        name = "hypercheck-test-kill"

        def setup(self, worker):
            from hypercheck.cli import regress

            real = regress.run_one

            def run_one(path, time_limit=None):
                if Path(path).name == DIES:
                    os._exit(13)
                return real(path, time_limit)

            self.real, regress.run_one = real, run_one

        def teardown(self, worker):
            from hypercheck.cli import regress

            regress.run_one = self.real

    return KillOn()


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    import dask

    # A task whose worker dies is not retried on the next worker (the test kills one worker, not
    # four), and a worker holds only the task it runs, so that no other task shares the blame.
    with dask.config.set({"distributed.scheduler.allowed-failures": 0, "distributed.scheduler.worker-saturation": 1.0}):
        with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                      dashboard_address=":0") as c, distributed.Client(c) as client:
            yield c, client


def _run(args, capsys):
    code = main(args + ["--json"])
    doc = json.loads(capsys.readouterr().out)
    for r in doc["results"]:
        r.pop("seconds")
    doc.pop("seconds"), doc.pop("wall_seconds")
    return code, doc


def _suite(tmp_path, expect_a="sat"):
    d = tmp_path / "suite"
    (d / "sub").mkdir(parents=True)
    (d / "a.hstl").write_text(SYNTH_SPEC.replace("expect sat", f"expect {expect_a}"))
    (d / "sub" / "b.hstl").write_text(VERIFY_SPEC)
    (d / "sub" / "c.hstl").write_text(WALKER + "formula exists a. F[0, 3] (a.x >= 1)\n")  # no expectation
    return d


@pytest.mark.slow
def test_regression_on_the_cluster_equals_the_local_run(cluster, tmp_path, capsys):
    address = cluster[0].scheduler_address
    paths = [str(ROOT / "specs/examples"), str(ROOT / "specs/unicycle/stays_near_start.hstl"),
             str(_suite(tmp_path)), str(ROOT / "tests/bad/constant_not_finite.hstl")]
    local = _run(["test", *paths], capsys)
    remote = _run(["test", *paths, "--scheduler", address], capsys)
    assert remote == local
    code, doc = remote
    assert code == 1  # the bad spec is an error row
    statuses = [r["status"] for r in doc["results"]]
    # specs/examples/blackbox_car.hstl has no 'expect' (a black box is neither synthesised nor verified), nor
    # has drift_walk.hstl (its question is a probability, verify --chance): skipped
    assert statuses == ["skipped", "pass", "skipped", "pass", "pass", "pass", "pass", "pass", "pass", "skipped",
                        "error"]
    assert "log(0)" in doc["results"][-1]["message"]
    # Every spec as expected: 0 on both.
    assert main(["test", str(ROOT / "specs/examples"), "-q", "--scheduler", address]) == 0
    assert main(["test", str(ROOT / "specs/examples"), "-q"]) == 0
    capsys.readouterr()


def test_a_wrong_expectation_fails_on_the_cluster_as_locally(cluster, tmp_path, capsys):
    d = _suite(tmp_path, expect_a="unsat")
    local = _run(["test", str(d)], capsys)
    remote = _run(["test", str(d), "--scheduler", cluster[0].scheduler_address], capsys)
    assert remote == local and remote[0] == 1
    assert [(Path(r["path"]).name, r["status"]) for r in remote[1]["results"]] == [
        ("a.hstl", "fail"), ("b.hstl", "pass"), ("c.hstl", "skipped")]


@pytest.mark.slow
def test_a_worker_that_dies_leaves_its_spec_as_an_error(cluster, tmp_path, capsys):
    c, client = cluster
    plugin = kill_plugin()
    client.register_plugin(plugin)
    try:
        d = _suite(tmp_path)
        (d / DIES).write_text(SYNTH_SPEC)
        code, doc = _run(["test", str(d), "--scheduler", c.scheduler_address], capsys)
    finally:
        client.unregister_worker_plugin(plugin.name)
    assert code == 1
    rows = {Path(r["path"]).name: r for r in doc["results"]}
    assert [Path(r["path"]).name for r in doc["results"]] == ["a.hstl", DIES, "b.hstl", "c.hstl"]
    assert rows[DIES]["status"] == "error"
    assert "the worker running this spec died" in rows[DIES]["message"]
    assert [rows[n]["status"] for n in ("a.hstl", "b.hstl", "c.hstl")] == ["pass", "pass", "skipped"]
    assert doc["counts"] == {"pass": 2, "fail": 0, "error": 1, "skipped": 1}


MONITOR_SPECS = [
    "formula forall a. G[0, 3] (a.x >= -1)\n",
    "formula exists a. F[0, 3] (a.x >= 2)\n",
    "formula forall a. exists b. G[0, 3] (b.x >= a.x)\n",
    "formula exists a. forall b. F[0, 2] (a.x - b.x >= 0)\n",
    "formula forall a. forall b. exists c. G[0, 3] (a.x - b.x <= c.x + 1)\n",
]


@pytest.mark.parametrize("formula", MONITOR_SPECS)
def test_monitor_on_the_cluster_equals_the_local_monitor(cluster, formula):
    client = cluster[1]
    spec = api.loads(WALKER + formula, "w.hstl")
    rng = np.random.default_rng(abs(hash(formula)) % 2**32)
    for n in (1, 2, 7, 23):
        # Small integer steps from 0: many ties and exact zeros, where the tie rule decides.
        traces = np.concatenate([np.zeros((n, 1, 1)), np.cumsum(rng.integers(-1, 2, (n, 3, 1)), axis=1)], axis=1)
        want = api.monitor(spec, traces)
        for pieces in (None, 3, n):
            got = api.monitor(spec, traces, evaluate=D.trace_set_evaluator(client, pieces))
            assert (got.robustness, got.satisfied, got.choices) == (want.robustness, want.satisfied, want.choices)


def test_monitor_command_on_the_cluster(cluster, capsys, tmp_path):
    address = cluster[0].scheduler_address
    args = ["monitor", "specs/examples/grid_walker.hstl", "--traces", "specs/examples/walker_traces.csv", "--json"]
    docs = []
    for extra in ([], ["--scheduler", address]):
        code = main(args + extra)
        doc = json.loads(capsys.readouterr().out)
        doc.pop("timings")
        docs.append((code, doc))
    assert docs[0] == docs[1] and docs[0][0] == 0
    f = tmp_path / "v.hstl"  # a violated one: exit 1 on both
    f.write_text(Path("specs/examples/grid_walker.hstl").read_text().split("formula forall")[0]
                 + "formula forall a. G[0, 2] (a.x <= 1.5)\n")
    assert main(["monitor", str(f), "--traces", "specs/examples/walker_traces.csv", "-q"]) == 1
    assert main(["monitor", str(f), "--traces", "specs/examples/walker_traces.csv", "-q",
                 "--scheduler", address]) == 1


@pytest.mark.slow
def test_scheduler_local_starts_its_own_cluster(tmp_path, capsys):
    pytest.importorskip("distributed")
    d = _suite(tmp_path)
    local = _run(["test", str(d)], capsys)
    assert _run(["test", str(d), "--scheduler", "local", "-j", "2"], capsys) == local


def test_a_scheduler_address_that_is_not_one_is_bad_input(tmp_path, capsys):
    pytest.importorskip("distributed")
    (tmp_path / "a.hstl").write_text(SYNTH_SPEC)
    assert main(["test", str(tmp_path), "--scheduler", "nonsense://host"]) == 2
    err = capsys.readouterr().err
    assert "could not connect to the Dask scheduler at 'nonsense://host'" in err and "Traceback" not in err
