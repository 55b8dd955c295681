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

SPECS = [
    "specs/paper/pre_opacity.hstl",
    "specs/paper/pre_opacity_visit.hstl",
    "specs/paper/anonymity3.hstl",
    "specs/paper/distinguishability.hstl",
    "specs/paper/distinguishability_reach.hstl",
    "specs/stlpy/reach_avoid.hstl",
    "specs/stlpy/either_or.hstl",
    "specs/stlpy/narrow_passage.hstl",
]


def main() -> None:
    out_dir = ROOT / "docs" / "img"
    out_dir.mkdir(exist_ok=True)
    for rel in sys.argv[1:] or SPECS:
        spec = api.load(ROOT / rel)
        spec = dataclasses.replace(spec, path=rel)  # the picture's title names the spec, not this machine
        out = api.synth(spec)
        name = Path(rel).stem
        if out.traces is None:
            print(f"{rel}: {out.status}, no traces to draw")
            continue
        png = api.plot(out, out_dir / f"{name}.png")
        rob = "" if out.robustness is None else f", robustness {out.robustness:.4g}"
        print(f"{rel}: {out.status} ({out.how}){rob}, {out.seconds['total']:.1f} s -> {png.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
