"""Regenerate the pictures in docs/img/ (the case studies and the stlpy scenarios).

    python docs/make_pictures.py            # from the repository root; needs matplotlib

Each picture is drawn from a fresh synth run through the public API, so what is
shown is what `hypercheck synth SPEC --plot FILE` gives. The traces each picture
shows go to docs/img/pictures.json, and tests/test_case_claims.py (full lane)
re-runs the specs against it: a picture whose plan is no longer today's fails there.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from hypercheck import api  # noqa: E402

# spec, synth's keyword arguments, picture name (None: the spec's stem)
SPECS = [
    ("specs/paper/pre_opacity.hstl", {}, None),
    ("specs/paper/pre_opacity.hstl", {"non_vacuous": True}, "pre_opacity_nonvacuous"),
    ("specs/paper/pre_opacity_visit.hstl", {}, None),
    ("specs/examples/robust_pre_opacity.hstl", {}, None),
    ("specs/paper/anonymity3.hstl", {}, None),
    ("specs/paper/distinguishability.hstl", {}, None),
    ("specs/paper/distinguishability_reach.hstl", {}, None),
    ("specs/stlpy/reach_avoid.hstl", {}, None),
    ("specs/stlpy/either_or.hstl", {}, None),
    ("specs/stlpy/narrow_passage.hstl", {}, None),
]


def picture_name(entry) -> str:
    rel, _, name = entry
    return name or Path(rel).stem


def run(entry):
    """(spec, synth's outcome) of one picture's entry."""
    rel, kw, _ = entry
    spec = api.load(ROOT / rel)
    spec = dataclasses.replace(spec, path=rel)  # the picture's title names the spec, not this machine
    return spec, api.synth(spec, **kw)


def traces_drawn(spec, out) -> dict[str, list]:
    """The states of each trace a picture shows, rounded to 1e-4: what tells a stale picture."""
    if out.traces is None:
        return {}
    return {n: [[round(float(v), 4) for v in row] for row in out.traces[i]] for i, n in enumerate(out.names)}


def main() -> None:
    out_dir = ROOT / "docs" / "img"
    out_dir.mkdir(exist_ok=True)
    chosen = [s for s in SPECS if s[0] in sys.argv[1:]] if sys.argv[1:] else SPECS
    record = out_dir / "pictures.json"
    drawn = json.loads(record.read_text()) if record.exists() else {}
    for entry in chosen:
        rel = entry[0]
        spec, out = run(entry)
        name = picture_name(entry)
        if out.traces is None:
            print(f"{rel}: {out.status}, no traces to draw")
            continue
        png = api.plot(out, out_dir / f"{name}.png")
        drawn[name] = traces_drawn(spec, out)
        rob = "" if out.robustness is None else f", robustness {out.robustness:.4g}"
        print(f"{rel}: {out.status} ({out.how}){rob}, {out.seconds['total']:.1f} s -> {png.relative_to(ROOT)}")
    # One line per picture: a re-drawn picture is one changed line in a diff.
    record.write_text("{\n" + ",\n".join(f"{json.dumps(k)}: {json.dumps(drawn[k])}" for k in sorted(drawn)) + "\n}\n")


if __name__ == "__main__":
    main()
