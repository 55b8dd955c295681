"""The robustness signal (issue 33): the quantified formula's value at every t, against a naive
evaluator of the definitions at every t (``test_monitor.Reference``), chunked or not, through the
API and the command line, and against RTAMT where it is installed (the bench extra)."""

from __future__ import annotations

import csv
import io
import itertools
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hypercheck import api
from hypercheck.cli.commands import main
from hypercheck.core import QuantifierKind, depth
from hypercheck.semantics.monitor import SignalTooLarge, trace_set_signal
from hypercheck.traceio import SignalSet
import lanes
from test_monitor import Reference, problems

INF = math.inf


def reference_signal(prefix, body, traces):
    """(robustness, truth) at every t by brute force: every tuple, every time, quantifiers at each t."""
    n, T, _ = traces.shape
    k = len(prefix)
    L = T - depth(body)
    refs = {tup: Reference(tuple(traces[i] for i in tup)) for tup in itertools.product(range(n), repeat=k)}

    def value(fixed, t):
        if len(fixed) == k:
            ref = refs[fixed]
            return ref.rho(body, t), ref.sat(body, t)
        vals = [value(fixed + (i,), t) for i in range(n)]
        if prefix[len(fixed)].kind is QuantifierKind.EXISTS:
            return max(r for r, _ in vals), any(s for _, s in vals)
        return min(r for r, _ in vals), all(s for _, s in vals)

    out = [value((), t) for t in range(L)]
    return np.array([r for r, _ in out], dtype=float), np.array([s for _, s in out], dtype=bool)


def assert_same(actual, expected):
    a, e = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    assert a.shape == e.shape
    both_nan = np.isnan(a) & np.isnan(e)
    assert np.all(both_nan | (a == e)), (a, e)


@settings(max_examples=lanes.examples(150), deadline=None)
@given(problems(max_k=2, max_n=3), st.integers(0, 4), st.sampled_from([1, 50, 2**27]))
def test_the_signal_is_the_definition_at_every_time(problem, extra, budget):
    prefix, body, traces = problem
    if extra:  # longer traces: the signal has more than one time
        traces = np.concatenate([traces, traces[:, -1:].repeat(extra, axis=1)], axis=1)
    R, B = trace_set_signal(prefix, body, traces, memory_budget=budget)
    ref_R, ref_B = reference_signal(prefix, body, traces)
    assert_same(R, ref_R)
    assert B.tolist() == ref_B.tolist()


@settings(max_examples=lanes.examples(60), deadline=None)
@given(problems(max_k=3, max_n=3))
def test_chunks_give_the_unchunked_signal(problem):
    prefix, body, traces = problem
    whole = trace_set_signal(prefix, body, traces)
    tiny = trace_set_signal(prefix, body, traces, memory_budget=1)  # one outer trace per chunk
    assert_same(tiny[0], whole[0])
    assert tiny[1].tolist() == whole[1].tolist()


@settings(max_examples=lanes.examples(60), deadline=None)
@given(problems(max_k=2, max_n=3), st.integers(0, 2**32 - 1), st.integers(0, 30))
def test_spans_of_time_give_the_whole_signal(problem, seed, extra):
    """Time in spans of four times the depth (the least), overlapping by the depth: the same signal as
    the whole trace at once and as the definition, at every span's boundary too."""
    prefix, body, traces = problem
    n, _, nx = traces.shape
    d = depth(body)
    rng = np.random.default_rng(seed)
    # Several spans' worth, of the trace's own values (so ties and zeros stay as common).
    more = rng.choice(traces.reshape(-1), size=(n, 8 * (d + 1) + extra, nx))
    traces = np.concatenate([traces, more], axis=1)
    whole = trace_set_signal(prefix, body, traces)
    spans = trace_set_signal(prefix, body, traces, time_budget=1, memory_budget=1)
    assert_same(spans[0], whole[0])
    assert spans[1].tolist() == whole[1].tolist()
    ref_R, ref_B = reference_signal(prefix, body, traces)
    assert_same(spans[0], ref_R)
    assert spans[1].tolist() == ref_B.tolist()


def test_a_signal_too_large_is_refused_before_it_is_evaluated(monkeypatch):
    from hypercheck.semantics import monitor as M

    spec = api.loads(SPEC.format(formula="forall a. forall b. G[0, 2] (a.x - b.x <= 1)"), "s.hstl")
    monkeypatch.setattr(M, "SIGNAL_MAX_VALUES", 1000)
    with pytest.raises(SignalTooLarge):
        trace_set_signal(spec.prefix, spec.body, np.zeros((40, 10, 1)))


# ---------------------------------------------------------------- API and command line

SPEC = """system s
  state x in [-10, 10]
  input u in [0, 1]
  next x = x + u
  init x = 0
end
horizon 9
formula {formula}
"""


def _traces() -> SignalSet:
    x = np.array([[0, 1, 2, 3, 2, 1, 0, -1, 0, 1], [0, 0, 1, 1, 2, 2, 3, 3, 4, 4]], dtype=float)[..., None]
    return SignalSet(("up", "slow"), ("x",), x)


def test_api_signal_by_hand():
    # forall a. F[0, 2] (a.x >= 2): at t, the least over both traces of their greatest x - 2 on [t, t+2].
    spec = api.loads(SPEC.format(formula="forall a. F[0, 2] (a.x >= 2) & G[0, 1] (a.x <= 3)"), "s.hstl")
    out = api.monitor(spec, _traces(), signal_of=True)
    up = [0, 1, 2, 3, 2, 1, 0, -1, 0, 1]
    slow = [0, 0, 1, 1, 2, 2, 3, 3, 4, 4]
    f = [min(max(up[t:t + 3]) - 2, max(slow[t:t + 3]) - 2) for t in range(8)]
    g = [min(min(3 - v for v in up[t:t + 2]), min(3 - v for v in slow[t:t + 2])) for t in range(9)]
    assert out.signal.parts[0].robustness.tolist() == f
    assert out.signal.parts[1].robustness.tolist() == g
    assert out.signal.robustness.tolist() == [min(a, b) for a, b in zip(f, g)]
    assert out.signal.holds.tolist() == [min(a, b) >= 0 for a, b in zip(f, g)]
    assert out.signal.robustness[0] == out.robustness
    assert [p.formula for p in out.signal.parts] == ["F[0, 2] (a.x >= 2)", "G[0, 1] (a.x <= 3)"]


def test_without_signal_there_is_none_and_the_value_at_zero_is_unchanged():
    spec = api.loads(SPEC.format(formula="forall a. F[0, 2] (a.x >= 2)"), "s.hstl")
    plain, signalled = api.monitor(spec, _traces()), api.monitor(spec, _traces(), signal=True)
    assert plain.signal is None and signalled.signal is not None
    assert plain.robustness == signalled.robustness == signalled.signal.robustness[0]


def _write_traces(tmp_path):
    path = tmp_path / "traces.csv"
    sig = _traces()
    rows = ["trace,t,x"] + [f"{i},{t},{sig.values[j, t, 0]:g}" for j, i in enumerate(sig.ids) for t in range(10)]
    path.write_text("\n".join(rows) + "\n")
    return path


@pytest.mark.parametrize("suffix", [".csv", ".npz", ".json"])
def test_cli_writes_the_signal(tmp_path, capsys, suffix):
    spec = tmp_path / "s.hstl"
    spec.write_text(SPEC.format(formula="forall a. F[0, 2] (a.x >= 2) & G[0, 1] (a.x <= 3)"))
    out = tmp_path / f"signal{suffix}"
    code = main(["monitor", str(spec), "--traces", str(_write_traces(tmp_path)), "--signal", str(out),
                 "--signal-of", "all", "-q"])
    assert code == 1  # violated: 'slow' is below 2 on [0, 2]
    expected = api.monitor(api.load(spec), _traces(), signal_of=True).signal
    if suffix == ".csv":
        rows = list(csv.DictReader(io.StringIO(out.read_text())))
        assert [int(r["t"]) for r in rows] == list(range(9))  # the longest part's times
        assert [float(r["robustness"]) for r in rows[:8]] == expected.robustness.tolist()
        assert [r["holds"] for r in rows[:8]] == ["true" if h else "false" for h in expected.holds]
        assert rows[8]["robustness"] == "" and rows[8]["robustness 2"] != ""
        assert [float(r["robustness 1"]) for r in rows[:8]] == expected.parts[0].robustness.tolist()
    elif suffix == ".npz":
        with np.load(out, allow_pickle=False) as z:
            assert z["robustness"].tolist() == expected.robustness.tolist()
            assert z["holds"].tolist() == expected.holds.tolist()
            assert z["t"].tolist() == list(range(8))
            assert z["robustness_2"].tolist() == expected.parts[1].robustness.tolist()
    else:
        doc = json.loads(out.read_text())
        assert doc["robustness"] == expected.robustness.tolist() and doc["t"] == list(range(8))
        assert [p["formula"] for p in doc["parts"]] == ["F[0, 2] (a.x >= 2)", "G[0, 1] (a.x <= 3)"]


def test_cli_signal_of_without_signal_and_a_bad_suffix_are_refused(tmp_path, capsys):
    spec = tmp_path / "s.hstl"
    spec.write_text(SPEC.format(formula="forall a. F[0, 2] (a.x >= 2)"))
    traces = str(_write_traces(tmp_path))
    assert main(["monitor", str(spec), "--traces", traces, "--signal-of", "all"]) == 2
    assert "--signal" in capsys.readouterr().err
    assert main(["monitor", str(spec), "--traces", traces, "--signal", str(tmp_path / "s.txt")]) == 2
    assert ".csv" in capsys.readouterr().err


# ---------------------------------------------------------------- RTAMT


def _rtamt_signal(formula: str, x: np.ndarray) -> list[float]:
    rtamt = pytest.importorskip("rtamt")
    spec = rtamt.StlDiscreteTimeSpecification()
    spec.declare_var("x", "float")
    spec.spec = formula
    spec.parse()
    return [v for _, v in spec.evaluate({"time": list(range(len(x))), "x": x.tolist()})]


@pytest.mark.parametrize("ours, theirs", [
    ("G[0, 3] (a.x >= 0.5)", "always[0,3](x >= 0.5)"),
    ("F[1, 4] (a.x <= 0.2) | G[0, 2] (a.x >= 0.9)", "(eventually[1,4](x <= 0.2)) or (always[0,2](x >= 0.9))"),
    ("G[0, 5] (a.x >= 0.3 -> F[0, 3] (a.x <= 0.1))", "always[0,5]((x >= 0.3) implies (eventually[0,3](x <= 0.1)))"),
])
def test_the_signal_agrees_with_rtamt_where_both_are_defined(ours, theirs):
    rng = np.random.default_rng(lanes.seed())
    x = rng.random(60)
    spec = api.loads(SPEC.replace("horizon 9", "horizon 59").format(formula=f"forall a. {ours}"), "s.hstl")
    out = api.monitor(spec, x[None, :, None], signal=True)
    theirs_signal = _rtamt_signal(theirs, x)
    L = len(out.signal.robustness)
    # RTAMT's offline monitor also gives values where the windows run past the end of the trace
    # (its own end-of-trace rule); where both are defined, the values agree exactly.
    assert out.signal.robustness.tolist() == theirs_signal[:L]  # exactly: the same subtractions, min and max


def test_the_plot_draws_the_signal_under_the_traces():
    pytest.importorskip("matplotlib")
    from hypercheck.present.plot import figure_of

    spec = api.loads(SPEC.format(formula="forall a. F[0, 2] (a.x >= 2)"), "s.hstl")
    plain = figure_of(api.monitor(spec, _traces()))
    fig = figure_of(api.monitor(spec, _traces(), signal=True))
    assert len(plain.axes) == 1 and len(fig.axes) == 2
    (line,) = [ln for ln in fig.axes[1].get_lines() if ln.get_gid() == "signal"]
    assert list(line.get_ydata()) == [min(max(u[t:t + 3]), max(s[t:t + 3])) - 2 for t in range(8)
                                      for u, s in [([0, 1, 2, 3, 2, 1, 0, -1, 0, 1], [0, 0, 1, 1, 2, 2, 3, 3, 4, 4])]]
    import matplotlib.pyplot as plt

    plt.close(fig)
    plt.close(plain)


DEFINED = SPEC.replace("horizon 9\n", "horizon 9\ndefine task(r) = F[0, 2] (r.x >= 2)\ndefine safe(r) = G[0, 1] (r.x <= 3)\n")


def test_signal_of_a_definition_by_name():
    spec = api.loads(DEFINED.format(formula="forall a. task(a) & safe(a)"), "s.hstl")
    assert spec.conjuncts == ("task(a)", "safe(a)")
    out = api.monitor(spec, _traces(), signal_of="safe")
    (part,) = out.signal.parts
    up = [0, 1, 2, 3, 2, 1, 0, -1, 0, 1]
    slow = [0, 0, 1, 1, 2, 2, 3, 3, 4, 4]
    assert part.formula == "safe(a)"
    assert part.robustness.tolist() == [min(min(3 - v for v in up[t:t + 2]), min(3 - v for v in slow[t:t + 2]))
                                        for t in range(9)]
    assert [p.formula for p in api.monitor(spec, _traces(), signal_of="all").signal.parts] == ["task(a)", "safe(a)"]


def test_signal_of_a_name_no_conjunct_calls_is_refused_with_the_conjuncts(tmp_path, capsys):
    from hypercheck.errors import UsageError

    spec = api.loads(DEFINED.format(formula="forall a. task(a) & safe(a)"), "s.hstl")
    with pytest.raises(UsageError, match="task\\(a\\); safe\\(a\\)"):
        api.monitor(spec, _traces(), signal_of="tsak")
    path = tmp_path / "s.hstl"
    path.write_text(DEFINED.format(formula="forall a. task(a) & safe(a)"))
    code = main(["monitor", str(path), "--traces", str(tmp_path / "absent.csv"), "--signal",
                 str(tmp_path / "s.csv"), "--signal-of", "tsak"])
    err = capsys.readouterr().err
    assert code == 2 and "tsak" in err and "absent.csv" not in err  # refused before the traces are read


def test_a_body_that_is_not_a_conjunction_is_its_one_conjunct():
    spec = api.loads(DEFINED.format(formula="forall a. task(a) | safe(a)"), "s.hstl")
    assert spec.conjuncts == ("task(a) | safe(a)",)
    out = api.monitor(spec, _traces(), signal_of="all")
    assert [p.formula for p in out.signal.parts] == ["task(a) | safe(a)"]
    assert out.signal.parts[0].robustness.tolist() == out.signal.robustness.tolist()
