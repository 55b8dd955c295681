"""Pictures of outcomes (issue 13): read back from the figure's artists with matplotlib's Agg backend.

The outcomes are made by hand (their traces chosen to provoke each problem) or come
from tiny specs; what is checked is what a reader of the picture sees: which labels
overlap, which colours the traces have, which bands, lines and notes are drawn.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

pytest.importorskip("matplotlib")
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.colors import to_hex  # noqa: E402

from hypercheck import api  # noqa: E402
from hypercheck.present.plot import figure_of  # noqa: E402
from hypercheck.solve.outcome import SynthOutcome  # noqa: E402
from hypercheck.solve.verdict import Certainty, How, SynthStatus, TraceRole  # noqa: E402

# Okabe & Ito's colour-blind-safe palette, written out here rather than imported from the code under test.
OKABE_ITO = {"#e69f00", "#56b4e9", "#009e73", "#f0e442", "#0072b2", "#d55e00", "#cc79a7", "#000000"}

PLANE = """
system plane
  state px in [0, 10], py in [0, 10]
  input vx in [-1, 1], vy in [-1, 1]
  next px = px + vx
  next py = py + vy
  init px = 0, py = 0
  output pos = (px, py)
end
horizon 20
region GOAL = box(pos: [8, 10] x [8, 10])
formula exists a. exists b. exists c. F[0, 20] (a.pos in GOAL) & F[0, 20] (b.pos in GOAL) & F[0, 20] (c.pos in GOAL)
"""


def _path(stall_at=(2.0, 2.0), shift=(0.0, 0.0)) -> np.ndarray:
    """21 positions: two steps out, a stall from step 2 to 12 (steps 5 and 10 on one spot), then on to GOAL."""
    p = np.zeros((21, 2))
    p[1] = np.array(stall_at) / 2
    p[2:13] = stall_at
    p[13:] = np.linspace(stall_at, (9.0, 9.0), 8)
    return p + np.array(shift)


def _synth(traces, roles, names=("a", "b", "c")) -> SynthOutcome:
    traces = np.asarray(traces, float)
    return SynthOutcome(
        spec=api.loads(PLANE, "plane.hstl"), status=SynthStatus.PLAN, how=How.WITNESS, certainty=Certainty.WITNESS,
        message="plan found", names=tuple(names[:len(traces)]), roles=tuple(roles),
        inputs=np.zeros((len(traces), 20, 2)), traces=traces, robustness=0.5, cost=None, solves=(),
        linearised=False, big_m=(0.0, 0.0), seconds={})


@pytest.fixture
def figures():
    made = []
    yield made
    for f in made:
        plt.close(f)


def _figure(out, figures):
    fig = figure_of(out)
    figures.append(fig)
    fig.canvas.draw()
    return fig, fig.axes[0]


def _texts(ax, prefix):
    return [t for t in ax.texts if (t.get_gid() or "").startswith(prefix)]


def _lines(ax, prefix):
    return [ln for ln in ax.lines if (ln.get_gid() or "").startswith(prefix)]


def _legend(ax) -> list[str]:
    return [t.get_text() for t in ax.get_legend().get_texts()]


def _steps_of(labels, name) -> list[int]:
    """The steps of trace ``name`` that the step labels show (a shared label's gid names every owner)."""
    return sorted(int(k) for t in labels if name in t.get_gid()[5:].split("+") for k in t.get_text().split(", "))


def test_step_labels_of_every_trace_are_drawn_and_none_overlap(figures):
    # a stalls, so its steps 5 and 10 fall on one spot; b and c run 0.05 beside it, so
    # their labels would land on a's.
    out = _synth([_path(), _path(shift=(0.05, 0.0)), _path(shift=(0.0, 0.05))],
                 [TraceRole.PLAN, TraceRole.WITNESS, TraceRole.WITNESS])
    fig, ax = _figure(out, figures)
    renderer = fig.canvas.get_renderer()
    labels = _texts(ax, "step:")
    boxes = [t.get_window_extent(renderer) for t in labels]
    for (i, p), (j, q) in itertools.combinations(enumerate(boxes), 2):
        assert not p.overlaps(q), (labels[i].get_text(), labels[j].get_text())
    # The plan's steps 0, 5, ..., 20 are all labelled; 5 and 10, on one spot, share a label.
    assert "5, 10" in [t.get_text() for t in labels if "a" in t.get_gid()[5:].split("+")]
    assert _steps_of(labels, "a") == [0, 5, 10, 15, 20]
    # b and c are within 4 pixels of a at the same steps: one label serves the three, in dark grey,
    # rather than three stacked on one spot.
    for name in "bc":
        assert _steps_of(labels, name) == [0, 5, 10, 15, 20]
    shared = [t for t in labels if "+" in t.get_gid()]
    assert shared and all(to_hex(t.get_color()) == "#222222" for t in shared)
    assert len(labels) == len({t.get_text() for t in labels})  # no step text twice


def test_step_labels_of_traces_apart_are_their_own_and_keep_off_markers_and_lines(figures):
    # Three paths well apart: each has its own labels in its own colour, none on a marker or a line.
    out = _synth([_path(), _path((3.0, 1.0)), _path((1.0, 3.0))],
                 [TraceRole.PLAN, TraceRole.WITNESS, TraceRole.WITNESS])
    fig, ax = _figure(out, figures)
    renderer = fig.canvas.get_renderer()
    labels = _texts(ax, "step:")
    colours = {ln.get_gid()[6:]: to_hex(ln.get_color()) for ln in _lines(ax, "trace:")}
    for t in labels:
        owners = t.get_gid()[5:].split("+")
        if len(owners) == 1:
            assert to_hex(t.get_color()) == colours[owners[0]]
    # Steps 0 (a common start) are one label; b and c part from a at once, so their later steps are their own.
    assert [t.get_gid() for t in labels if t.get_text() == "0"] == ["step:a+b+c"]
    for name in "abc":
        assert _steps_of(labels, name) == [0, 5, 10, 15, 20]
    # No label covers a sample of any trace (the points are 2.6 points wide; a label keeps 3 pixels off).
    pts = np.vstack([ax.transData.transform(y[:, :2]) for y in out.traces])
    for t in labels:
        bb = t.get_window_extent(renderer)
        inside = (pts[:, 0] > bb.x0) & (pts[:, 0] < bb.x1) & (pts[:, 1] > bb.y0) & (pts[:, 1] < bb.y1)
        assert not inside.any(), t.get_text()


def test_each_trace_has_its_own_colour_from_the_colour_blind_safe_palette(figures):
    # Three candidates (as 3-anonymity ends undecided): once three shades of one orange.
    out = dataclass_replace(_synth([_path(), _path((3.0, 1.0)), _path((1.0, 3.0))], [TraceRole.CANDIDATE] * 3),
                            status=SynthStatus.UNKNOWN, how=How.LINEARISATION, certainty=Certainty.UNKNOWN)
    fig, ax = _figure(out, figures)
    colours = {ln.get_gid(): to_hex(ln.get_color()) for ln in _lines(ax, "trace:")}
    assert set(colours) == {"trace:a", "trace:b", "trace:c"}
    assert len(set(colours.values())) == 3 and set(colours.values()) <= OKABE_ITO
    assert _legend(ax) == ["a (candidate)", "b (candidate)", "c (candidate)", "goal region"]
    # A plan, a witness and a sample: three colours again, and each legend entry names the role.
    out = _synth([_path(), _path((3.0, 1.0)), _path((1.0, 3.0))],
                 [TraceRole.PLAN, TraceRole.WITNESS, TraceRole.SAMPLE])
    fig, ax = _figure(out, figures)
    colours = [to_hex(ln.get_color()) for ln in _lines(ax, "trace:")]
    assert len(set(colours)) == 3 and set(colours) <= OKABE_ITO
    assert sorted(_legend(ax)) == ["a (plan)", "b (witness)", "c (sample)", "goal region"]


def dataclass_replace(obj, **kw):
    import dataclasses

    return dataclasses.replace(obj, **kw)


def test_an_identical_trace_is_named_as_on_the_same_path(figures):
    out = _synth([_path(), _path(), _path((3.0, 1.0))], [TraceRole.PLAN, TraceRole.WITNESS, TraceRole.WITNESS])
    fig, ax = _figure(out, figures)
    legend = _legend(ax)
    assert "b (witness): same path as a" in legend
    assert "c (witness)" in legend and "a (plan)" in legend  # a and c are on no other path
    # A difference of 1e-6 is a different path (the note is for traces within 1e-9).
    out = _synth([_path(), _path(shift=(1e-6, 0.0))], [TraceRole.PLAN, TraceRole.WITNESS])
    fig, ax = _figure(out, figures)
    assert not any("same path" in s for s in _legend(ax))


# ------------------------------------------------------------------ regions by role, names, companions

ROLES = PLANE[:PLANE.index("region GOAL")]  # the plane without its region and formula


def _fills(ax) -> dict[str, tuple]:
    """Region name -> (face colour, hatch) of its patch."""
    return {p.get_gid()[7:]: (to_hex(p.get_facecolor()), p.get_hatch()) for p in ax.patches
            if (p.get_gid() or "").startswith("region:")}


def test_a_region_is_coloured_by_its_role_in_the_formula_the_same_in_every_picture(figures):
    # G is only ever to be reached (a goal), O only avoided (an obstacle), M both (neither).
    regions = ["region G = box(pos: [8, 10] x [8, 10])", "region O = box(pos: [3, 5] x [3, 5])",
               "region M = box(pos: [0, 2] x [6, 8])"]
    formula = "formula exists a. F[0, 20] (a.pos in G) & G[0, 20] !(a.pos in O) & (F[0, 5] (a.pos in M) | " \
              "G[0, 20] (a.pos not in M))\n"
    seen = []
    for order in (regions, regions[::-1]):  # declared in the other order: once, the colour followed the order
        spec = api.loads(ROLES + "\n".join(order) + "\n" + formula, "roles.hstl")
        out = dataclass_replace(_synth([_path()], [TraceRole.PLAN]), spec=spec)
        fig, ax = _figure(out, figures)
        seen.append(_fills(ax))
        assert set(_legend(ax)) >= {"goal region", "obstacle", "region"}
    assert seen[0] == seen[1]
    fills = seen[0]
    assert len({fills[n][0] for n in "GOM"}) == 3  # three roles, three colours
    assert fills["O"][1] and not fills["G"][1] and not fills["M"][1]  # only the obstacle is hatched
    # Another spec's goal and obstacle have the same fills.
    spec = api.loads(ROLES + "region T = box(pos: [1, 2] x [1, 2])\nregion X = box(pos: [5, 6] x [5, 6])\n"
                     "formula exists a. G[0, 20] (a.pos not in X) & F[0, 20] (a.pos in T)\n", "other.hstl")
    fig, ax = _figure(dataclass_replace(_synth([_path()], [TraceRole.PLAN]), spec=spec), figures)
    other = _fills(ax)
    assert other["T"] == fills["G"] and other["X"] == fills["O"]


def test_a_region_name_keeps_off_a_trace_that_ends_in_its_corner(figures):
    # The plan ends in GOAL's top-left corner, where the name was always put: the end star covered it.
    end = (8.1, 9.9)
    p = np.linspace((0.0, 0.0), end, 21)
    fig, ax = _figure(_synth([p], [TraceRole.PLAN]), figures)
    renderer = fig.canvas.get_renderer()
    (name,) = [t for t in ax.texts if t.get_gid() == "name:GOAL"]
    bb = name.get_window_extent(renderer).padded(6)  # the star is 9 points wide
    x, y = ax.transData.transform(end)
    assert not (bb.x0 <= x <= bb.x1 and bb.y0 <= y <= bb.y1)
    # ... and it is still inside its region.
    (patch,) = [q for q in ax.patches if q.get_gid() == "region:GOAL"]
    assert patch.get_window_extent(renderer).padded(1).contains(*name.get_window_extent(renderer).p0)


def test_a_companion_is_drawn_over_the_bold_plan(figures):
    # b runs along a's path: on top of the plan, with a white edge, it stays visible.
    out = _synth([_path(), _path(shift=(0.02, 0.0))], [TraceRole.PLAN, TraceRole.WITNESS])
    fig, ax = _figure(out, figures)
    (plan,) = _lines(ax, "trace:a")
    (companion,) = _lines(ax, "trace:b")
    assert companion.get_zorder() > plan.get_zorder()
    assert plan.get_linewidth() > companion.get_linewidth()
    assert companion.get_path_effects()


CAR = """
system car
  state p in [0, 100], v in [0, 40]
  input a in [-3, 2]
  next p = p + 0.5 * v
  next v = v + 0.5 * a
  init p = 0, v = 0
end
horizon 20
formula forall r. G[0, 20] (r.v <= 12)
"""


def test_a_two_state_picture_draws_the_threshold_of_one_state(figures):
    # p against v: the speed limit v <= 12 is a horizontal line named "v = 12".
    out = api.verify(api.loads(CAR, "car.hstl"))
    assert out.verdict == "violated"
    fig, ax = _figure(out, figures)
    (line,) = _lines(ax, "threshold:")
    assert line.get_gid() == "threshold:12" and set(line.get_ydata()) == {12}
    assert "v = 12" in [t.get_text() for t in ax.texts]
    # A threshold of the x axis is a vertical line; one outside the picture is not drawn.
    out = api.verify(api.loads(CAR.replace("G[0, 20] (r.v <= 12)", "G[0, 20] (r.p <= 60 & r.v <= 400)"),
                               "car.hstl"))
    fig, ax = _figure(out, figures)
    (line,) = _lines(ax, "threshold:")
    assert line.get_gid() == "threshold:60" and set(line.get_xdata()) == {60}
    assert "p = 60" in [t.get_text() for t in ax.texts]


# ------------------------------------------------------------------ one-dimensional pictures

WALKER = """
system walker
  state x in [-5, 5]
  input u in int [-1, 1]
  next x = x + u
  init x = 0
end
horizon 3
region NEAR = box(x: [0.5, 1.5])
"""


def test_a_one_dimensional_counterexample_shows_regions_thresholds_and_the_step_it_fails(figures):
    # Only u = -1, -1, -1 reaches below -2.5: x = 0, -1, -2, -3 fails the G at step 3.
    out = api.verify(api.loads(WALKER + "formula forall a. G[0, 3] (a.x >= -2.5) | F[0, 3] (a.x in NEAR)\n",
                               "w.hstl"))
    assert out.verdict == "violated" and out.certainty == "witness"
    fig, ax = _figure(out, figures)
    bands = [p for p in ax.patches if p.get_gid() == "region:NEAR"]
    assert len(bands) == 1
    ext = bands[0].get_extents().transformed(ax.transData.inverted())
    assert ext.y0 == pytest.approx(0.5) and ext.y1 == pytest.approx(1.5)
    assert ext.x0 <= 0 and ext.x1 >= 3  # across the whole time axis
    assert "NEAR" in [t.get_text() for t in ax.texts]
    thresholds = _lines(ax, "threshold:")
    assert [ln.get_gid() for ln in thresholds] == ["threshold:-2.5"]
    assert set(thresholds[0].get_ydata()) == {-2.5}
    # G[0, 3] (x >= -2.5) fails first at step 3; the disjunction has no one step, so the step is the
    # Or's own (0).  Here the body is an Or, so the marked step is 0 ...
    (mark,) = _lines(ax, "violation")
    assert set(mark.get_xdata()) == {0}
    # ... and with the G alone, the step where the counterexample leaves x >= -2.5.
    out = api.verify(api.loads(WALKER + "formula forall a. G[0, 3] (a.x >= -2.5)\n", "w.hstl"))
    fig, ax = _figure(out, figures)
    (mark,) = _lines(ax, "violation")
    assert set(mark.get_xdata()) == {3}
    assert "violated at step 3" in _legend(ax)
    title = ax.get_title()
    assert "witness" not in title and "counterexample" in title and "violated" in title


def test_a_one_dimensional_picture_of_identical_traces_says_so(figures):
    spec = api.loads(WALKER + "formula exists a. exists b. F[0, 3] (a.x in NEAR) & F[0, 3] (b.x in NEAR)\n",
                     "w.hstl")
    path = np.array([[0.0], [1.0], [1.0], [1.0]])
    out = dataclass_replace(_synth(np.zeros((2, 21, 2)), [TraceRole.PLAN, TraceRole.WITNESS]), spec=spec,
                            traces=np.array([path, path]), inputs=np.zeros((2, 3, 1)))
    fig, ax = _figure(out, figures)
    assert "b (witness): same path as a" in _legend(ax)
    assert not _lines(ax, "violation")  # a plan violates nothing


def test_a_region_role_follows_negations_and_implications():
    from hypercheck.present.plot import region_roles

    spec = api.loads(ROLES + "region G = box(pos: [8, 10] x [8, 10])\nregion O = box(pos: [3, 5] x [3, 5])\n"
                     "region N = box(pos: [0, 1] x [0, 1])\nregion U = union(G, N)\n"
                     "formula exists a. !(!(F[0, 20] (a.pos in G))) & ((a.pos in N) -> G[0, 20] !(a.pos in O))\n",
                     "r.hstl")
    roles = region_roles(spec)
    # N is a premise (negated in "!p | q"), so only ever refused: an obstacle. U mixes a goal and an obstacle.
    assert roles == {"G": "goal", "O": "obstacle", "N": "obstacle", "U": "region"}


def test_a_robust_plan_is_drawn_with_its_runs_under_sampled_disturbances():
    walk = ("system w\n  state x in [-5, 5]\n  input u in [0, 1]\n{}  next x = x + u{}\n  init x = 0\nend\n"
            "horizon 3\nformula exists a. F[3, 3] (a.x >= 2)\n")
    out = api.synth(api.loads(walk.format("  disturbance d in [-0.1, 0.1]\n", " + d")))
    assert out.status == "plan" and out.how == "proved" and out.drifted is not None
    fig = figure_of(out)
    drift = [ln for ln in fig.axes[0].lines if (ln.get_gid() or "").startswith("drift:")]
    assert len(drift) == out.drifted.shape[1] == 24
    # Each is the plan's inputs re-simulated under one sampled disturbance sequence: from the
    # plan's start, within 0.1 a step of the nominal run, and at least one away from it.
    plan = out.traces[0][:, 0]
    gaps = [np.abs(ln.get_data()[1] - plan) for ln in drift]
    assert all(g[0] == 0 and (g <= 0.1 * np.arange(4) + 1e-9).all() for g in gaps) and max(g.max() for g in gaps) > 0
    plt.close(fig)
    # Without disturbances there is nothing to sample.
    nominal = api.synth(api.loads(walk.format("", "")))
    assert nominal.status == "plan" and nominal.drifted is None
