"""What docs/case-studies.md says the shipped paper specs give, checked by running them.

The table's last column makes claims in a few set phrases: "`a` enters A4", "`b` ends in A5",
"never enters A3", "no vacuity warning", "the vacuity warning fires", "a plan, proved", "a
validated plan". Each phrase found in a row is checked against a fresh synth of that row's
spec (and the pictures of docs/make_pictures.py against the traces they were drawn from,
docs/img/pictures.json). When a change moves a plan to another region, or makes a warning
appear or go, this fails until the docs say what the code now does.
"""

from __future__ import annotations

import json
import re
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from hypercheck import api

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "case-studies.md"

pytestmark = pytest.mark.slow  # a synth of each paper spec: seconds each


def _rows() -> list[tuple[str, str]]:
    """(first cell, last cell) of each row of the case-studies table that names a spec."""
    out = []
    for line in DOC.read_text(encoding="utf-8").splitlines():
        m = re.match(r"\| `([a-z0-9_]+\.hstl)( --non-vacuous)?` \|.*\| ([^|]+) \|$", line)
        if m:
            out.append((m[1] + (m[2] or ""), m[3]))
    return out


@lru_cache(maxsize=None)
def _synth(row: str):
    name, _, flag = row.partition(" ")
    spec = api.load(ROOT / "specs" / "paper" / name)
    return spec, api.synth(spec, non_vacuous=True if flag == "--non-vacuous" else None)


def _inside(spec, region: str, states: np.ndarray) -> np.ndarray:
    """Per step, whether the position (px, py) is in the box ``region`` (closed)."""
    (r,) = [x for x in spec.regions if x.name == region]
    assert r.kind == "box", f"{region} is a {r.kind}: the check reads boxes"
    pos = states[:, :2]
    return np.all((pos >= np.array(r.lo)) & (pos <= np.array(r.hi)), axis=1)


def _trace(out, name: str) -> np.ndarray:
    return out.traces[list(out.names).index(name)]


CLAIMS = [
    (r"`(\w)` (?:enters|into) (A\d)", lambda spec, out, t, r: _inside(spec, r, _trace(out, t)).any()),
    (r"`(\w)` (?:ends in|to|branches off to) (A\d)", lambda spec, out, t, r: _inside(spec, r, _trace(out, t))[-1]),
    (r"the plan ends in (A\d)", lambda spec, out, r: _inside(spec, r, _trace(out, out.names[0]))[-1]),
    (r"never enters (A\d)", lambda spec, out, r: not _inside(spec, r, _trace(out, out.names[0])).any()),
    (r"no vacuity warning", lambda spec, out: not any("vacuous" in w for w in out.warnings)),
    (r"the vacuity warning fires", lambda spec, out: any("vacuous" in w for w in out.warnings)),
    (r"a plan, proved", lambda spec, out: str(out.status) == "plan" and str(out.certainty) == "proved"),
    (r"a validated plan", lambda spec, out: str(out.status) == "plan" and str(out.certainty) == "witness"),
]


def test_the_table_makes_claims_this_test_reads():
    rows = _rows()
    assert len(rows) >= 8, rows
    for row, text in rows:
        assert any(re.search(p, text) for p, _ in CLAIMS), f"{row}: no claim this test can check in {text!r}"


@pytest.mark.parametrize("row, text", _rows(), ids=[r for r, _ in _rows()])
def test_each_claim_of_the_table_holds(row, text):
    spec, out = _synth(row)
    assert out.traces is not None, (row, out.status)
    for pattern, check in CLAIMS:
        for m in re.finditer(pattern, text.replace("**", "")):
            assert check(spec, out, *m.groups()), (
                f"docs/case-studies.md says of {row}: '{m[0]}', but synth gives otherwise ({out.status}, "
                f"{out.certainty}, warnings {list(out.warnings)}): update the docs (and docs/img) with the change")


def test_the_pictures_show_todays_plans():
    """docs/make_pictures.py records the traces it draws; a fresh run of each spec draws the same ones."""
    import sys

    sys.path.insert(0, str(ROOT / "docs"))
    import make_pictures

    drawn = json.loads((ROOT / "docs" / "img" / "pictures.json").read_text())
    assert sorted(drawn) == sorted(make_pictures.picture_name(s) for s in make_pictures.SPECS)
    for entry in make_pictures.SPECS:
        name = make_pictures.picture_name(entry)
        now = make_pictures.traces_drawn(*make_pictures.run(entry))
        then = drawn[name]
        assert sorted(now) == sorted(then), name
        for t in now:
            a, b = np.array(now[t]), np.array(then[t])
            assert a.shape == b.shape and np.allclose(a, b, atol=0.05), (
                f"docs/img/{name}.png is stale: trace {t} is not what synth gives today;"
                " run python docs/make_pictures.py")
