"""Pictures of outcomes (``--plot FILE``): traces over the first two output dimensions, regions drawn.

matplotlib is imported here only, and only when a picture is asked for; it
comes with the ``plot`` extra (``pip install 'hypercheck[plot]'``).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from .. import core as C
from ..core.expr import evaluate, to_text
from ..errors import HypercheckError
from ..semantics.monitor import ChoiceRole
from ..solve.outcome import FalsifyOutcome, MonitorOutcome, SimulationOutcome, SynthOutcome, VerifyOutcome
from ..solve.verdict import Certainty, How, TraceRole, Verdict

FORMATS = (".png", ".svg", ".pdf")

# Okabe & Ito's colour-blind-safe palette (Color Universal Design, 2008), in the order traces take it;
# yellow is last, as it is faint on white.
PALETTE = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#F0E442")
# The colour a role asks for first (the plan blue, a counterexample vermillion, ...); a trace whose
# colour is taken has the next free one, so no two highlighted traces share a colour.
_ROLE_COLOUR = {"plan": "#0072B2", "counterexample": "#D55E00", "witness": "#009E73", "sample": "#CC79A7",
                "candidate": "#E69F00", "closest": "#E69F00"}
# Role -> line style: the plan bold and solid, witnesses dashed, counterexamples dotted, samples dash-dotted.
# The plan lies under the other highlighted traces: a companion on or beside its path stays visible on
# top of it, with a white edge where it crosses the plan's colour.
_LINE = {
    "plan": dict(lw=2.6, ls="-", zorder=3),
    "witness": dict(lw=1.6, ls="--", zorder=4),
    "counterexample": dict(lw=1.8, ls=":", zorder=4),
    "sample": dict(lw=1.3, ls="-.", zorder=3),
    "candidate": dict(lw=1.8, ls="--", zorder=4),
    "closest": dict(lw=1.8, ls="--", zorder=4),
}
_PLAIN = dict(color="#7f7f7f", lw=0.8, ls="-", zorder=2, alpha=0.6)  # a trace of a monitored set, not chosen


def trace_colours(roles) -> list[str | None]:
    """The colour of each trace: its own palette colour for every highlighted one, None for plain traces."""
    out: list[str | None] = []
    used: set[str] = set()
    for k, r in enumerate(roles):
        if r == "trace":
            out.append(None)
            continue
        free = [c for c in PALETTE if c not in used] or list(PALETTE)  # more than 8: the palette again
        c = _ROLE_COLOUR.get(r) if _ROLE_COLOUR.get(r) in free else free[0]
        used.add(c)
        out.append(c)
    return out


def _style(roles, colours, i) -> dict:
    """The line style of trace ``i``: its role's line, its own colour; the first candidate boldest."""
    if roles[i] not in _LINE:
        return dict(_PLAIN)
    st = dict(_LINE[roles[i]], color=colours[i])
    if roles[i] == "candidate" and any(r == "candidate" for r in roles[:i]):
        st["lw"] = 1.4
    if st["zorder"] > _LINE["plan"]["zorder"]:
        from matplotlib import patheffects

        st["path_effects"] = [patheffects.withStroke(linewidth=st["lw"] + 1.6, foreground="white", alpha=0.9)]
    return st


# The largest magnitude a picture shows: beyond it matplotlib's limits and ticks overflow.
PLOT_SPAN = 1e300


class PlotError(HypercheckError):
    """The picture cannot be made (missing matplotlib, unknown file type, values no axes can span).

    ``path``: the picture's file, named in the message when it is known (the spec is not at fault).
    """

    path: str | None = None

    def render(self, path: str = "<spec>", source: str | None = None) -> str:
        return super().render(self.path or path, source)


# hypercheck is installed from a checkout (it is on no package index), so the extra's name
# helps only there; matplotlib itself installs anywhere.
_INSTALL = "install it with: pip install matplotlib  (in a checkout: pip install -e '.[plot]')"


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")  # files only; never a window
        import matplotlib.pyplot as plt

        matplotlib.rcParams["svg.fonttype"] = "none"  # SVG text stays text (searchable, editable)
    except ImportError:
        raise PlotError("plotting needs matplotlib, which is not installed", None,
                        _INSTALL) from None
    return plt


def check_path(path: str | Path) -> Path:
    """The plot path, refused before any solving if its type is not one written here or matplotlib is missing."""
    import importlib.util

    p = Path(path)
    if p.suffix.lower() not in FORMATS:
        raise PlotError(f"cannot plot to '{p}': the file must end in {', '.join(FORMATS)}")
    if importlib.util.find_spec("matplotlib") is None:  # say so before a long solve, not after it
        raise PlotError("plotting needs matplotlib, which is not installed", None,
                        _INSTALL)
    return p


def _output_of(spec: C.Spec) -> tuple[str, tuple[C.Expr, ...]]:
    """The output to draw: the first one with two or more dimensions, else the first, else the states."""
    outs = spec.system.outputs
    for o in outs:
        if len(o.exprs) >= 2:
            return o.name, o.exprs
    if outs:
        return outs[0].name, outs[0].exprs
    return "", tuple(C.Var("x", i) for i in range(len(spec.system.states)))


def output_values(exprs, states: np.ndarray) -> np.ndarray:
    """(T, k) values of the output expressions along one trace of states (T, nx)."""
    T = states.shape[0]
    return np.stack([np.broadcast_to(evaluate(e, lambda v: states[:, v.index]), (T,)) for e in exprs], axis=1)


def _polygon(A, b, box) -> np.ndarray | None:
    """Vertices (counter-clockwise) of {y : A y <= b} within ``box``, in two dimensions."""
    (x0, x1), (y0, y1) = box
    A = np.vstack([np.asarray(A, float)[:, :2], [[1, 0], [-1, 0], [0, 1], [0, -1]]])
    b = np.concatenate([np.asarray(b, float), [x1, -x0, y1, -y0]])
    pts = []
    for i in range(len(A)):
        for j in range(i + 1, len(A)):
            M = A[[i, j]]
            if abs(np.linalg.det(M)) < 1e-12:
                continue
            p = np.linalg.solve(M, b[[i, j]])
            if (A @ p <= b + 1e-9 * (1 + np.abs(b))).all():
                pts.append(p)
    if len(pts) < 3:
        return None
    pts = np.unique(np.round(np.array(pts), 12), axis=0)
    c = pts.mean(axis=0)
    return pts[np.argsort(np.arctan2(pts[:, 1] - c[1], pts[:, 0] - c[0]))]


def _regions_for(spec: C.Spec, output: str, dim: int):
    return [r for r in spec.regions if (r.output == output or (r.output is None and r.dim == dim))]


def _draw_region(ax, r: C.Region, box, role: str, label_it=True):
    """Draw the region filled as its role asks; gives back its name as a movable note (or None)."""
    from matplotlib.patches import Polygon, Rectangle

    if r.kind == "union":
        for m in r.members:
            _draw_region(ax, m, box, role, label_it=False)
        return None
    fill = dict(_ROLE_FILL[role], alpha=0.35, lw=0.9, zorder=1, gid=f"region:{r.name}")
    if r.kind == "box":
        lo, hi = np.clip(r.lo[:2], [box[0][0], box[1][0]], [box[0][1], box[1][1]]), \
            np.clip(r.hi[:2], [box[0][0], box[1][0]], [box[0][1], box[1][1]])
        patch = ax.add_patch(Rectangle(lo, hi[0] - lo[0], hi[1] - lo[1], **fill))
        anchor = (lo[0], hi[1])
    else:
        poly = _polygon(r.A, r.b, box)
        if poly is None:
            return None
        patch = ax.add_patch(Polygon(poly, closed=True, **fill))
        anchor = (poly[:, 0].min(), poly[:, 1].max())
    if not label_it:
        return None
    # In the region's top-left corner at first; _place_names moves it off the traces' markers.
    a = ax.annotate(r.name, anchor, textcoords="offset points", xytext=(3, -3), ha="left", va="top", fontsize=9,
                    zorder=6, color="#222222", weight="bold", gid=f"name:{r.name}")

    def corners(renderer):
        ext = patch.get_window_extent(renderer)
        to_data = ax.transData.inverted()
        return [(tuple(to_data.transform(p)), off, ha, va) for p, off, ha, va in [
            ((ext.x0, ext.y1), (3, -3), "left", "top"), ((ext.x1, ext.y1), (-3, -3), "right", "top"),
            ((ext.x0, ext.y0), (3, 3), "left", "bottom"), ((ext.x1, ext.y0), (-3, 3), "right", "bottom")]]

    return a, corners


# A region's fill says how the formula uses it, the same in every picture: a goal (its membership
# is only ever asked for), an obstacle (only ever refused: grey and hatched), or any other region.
_ROLE_FILL = {
    "goal": dict(facecolor="#7fcdaa", edgecolor="#1d6b4a"),
    "obstacle": dict(facecolor="#a8a8a8", edgecolor="#3c3c3c", hatch="///"),
    "region": dict(facecolor="#f0dc8c", edgecolor="#7a6a2a"),
}
_ROLE_LEGEND = {"goal": "goal region", "obstacle": "obstacle", "region": "region"}


def region_roles(spec: C.Spec) -> dict[str, str]:
    """Each region's role in the formula: "goal", "obstacle" or "region" (both, neither, or a union's mix).

    A goal is a region whose membership the formula tests only positively (under an even
    number of negations), an obstacle one it tests only negated.
    """
    uses = C.region_polarity(spec.body) if spec.body is not None else {}

    def polarity(r: C.Region) -> frozenset[bool]:
        if r.kind == "union":
            return frozenset().union(*(polarity(m) for m in r.members))
        return uses.get(r.name, frozenset())

    out = {}
    for r in spec.regions:
        ps = polarity(r)
        out[r.name] = "goal" if ps == {True} else "obstacle" if ps == {False} else "region"
    return out


def same_paths(names, ys, roles) -> dict[int, list[str]]:
    """For each highlighted trace, the earlier traces it coincides with (every plotted value within 1e-9)."""
    same: dict[int, list[str]] = {}
    for i in range(len(names)):
        if roles[i] == "trace":
            continue
        hits = [names[j] for j in range(i) if ys[j].shape == ys[i].shape
                and np.allclose(ys[j], ys[i], rtol=0.0, atol=1e-9)]
        if hits:
            same[i] = hits
    return same


def _legend_labels(names, roles, labels, same) -> list[str | None]:
    """The legend text of each trace: "name (role)" or the given label, and "same path as ..." where it is hidden."""
    out, plain_seen = [], False
    for i, r in enumerate(roles):
        if r == "trace":
            lab = labels.get(i) or (None if plain_seen else "traces")
            plain_seen = True
        else:
            lab = labels.get(i) or f"{names[i]} ({r})"
        if lab and i in same:
            lab += f": same path as {', '.join(same[i])}"
        out.append(lab)
    return out


def _draw_drifted(ax, spec: C.Spec, names, colours, drifted, exprs, xy) -> None:
    """Each trace's sampled disturbed runs, thin and faint in its colour, one legend entry for them all."""
    if drifted is None:
        return
    labelled = False
    for i, runs in enumerate(drifted):
        if not np.isfinite(runs).all():
            continue
        for run in runs:
            ax.plot(*xy(output_values(exprs, run)), color=colours[i], lw=0.6, alpha=0.35, zorder=1,
                    gid=f"drift:{names[i]}", label=None if labelled else f"{len(runs)} sampled disturbance sequences")
            labelled = True


def figure_traces(spec: C.Spec, names, states, roles, title: str = "", subtitle: str = "",
                  labels: dict | None = None, violation: int | None = None, signal=None, drifted=None):
    """The matplotlib figure of the traces (``states[i]`` of shape (T, nx), role per trace) over the spec's regions.

    ``labels`` maps a trace index to its legend text (default: "name (role)").
    ``violation``: the step at which the traces violate the formula, marked when given.
    ``signal``: a monitor's robustness signal (``MonitorSignal``), drawn under the traces.
    ``drifted``: sampled runs of the traces under the plan's disturbances, ``(len(names), M, T, nx)``
    with NaN for a trace that takes none: thin lines of the trace's colour under it.
    """
    labels = labels or {}
    plt = _pyplot()
    out_name, exprs = _output_of(spec)
    ys = [output_values(exprs, np.asarray(x)) for x in states]
    big = max((float(np.max(np.abs(y[np.isfinite(y)]), initial=0.0)) for y in ys), default=0.0)
    if not big <= PLOT_SPAN:  # matplotlib's axis arithmetic overflows near the largest float
        raise PlotError(f"cannot plot: a plotted value reaches {big:.3g}, more than a picture's axes can span"
                        f" (values up to {PLOT_SPAN:g} in size)")
    size = (6.4, 5.6) if len(exprs) >= 2 else (7.5, 4.2)
    if signal is None:
        fig, ax = plt.subplots(figsize=size, dpi=120)
    else:
        fig, (ax, sx) = plt.subplots(2, 1, figsize=(size[0], size[1] + 2.4), dpi=120,
                                     gridspec_kw={"height_ratios": [size[1], 2.0]})
        _draw_signal(sx, signal)
    rank = {"trace": 0, "sample": 1, "counterexample": 2, "witness": 3}
    order = sorted(range(len(names)), key=lambda i: rank.get(roles[i], 4))
    colours = trace_colours(roles)
    same = same_paths(names, ys, roles)
    legend = _legend_labels(names, roles, labels, same)
    comp = _component_names(spec, out_name, exprs)
    role_of = region_roles(spec)
    shown_roles: set[str] = set()
    notes: list = []  # (annotation, its candidate places) for _place_names
    if len(exprs) >= 2:
        box = _view_box(spec, ys)
        for r in _regions_for(spec, out_name, len(exprs)):
            if r.kind == "union" and all(any(m.name == s.name for s in spec.regions) for m in r.members):
                continue  # drawn through its members already
            note = _draw_region(ax, r, box, role_of[r.name])
            if note is not None:
                notes.append(note)
            shown_roles.add(role_of[r.name])
        # One-dimensional regions over a plotted component are bands across the picture.
        for r in (r for r in spec.regions if r.dim == 1 and r.kind == "box" and r.output in comp[:2]):
            fill = dict(_ROLE_FILL[role_of[r.name]], alpha=0.3, lw=0, zorder=0, gid=f"region:{r.name}")
            shown_roles.add(role_of[r.name])
            if r.output == comp[0]:
                ax.axvspan(r.lo[0], r.hi[0], **fill)
                ax.annotate(r.name, (r.lo[0], box[1][1]), textcoords="offset points", xytext=(3, -3), ha="left",
                            va="top", fontsize=9, weight="bold", color="#222222")
            else:
                ax.axhspan(r.lo[0], r.hi[0], **fill)
                ax.annotate(r.name, (box[0][0], r.hi[0]), textcoords="offset points", xytext=(3, -3), ha="left",
                            va="top", fontsize=9, weight="bold", color="#222222")
        # A comparison of one plotted component with a constant (v <= 12): a line across the picture.
        for k, name in enumerate(comp[:2]):
            notes += _draw_thresholds(ax, spec, exprs[k], name, vertical=k == 0, within=box[k])
        _draw_drifted(ax, spec, names, colours, drifted, exprs, lambda y: (y[:, 0], y[:, 1]))
        for i in order:
            y, st = ys[i], _style(roles, colours, i)
            ax.plot(y[:, 0], y[:, 1], label=legend[i], gid=f"trace:{names[i]}", **st)
            if roles[i] != "trace":
                ax.plot(y[:, 0], y[:, 1], "o", ms=2.6 if roles[i] in ("plan", "candidate") else 2.0, color=st["color"],
                        zorder=st["zorder"])
                ax.plot(y[0, 0], y[0, 1], "s", ms=6, color=st["color"], zorder=7, gid=f"start:{names[i]}")
                ax.plot(y[-1, 0], y[-1, 1], "*", ms=9, color=st["color"], zorder=7, gid=f"end:{names[i]}")
        if violation is not None:
            for i in (i for i, r in enumerate(roles) if r == "counterexample" and violation < len(ys[i])):
                ax.plot(ys[i][violation, 0], ys[i][violation, 1], "X", ms=10, color=colours[i], mec="white",
                        zorder=9, gid="violation", label=f"{names[i]} violates at step {violation}")
        ax.set_xlim(*box[0])
        ax.set_ylim(*box[1])
        if out_name:  # a declared output (a position, say): both axes in the same units
            ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel(comp[0])
        ax.set_ylabel(comp[1])
    else:
        t = np.arange(ys[0].shape[0]) if ys else np.arange(1)
        shown_roles |= _draw_bands(ax, spec, out_name, comp[0], role_of)
        _draw_thresholds(ax, spec, exprs[0], comp[0])
        _draw_drifted(ax, spec, names, colours, drifted, exprs, lambda y: (np.arange(len(y)), y[:, 0]))
        for i in order:
            st = _style(roles, colours, i)
            ax.plot(t, ys[i][:, 0], marker="o" if roles[i] != "trace" else None, ms=2.5, label=legend[i],
                    gid=f"trace:{names[i]}", **st)
        if violation is not None:
            ax.axvline(violation, color="#D55E00", lw=1.2, ls="-", zorder=6, gid="violation",
                       label=f"violated at step {violation}")
        from matplotlib.ticker import MaxNLocator

        ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # time steps are whole numbers
        ax.set_xlabel("time step")
        ax.set_ylabel(comp[0])
    ax.grid(True, lw=0.3, alpha=0.5)
    leg = None
    if any(legend):
        # Traces in the legend in their prefix order (they are drawn plain ones first), notes after them.
        handles, texts = ax.get_legend_handles_labels()
        key = {f"trace:{n}": k for k, n in enumerate(names)}
        pairs = sorted(zip(handles, texts), key=lambda hl: key.get(hl[0].get_gid(), len(names)))
        pairs += _role_patches(shown_roles)
        leg = ax.legend([h for h, _ in pairs], [t for _, t in pairs], loc="best", fontsize=8, framealpha=0.85)
    if title:
        ax.set_title(title + (f"\n{subtitle}" if subtitle else ""), fontsize=10)
    with warnings.catch_warnings():  # a legend too wide to fit is drawn as it is: not the user's to fix
        warnings.filterwarnings("ignore", "Tight layout not applied", UserWarning)
        fig.tight_layout()
    if len(exprs) >= 2:
        fig.canvas.draw()  # the layout and the legend's place are fixed before step labels are placed
        if leg is not None:
            _freeze_legend(ax, leg, fig.canvas.get_renderer())
        marks = _marks(ax, [ys[i] if roles[i] != "trace" else None for i in range(len(ys))])
        _place_names(fig, ax, marks, notes)
        skip = set(same)  # a trace on an earlier one's path: its labels would sit on that one's
        _mark_steps(fig, ax, [ys[i] if i not in skip and roles[i] != "trace" else None for i in range(len(ys))],
                    names, colours, marks)
    return fig


def plot_traces(spec: C.Spec, names, states, roles, path, title: str = "", subtitle: str = "",
                labels: dict | None = None, violation: int | None = None) -> Path:
    """Draw the traces and the spec's regions to ``path`` (see :func:`figure_traces`)."""
    p = check_path(path)
    return _save(figure_traces(spec, names, states, roles, title, subtitle, labels, violation), p)


def _save(fig, p: Path) -> Path:
    """Write the figure to ``p`` atomically (traceio.replacing: whole or not at all; an OSError named)."""
    import matplotlib.pyplot as plt

    from ..traceio import replacing

    try:
        with replacing(p) as tmp:
            fig.savefig(tmp, format=p.suffix[1:].lower())
    finally:
        plt.close(fig)
    return p


def _interval(r: C.Region) -> tuple[float, float] | None:
    """A one-dimensional box or polytope as ``(lo, hi)`` (None if empty)."""
    if r.kind == "box":
        return r.lo[0], r.hi[0]
    lo, hi = -np.inf, np.inf
    for (a, *_), b in zip(r.A, r.b):
        if a > 0:
            hi = min(hi, b / a)
        elif a < 0:
            lo = max(lo, b / a)
        elif b < 0:
            return None
    return (lo, hi) if lo <= hi else None


def _draw_bands(ax, spec: C.Spec, out_name: str, comp: str, role_of: dict[str, str]) -> set[str]:
    """The one-dimensional regions over the plotted value as horizontal bands across time, each named.

    Gives back the roles of the regions drawn (for the legend).
    """
    regions = [r for r in spec.regions if r.dim == 1 and r.output in (out_name or None, comp, None)]
    drawn = set()
    for r in regions:
        fill = dict(_ROLE_FILL[role_of[r.name]], alpha=0.3, lw=0, zorder=0, gid=f"region:{r.name}")
        for m in (r.members if r.kind == "union" else (r,)):
            span = _interval(m)
            if span is None:
                continue
            lo, hi = (float(np.clip(v, -1e300, 1e300)) for v in span)
            ax.axhspan(lo, hi, **fill)
            drawn.add(role_of[r.name])
            if np.isfinite(span[1]):
                ax.annotate(r.name, (0, hi), xycoords=("axes fraction", "data"), textcoords="offset points",
                            xytext=(3, -2), ha="left", va="top", fontsize=8, weight="bold", color="#222222")
    return drawn


def _role_patches(roles: set[str]) -> list:
    """Legend entries (handle, text) for the region roles a picture shows, in a fixed order."""
    from matplotlib.patches import Patch

    return [(Patch(**_ROLE_FILL[r], alpha=0.35, gid=f"role:{r}"), _ROLE_LEGEND[r])
            for r in ("goal", "obstacle", "region") if r in roles]


def thresholds(spec: C.Spec, e: C.Expr) -> list[tuple[float, list[str]]]:
    """The values of ``e`` at which an atomic comparison of the formula over ``e`` of one trace changes truth.

    An atom ``s * e + c >= 0`` (or ``>``, or ``==`` within the tolerance) of a single trace is a
    threshold at ``-c / s``; each value once, with the atoms' source texts.
    """
    from ..core.expr import linear_form
    from ..core.walk import atoms

    if spec.body is None:
        return []
    base = linear_form(e)
    if base is None or not base[0]:
        return []
    found: dict[float, list[str]] = {}
    for a in atoms(spec.body):
        if a.kind is not C.AtomKind.COMPARE:
            continue
        for row in a.rows:
            lf = linear_form(row)
            if lf is None or len({v.trace for v in lf[0]}) != 1:
                continue
            coefs = {(v.kind, v.index): c for v, c in lf[0].items()}
            ref = {(v.kind, v.index): c for v, c in base[0].items()}
            if coefs.keys() != ref.keys():
                continue
            k0 = next(iter(ref))
            s = coefs[k0] / ref[k0]
            if not all(np.isclose(coefs[k], s * ref[k], rtol=1e-12, atol=0.0) for k in ref):
                continue
            # row = s * (e - base const) + lf const, so row = 0 at e = base const - lf const / s.
            value = round(base[1] - lf[1] / s, 12) + 0.0
            texts = found.setdefault(value, [])
            if a.label and a.label not in texts:
                texts.append(a.label)
    return sorted(found.items())


def _draw_thresholds(ax, spec: C.Spec, e: C.Expr, name: str, vertical: bool = False, within=None) -> list:
    """A dashed line at each threshold of ``e`` (:func:`thresholds`), named "v = 12" at one of its ends.

    Horizontal (the value on the y axis) unless ``vertical``; only those inside ``within`` (lo, hi) if given.
    Gives back the names as movable notes (see :func:`_place_names`).
    """
    notes: list = []
    for value, _ in thresholds(spec, e):
        if within is not None and not within[0] <= value <= within[1]:
            continue
        text = f"{name} = {value:g}"
        line = dict(color="#444444", lw=0.9, ls=(0, (4, 3)), zorder=1, gid=f"threshold:{value:g}")
        note = dict(textcoords="offset points", fontsize=7, color="#444444", zorder=6, gid=f"name:{text}")
        if vertical:
            ax.axvline(value, **line)
            ends = [((value, 1), (2, -3), "left", "top"), ((value, 0), (2, 3), "left", "bottom")]
            a = ax.annotate(text, ends[0][0], xycoords=("data", "axes fraction"), xytext=ends[0][1], ha="left",
                            va="top", rotation=90, **note)
        else:
            ax.axhline(value, **line)
            ends = [((1, value), (-3, 2), "right", "bottom"), ((0, value), (3, 2), "left", "bottom")]
            a = ax.annotate(text, ends[0][0], xycoords=("axes fraction", "data"), xytext=ends[0][1], ha="right",
                            va="bottom", **note)
        notes.append((a, lambda renderer, ends=ends: ends))
    return notes


def _view_box(spec, ys):
    """The plotted area: the state bounds of the output components when they are plain states, else the data."""
    pts = np.concatenate([y[:, :2] for y in ys]) if ys else np.zeros((1, 2))
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    for r in spec.regions:
        if r.kind == "box" and r.dim >= 2:
            lo = np.minimum(lo, np.array(r.lo[:2]))
            hi = np.maximum(hi, np.array(r.hi[:2]))
    lo = np.where(np.isfinite(lo), lo, -1.0)
    hi = np.where(np.isfinite(hi), hi, 1.0)
    pad = 0.04 * np.maximum(hi - lo, 1e-9)
    return ((lo[0] - pad[0], hi[0] + pad[0]), (lo[1] - pad[1], hi[1] + pad[1]))


def _freeze_legend(ax, leg, renderer) -> None:
    """Keep the legend where "best" put it, so labels placed around it do not move it at saving."""
    bb = leg.get_window_extent(renderer)
    x0, y0 = ax.transAxes.inverted().transform((bb.x0, bb.y0))
    if hasattr(leg, "set_loc"):
        leg.set_loc((x0, y0))
    else:  # matplotlib < 3.8
        leg._loc = (x0, y0)


def _marks(ax, ys) -> tuple[np.ndarray, np.ndarray]:
    """What a label must not cover, in display pixels as rows (x, y, radius).

    First the markers of each highlighted trace (``ys[i]``; None: a plain trace): its samples, and
    its start square and end star, which are larger; then points 2 pixels apart along its line
    and along each threshold line.
    """
    markers, lines = [np.zeros((0, 3))], [np.zeros((0, 3))]
    for y in ys:
        if y is None or not len(y):
            continue
        pix = ax.transData.transform(y[:, :2])
        r = np.full((len(pix), 1), 3.0)
        r[0] = r[-1] = 7.0
        markers.append(np.hstack([pix, r]))
        for a, b in zip(pix[:-1], pix[1:]):
            n = max(int(np.hypot(*(b - a)) // 2.0), 1)
            t = np.linspace(0.0, 1.0, n + 1)[:, None]
            lines.append(np.hstack([a + t * (b - a), np.full((n + 1, 1), 1.5)]))
    box = ax.get_window_extent()
    for ln in (ln for ln in ax.lines if (ln.get_gid() or "").startswith("threshold:")):
        (x0, y0), (x1, y1) = ln.get_transform().transform(np.column_stack([ln.get_xdata(), ln.get_ydata()])[[0, -1]])
        n = max(int(max(box.width, box.height) // 2.0), 1)
        t = np.linspace(0.0, 1.0, n + 1)
        lines.append(np.column_stack([x0 + t * (x1 - x0), y0 + t * (y1 - y0), np.full(n + 1, 1.5)]))
    return np.vstack(markers), np.vstack(lines)


def _covers(bb, pts: np.ndarray) -> int:
    """How many of ``pts`` (rows x, y, radius) the display box ``bb`` comes within their radius of."""
    if not len(pts):
        return 0
    x, y, r = pts[:, 0], pts[:, 1], pts[:, 2]
    return int(np.count_nonzero((x >= bb.x0 - r) & (x <= bb.x1 + r) & (y >= bb.y0 - r) & (y <= bb.y1 + r)))


def _place_names(fig, ax, marks, notes) -> None:
    """Put each note (a region's name, a threshold's) where it covers the fewest markers, then lines.

    ``notes``: (annotation, places) with ``places(renderer)`` its candidate (xy, offset, ha, va),
    preferred first; a note covering an earlier one or the legend is placed elsewhere if it can be.
    """
    renderer = fig.canvas.get_renderer()
    markers, lines = marks
    placed = [] if ax.get_legend() is None else [ax.get_legend().get_window_extent(renderer).padded(2)]
    for a, places in notes:
        best = None
        for k, (xy, off, ha, va) in enumerate(places(renderer)):
            a.xy, a.xyann = xy, off
            a.set_horizontalalignment(ha)
            a.set_verticalalignment(va)
            bb = a.get_window_extent(renderer)
            score = (sum(bb.overlaps(o) for o in placed), _covers(bb, markers), _covers(bb, lines), k)
            if best is None or score < best[0]:
                best = (score, xy, off, ha, va)
            if score[:3] == (0, 0, 0):
                break
        _, a.xy, a.xyann, ha, va = best
        a.set_horizontalalignment(ha)
        a.set_verticalalignment(va)
        placed.append(a.get_window_extent(renderer).padded(1))


# Where a step label may sit around its point (offset points, then alignment), nearest first.
_SLOTS = [((4, 4), "left", "bottom"), ((4, -4), "left", "top"), ((-4, 4), "right", "bottom"),
          ((-4, -4), "right", "top"), ((0, 6), "center", "bottom"), ((0, -6), "center", "top"),
          ((7, 0), "left", "center"), ((-7, 0), "right", "center")]
_SLOTS += [((2 * dx, 2 * dy), ha, va) for (dx, dy), ha, va in _SLOTS]
_STEP = 5  # every fifth step is labelled
_SHARED = "#222222"  # a step label shared by traces that are at those steps on one spot


def _mark_steps(fig, ax, ys, names, colours, marks) -> None:
    """Label every fifth step of each highlighted trace (``ys[i]`` None: no labels), no two labels overlapping.

    Steps of one trace that fall on the same spot share one label ("5, 10"), and traces at the
    same steps on the same spot (a common start) share one, in dark grey. Each label takes the
    first place around its point that stays inside the axes, clear of the legend, the region
    names and every label placed before, and clear of the traces' markers and lines; failing
    that, one that covers a line but no marker; failing that, any place clear of text; a label
    with no such place is left out.
    """
    renderer = fig.canvas.get_renderer()
    inside = ax.get_window_extent(renderer)
    taken = [t.get_window_extent(renderer).padded(1) for t in ax.texts]
    if ax.get_legend() is not None:
        taken.append(ax.get_legend().get_window_extent(renderer).padded(2))
    markers, lines = marks
    labels: list[tuple[list[int], list[int], np.ndarray]] = []  # (traces, steps, point in data)
    for i, y in enumerate(ys):
        if y is None:
            continue
        pix = ax.transData.transform(y[:, :2])
        groups: list[list[int]] = []
        for k in range(0, y.shape[0], _STEP):
            g = next((g for g in groups if np.hypot(*(pix[k] - pix[g[0]])) < 4.0), None)
            if g is None:
                groups.append([k])
            else:
                g.append(k)
        for g in groups:
            twin = next((lab for lab in labels if lab[1] == g and i not in lab[0]
                         and np.hypot(*(ax.transData.transform(lab[2]) - pix[g[0]])) < 4.0), None)
            if twin is not None:
                twin[0].append(i)
            else:
                labels.append(([i], g, y[g[0], :2]))
    from matplotlib.transforms import Bbox

    points = fig.dpi / 72.0  # pixels per point of offset
    for owners, steps, point in labels:
        text = ", ".join(map(str, steps))
        colour = colours[owners[0]] if len(owners) == 1 else _SHARED
        gid = "step:" + "+".join(names[i] for i in owners)
        a = ax.annotate(text, point, textcoords="offset points", xytext=(0, 0), ha="left", va="bottom",
                        fontsize=6.5, color=colour, zorder=8, gid=gid)
        # The text is laid out once; its box at each slot is that box moved (offset and alignment).
        first = a.get_window_extent(renderer)
        w, h = first.width, first.height
        x, y = first.x0, first.y0

        def slot_box(off, ha, va):
            x0 = x + off[0] * points - (w if ha == "right" else w / 2 if ha == "center" else 0.0)
            y0 = y + off[1] * points - (h if va == "top" else h / 2 if va == "center" else 0.0)
            return Bbox.from_bounds(x0, y0, w, h)

        found = None
        for strict in (2, 1, 0):  # clear of markers and lines; of markers; of text only
            for off, ha, va in _SLOTS:
                bb = slot_box(off, ha, va)
                if not (bb.x0 >= inside.x0 and bb.x1 <= inside.x1 and bb.y0 >= inside.y0 and bb.y1 <= inside.y1):
                    continue
                if any(bb.overlaps(o) for o in taken):
                    continue
                if strict >= 1 and _covers(bb, markers) or strict == 2 and _covers(bb, lines):
                    continue
                found = (bb, off, ha, va)
                break
            if found is not None:
                break
        if found is None:
            a.remove()
        else:
            bb, a.xyann, ha, va = found
            a.set_horizontalalignment(ha)
            a.set_verticalalignment(va)
            taken.append(bb.padded(1))


def _component_names(spec, out_name, exprs):
    names = spec.system.state_names
    comp = []
    for k, e in enumerate(exprs):
        if isinstance(e, C.Var) and e.kind == "x":
            comp.append(names[e.index])
        else:
            comp.append(f"{out_name}[{k}]" if out_name else to_text(e, lambda v: names[v.index]))
    return comp


def _verify_words(verdict, certainty) -> str:
    """The verdict and how it is known: a verdict shown by traces says which they are (counterexample or witness)."""
    if certainty is Certainty.WITNESS:
        shown_by = TraceRole.COUNTEREXAMPLE if verdict is Verdict.VIOLATED else TraceRole.WITNESS
        return f"{verdict} (shown by a {shown_by})"
    return f"{verdict}" if certainty == verdict else f"{verdict} ({certainty})"


def _draw_signal(ax, signal) -> None:
    """The robustness signal as a step line over t, the zero line, and the times it is false shaded."""
    from matplotlib.ticker import MaxNLocator

    t = signal.times
    r = np.asarray(signal.robustness, dtype=float)
    finite = r[np.isfinite(r)]
    span = float(np.max(np.abs(finite), initial=1.0)) if finite.size else 1.0
    shown = np.clip(r, -2 * span, 2 * span)  # +-inf (true or false for sure) drawn at the edge
    ax.step(t, shown, where="post", color="#0072B2", lw=1.2, label="robustness", gid="signal")
    ax.axhline(0, color="#444444", lw=0.8)
    false = ~np.asarray(signal.holds, dtype=bool)
    if false.any():
        ax.fill_between(t, 0, 1, where=false, step="post", transform=ax.get_xaxis_transform(), color="#D55E00",
                        alpha=0.15, lw=0, label="false", gid="signal-false")
    ax.set_xlabel("time step")
    ax.set_ylabel("robustness")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.legend(loc="best", fontsize=8, framealpha=0.85)


def figure_of(out: SynthOutcome | VerifyOutcome | MonitorOutcome | SimulationOutcome):
    """The matplotlib figure of a synth, verify, monitor or simulation outcome (what :func:`plot_outcome` saves)."""
    spec = out.spec
    if isinstance(out, SimulationOutcome):  # rollouts only: no formula was evaluated, so no roles
        sig = out.traces
        labels = {i: tid for i, tid in enumerate(sig.ids)} if len(sig.ids) <= 8 else {}
        return figure_traces(spec, list(sig.ids), sig.values, ["trace"] * len(sig.ids),
                             f"{Path(spec.path).name}: {len(sig.ids)} simulated trace(s)", "", labels)
    if isinstance(out, MonitorOutcome):
        sig = out.traces
        roles: list[str] = ["trace"] * len(sig.ids)
        # The monitor's critical path: witness / counterexample decide the verdict; best / worst
        # are the extreme traces of a quantifier that did not decide it.
        as_role = {ChoiceRole.WITNESS: TraceRole.WITNESS, ChoiceRole.COUNTEREXAMPLE: TraceRole.COUNTEREXAMPLE,
                   ChoiceRole.BEST: TraceRole.SAMPLE, ChoiceRole.WORST: TraceRole.SAMPLE}
        notes: dict[int, list[str]] = {}
        rank = {"trace": 0, TraceRole.SAMPLE: 1, TraceRole.COUNTEREXAMPLE: 2, TraceRole.WITNESS: 2}
        for c in out.choices:
            r = as_role[c.role]
            if rank[r] >= rank[roles[c.trace]]:
                roles[c.trace] = r
            notes.setdefault(c.trace, []).append(f"{c.quantifier.name}: {c.role}")
        labels = {i: f"{sig.ids[i]} ({', '.join(n)})" for i, n in notes.items()}
        title = f"{Path(spec.path).name}: {out.verdict} over {len(sig.ids)} traces"
        violation = out.violation_step
        return figure_traces(spec, list(sig.ids), sig.values, roles, title,
                             f"robustness {out.robustness:.4g}", labels, violation, out.signal)
    if isinstance(out, FalsifyOutcome):
        if out.traces is None:
            raise PlotError(f"nothing to plot: the falsification reached no trace of the system ({out.message})")
        low = "" if out.robustness is None else f", robustness {out.robustness:.4g}"
        if out.falsified:
            sub = f"falsified after {out.simulations_to_falsify} simulations{low}"
            violation = out.violation_step
        else:
            sub = f"not falsified in {out.simulations} simulations{low}\nthe closest traces reached; they satisfy" \
                  " the formula"
            violation = None
        return figure_traces(spec, list(out.names), out.traces, list(out.roles), Path(spec.path).name, sub, {},
                             violation)
    if out.traces is None:
        command = "synth" if isinstance(out, SynthOutcome) else "verify"
        raise PlotError(f"nothing to plot: the {command} outcome has no traces ({out.message})")
    roles = list(out.roles)
    violation = None
    if isinstance(out, SynthOutcome):
        how = out.certainty
        sub = (f"{out.status}" if how == out.status else f"{out.status} ({how})")
        if out.robustness is not None:
            sub += f", robustness {out.robustness:.4g}"
    else:
        sub = _verify_words(out.verdict, out.certainty)
        violation = out.violation_step
    if TraceRole.CANDIDATE in roles:
        sub += "\nbest candidate reached; it does NOT satisfy the formula"
    labels = {}
    if isinstance(out, SynthOutcome) and out.how is How.NOT_PROVED:
        labels[0] = f"{out.names[0]} (plan, not proved)"
    drifted = out.drifted if isinstance(out, SynthOutcome) else None
    return figure_traces(spec, list(out.names), out.traces, roles, Path(spec.path).name, sub, labels, violation,
                         drifted=drifted)


def plot_outcome(out: SynthOutcome | VerifyOutcome | MonitorOutcome | SimulationOutcome, path) -> Path:
    """The picture of a synth, verify, monitor or simulation outcome, written to ``path``."""
    p = check_path(path)
    try:
        fig = figure_of(out)
    except PlotError as e:
        e.path = e.path or str(p)
        raise
    return _save(fig, p)
