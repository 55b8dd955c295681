"""Pictures of outcomes (``--plot FILE``): traces over the first two output dimensions, regions drawn.

matplotlib is imported here only, and only when a picture is asked for; it
comes with the ``plot`` extra (``pip install 'hypercheck[plot]'``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import core as C
from ..core.expr import evaluate, to_text
from ..errors import HypercheckError
from ..semantics.monitor import ChoiceRole
from ..solve.outcome import MonitorOutcome, SimulationOutcome, SynthOutcome, VerifyOutcome
from ..solve.verdict import How, TraceRole

FORMATS = (".png", ".svg", ".pdf")

# Role -> line style: the plan bold, witnesses dashed, counterexamples dotted red.
_STYLE = {
    "plan": dict(color="#1f4e9c", lw=2.6, ls="-", zorder=5),
    "witness": dict(color="#2a9d4b", lw=1.5, ls="--", zorder=4),
    "counterexample": dict(color="#c0392b", lw=1.5, ls=":", zorder=4),
    "sample": dict(color="#8e5ea2", lw=1.2, ls="-.", zorder=3),
    "candidate": dict(color="#e67e22", lw=1.6, ls="--", zorder=4),
    "trace": dict(color="#7f7f7f", lw=0.8, ls="-", zorder=2, alpha=0.6),
}


_CANDIDATE_COLOURS = ("#e67e22", "#b9770e", "#f5b041", "#a04000")


def _style(roles, i) -> dict:
    """The line style of trace ``i``; several candidates get shades of one colour, the first boldest."""
    st = dict(_STYLE.get(roles[i], _STYLE["trace"]))
    if roles[i] == "candidate":
        k = sum(r == "candidate" for r in roles[:i])
        st["color"] = _CANDIDATE_COLOURS[k % len(_CANDIDATE_COLOURS)]
        st["lw"] = 2.2 if k == 0 else 1.4
    return st


class PlotError(HypercheckError):
    """The picture cannot be made (missing matplotlib, unknown file type)."""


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


def _draw_region(ax, r: C.Region, box, color, label_it=True):
    from matplotlib.patches import Polygon, Rectangle

    if r.kind == "union":
        for m in r.members:
            _draw_region(ax, m, box, color, label_it=False)
        return
    if r.kind == "box":
        lo, hi = np.clip(r.lo[:2], [box[0][0], box[1][0]], [box[0][1], box[1][1]]), \
            np.clip(r.hi[:2], [box[0][0], box[1][0]], [box[0][1], box[1][1]])
        ax.add_patch(Rectangle(lo, hi[0] - lo[0], hi[1] - lo[1], facecolor=color, edgecolor="#555555",
                               alpha=0.35, lw=0.8, zorder=1))
        anchor = (lo[0], hi[1])
    else:
        poly = _polygon(r.A, r.b, box)
        if poly is None:
            return
        ax.add_patch(Polygon(poly, closed=True, facecolor=color, edgecolor="#555555", alpha=0.35, lw=0.8,
                             zorder=1))
        anchor = (poly[:, 0].min(), poly[:, 1].max())
    if label_it:
        # In the region's top-left corner, where traces ending in the region rarely cover it.
        ax.annotate(r.name, anchor, textcoords="offset points", xytext=(3, -3), ha="left", va="top", fontsize=9,
                    zorder=6, color="#222222", weight="bold")


_REGION_COLOURS = ("#f4d35e", "#9ad1d4", "#f7a072", "#b5e48c", "#cdb4db", "#ffd6a5", "#a0c4ff", "#e9c46a")


def plot_traces(spec: C.Spec, names, states, roles, path, title: str = "", subtitle: str = "",
                labels: dict | None = None) -> Path:
    """Draw the traces (``states[i]`` of shape (T, nx), role per trace) and the spec's regions to ``path``.

    ``labels`` maps a trace index to its legend text (default: "name (role)").
    """
    labels = labels or {}
    p = check_path(path)
    plt = _pyplot()
    out_name, exprs = _output_of(spec)
    ys = [output_values(exprs, np.asarray(x)) for x in states]
    fig, ax = plt.subplots(figsize=(6.4, 5.6) if len(exprs) >= 2 else (7.5, 4.2), dpi=120)
    rank = {"trace": 0, "sample": 1, "counterexample": 2, "witness": 3}
    order = sorted(range(len(names)), key=lambda i: rank.get(roles[i], 4))
    labelled = set()
    if len(exprs) >= 2:
        box = _view_box(spec, ys)
        for k, r in enumerate(_regions_for(spec, out_name, len(exprs))):
            if r.kind == "union" and all(any(m.name == s.name for s in spec.regions) for m in r.members):
                continue  # drawn through its members already
            _draw_region(ax, r, box, _REGION_COLOURS[k % len(_REGION_COLOURS)])
        comp = _component_names(spec, out_name, exprs)
        # One-dimensional regions over a plotted component are bands across the picture.
        for k, r in enumerate(r for r in spec.regions if r.dim == 1 and r.kind == "box" and r.output in comp[:2]):
            colour = _REGION_COLOURS[(k + 3) % len(_REGION_COLOURS)]
            if r.output == comp[0]:
                ax.axvspan(r.lo[0], r.hi[0], color=colour, alpha=0.3, zorder=0)
                ax.annotate(r.name, (r.lo[0], box[1][1]), textcoords="offset points", xytext=(3, -3), ha="left",
                            va="top", fontsize=9, weight="bold", color="#222222")
            else:
                ax.axhspan(r.lo[0], r.hi[0], color=colour, alpha=0.3, zorder=0)
                ax.annotate(r.name, (box[0][0], r.hi[0]), textcoords="offset points", xytext=(3, -3), ha="left",
                            va="top", fontsize=9, weight="bold", color="#222222")
        for i in order:
            y, st = ys[i], _style(roles, i)
            lab = labels.get(i) or (f"{names[i]} ({roles[i]})" if roles[i] != "trace"
                                    else ("traces" if "trace" not in labelled else None))
            same = [names[j] for j in range(len(names)) if j != i and roles[i] != "trace"
                    and ys[j].shape == y.shape and np.allclose(ys[j], y, atol=1e-9)]
            if lab and same:
                lab += f", same path as {', '.join(same)}"
            labelled.add(roles[i])
            ax.plot(y[:, 0], y[:, 1], label=lab, **st)
            if roles[i] != "trace":
                ax.plot(y[:, 0], y[:, 1], "o", ms=2.6 if roles[i] in ("plan", "candidate") else 2.0, color=st["color"],
                        zorder=st["zorder"])
                ax.plot(y[0, 0], y[0, 1], "s", ms=6, color=st["color"], zorder=7)
                ax.plot(y[-1, 0], y[-1, 1], "*", ms=9, color=st["color"], zorder=7)
        _mark_steps(ax, ys, roles)
        ax.set_xlim(*box[0])
        ax.set_ylim(*box[1])
        if out_name:  # a declared output (a position, say): both axes in the same units
            ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel(comp[0])
        ax.set_ylabel(comp[1])
    else:
        t = np.arange(ys[0].shape[0]) if ys else np.arange(1)
        for r in _regions_for(spec, out_name, 1):
            if r.kind == "box":
                ax.axhspan(r.lo[0], r.hi[0], alpha=0.2, color="#f4d35e", zorder=0)
                ax.text(t[-1], (r.lo[0] + r.hi[0]) / 2, f" {r.name}", va="center", fontsize=8)
        for i in order:
            st = _style(roles, i)
            lab = labels.get(i) or (f"{names[i]} ({roles[i]})" if roles[i] != "trace"
                                    else ("traces" if "trace" not in labelled else None))
            labelled.add(roles[i])
            ax.plot(t, ys[i][:, 0], marker="o" if roles[i] != "trace" else None, ms=2.5, label=lab, **st)
        ax.set_xlabel("time step")
        ax.set_ylabel(_component_names(spec, out_name, exprs)[0])
    ax.grid(True, lw=0.3, alpha=0.5)
    if any(r != "trace" for r in roles) or labelled:
        ax.legend(loc="best", fontsize=8, framealpha=0.85)
    if title:
        ax.set_title(title + (f"\n{subtitle}" if subtitle else ""), fontsize=10)
    fig.tight_layout()
    fig.savefig(p)
    plt.close(fig)
    return p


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


def _mark_steps(ax, ys, roles):
    """Label every fifth time step along the plan (or the first highlighted trace)."""
    for want in ("plan", "candidate", "witness", "counterexample", "sample"):
        idx = [i for i, r in enumerate(roles) if r == want]
        if idx:
            y = ys[idx[0]]
            for k in range(0, y.shape[0], 5):
                ax.annotate(str(k), y[k, :2], textcoords="offset points", xytext=(4, 4), fontsize=6.5,
                            color=_STYLE[want]["color"], zorder=8)
            return


def _component_names(spec, out_name, exprs):
    names = spec.system.state_names
    comp = []
    for k, e in enumerate(exprs):
        if isinstance(e, C.Var) and e.kind == "x":
            comp.append(names[e.index])
        else:
            comp.append(f"{out_name}[{k}]" if out_name else to_text(e, lambda v: names[v.index]))
    return comp


def plot_outcome(out: SynthOutcome | VerifyOutcome | MonitorOutcome | SimulationOutcome, path) -> Path:
    """The picture of a synth, verify, monitor or simulation outcome."""
    spec = out.spec
    if isinstance(out, SimulationOutcome):  # rollouts only: no formula was evaluated, so no roles
        sig = out.traces
        labels = {i: tid for i, tid in enumerate(sig.ids)} if len(sig.ids) <= 8 else {}
        return plot_traces(spec, list(sig.ids), sig.values, ["trace"] * len(sig.ids), path,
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
        return plot_traces(spec, list(sig.ids), sig.values, roles, path, title,
                           f"robustness {out.robustness:.4g}", labels)
    if out.traces is None:
        command = "synth" if isinstance(out, SynthOutcome) else "verify"
        raise PlotError(f"nothing to plot: the {command} outcome has no traces ({out.message})")
    roles = list(out.roles)
    if isinstance(out, SynthOutcome):
        verdict, rob = out.status, out.robustness
    else:
        verdict, rob = out.verdict, None
    how = out.certainty
    sub = (f"{verdict}" if how == verdict else f"{verdict} ({how})") + (f", robustness {rob:.4g}" if rob is not None
                                                                      else "")
    if TraceRole.CANDIDATE in roles:
        sub += "\nbest candidate reached; it does NOT satisfy the formula"
    labels = {}
    if isinstance(out, SynthOutcome) and out.how is How.NOT_PROVED:
        labels[0] = f"{out.names[0]} (plan, not proved)"
    return plot_traces(spec, list(out.names), out.traces, roles, path, Path(spec.path).name, sub, labels)
