"""Regenerate the pictures in docs/img/ (the case studies and the stlpy scenarios).

    python docs/make_pictures.py            # from the repository root; needs matplotlib

Each picture is drawn from a fresh synth run through the public API, so what is
shown is what `hypercheck synth SPEC --plot FILE` gives.
"""

from __future__ import annotations

import dataclasses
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
    ("specs/paper/anonymity3.hstl", {}, None),
    ("specs/paper/distinguishability.hstl", {}, None),
    ("specs/paper/distinguishability_reach.hstl", {}, None),
    ("specs/stlpy/reach_avoid.hstl", {}, None),
    ("specs/stlpy/either_or.hstl", {}, None),
    ("specs/stlpy/narrow_passage.hstl", {}, None),
]


def main() -> None:
    out_dir = ROOT / "docs" / "img"
    out_dir.mkdir(exist_ok=True)
    chosen = [s for s in SPECS if s[0] in sys.argv[1:]] if sys.argv[1:] else SPECS
    for rel, kw, name in chosen:
        spec = api.load(ROOT / rel)
        spec = dataclasses.replace(spec, path=rel)  # the picture's title names the spec, not this machine
        out = api.synth(spec, **kw)
        name = name or Path(rel).stem
        if out.traces is None:
            print(f"{rel}: {out.status}, no traces to draw")
            continue
        png = api.plot(out, out_dir / f"{name}.png")
        rob = "" if out.robustness is None else f", robustness {out.robustness:.4g}"
        print(f"{rel}: {out.status} ({out.how}){rob}, {out.seconds['total']:.1f} s -> {png.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
