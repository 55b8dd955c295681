"""Check the examples of docs/language.md: run from the repository root as

    python docs/examples/check_doc.py

* every ``docs/examples/*.hstl`` must pass ``hypercheck check``, and solve as
  ``SOLVES`` says (``synth`` for exists-prefixed formulas, ``verify`` for the
  others); a plan or counterexample it writes (``--out FILE.json``) must get
  the same verdict from ``monitor``. Every example is listed there or in
  ``EXPECTED_FAILURES``, each with its reason, so none is skipped silently;
* every fenced block of docs/language.md whose info string starts with ``hstl``:
  - ``hstl``: a complete spec, must pass;
  - ``hstl fragment``: appended to docs/examples/plane.hstl, must pass;
  - ``... error``: must fail with exit code 2; if the next fenced block is
    ``text``, it must equal the error output (the temporary path shown as
    ``plane.hstl`` for fragments, ``spec.hstl`` otherwise);
  - a block whose first line is ``# PATH (excerpt...)`` or ``# PATH`` with an
    existing PATH: its non-comment lines must occur in that file, in order;
* the monitor results quoted in Section 7.5 and 11.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "language.md"
EX = ROOT / "docs" / "examples"
HARNESS = EX / "plane.hstl"


# What solving each example gives: (command, exit code, why). None: the example has no formula.
# Exit codes: 0 plan / holds, 1 infeasible / violated, 3 unknown.
SOLVES = {
    "continuous.hstl": ("verify", 1, "violated: some torque sequence swings the pendulum out of |th| <= 0.5"
                                     " (the counterexample is re-checked by monitor)"),
    "definitions.hstl": ("synth", 0, "a plan"),
    "expressions.hstl": (None, None, "no formula: constant arithmetic only"),
    "inputs.hstl": (None, None, "no formula: the kinds of input only"),
    "objective.hstl": ("synth", 0, "a plan minimising every kind of term, robustness(formula) included"),
    "plane.hstl": (None, None, "no formula: the system the fragments of language.md are appended to"),
    "predicates.hstl": ("synth", 3, "unknown, legitimately: the body is contradictory (a.pos != b.pos and"
                                    " a.pos == b.pos), so no plan exists, but its predicates are nonlinear"
                                    " (a.px * a.py), and a linearisation that finds no plan proves nothing"),
    "regions.hstl": ("synth", 1, "infeasible, proved: a.px in STRIP and (a.py, a.px) in HOME ask for"
                                 " a.px in [4, 6] and in [0, 2] at the same step"),
    "structure.hstl": ("synth", 0, "a plan (the spec says expect sat)"),
    "until_mn.hstl": ("synth", 0, "a plan: x = 0, 1, 2 (the worked example of the until conventions)"),
    "until_seed.hstl": ("synth", 1, "infeasible, proved: the seed convention's until needs x <= 1.5 and x >= 1.5"
                                    " at one step, and x is a whole number"),
}
# Examples that do not solve yet, for a reason that is being worked on: (command, text the error must
# contain, why). When one solves, the check fails until it is moved to SOLVES.
EXPECTED_FAILURES: dict[str, tuple[str, str, str]] = {}


def hypercheck(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hypercheck", *args], capture_output=True, text=True, cwd=ROOT)


def blocks(text: str):
    """(info, body, next_info, next_body) for each fenced block."""
    found = [(m.group(1).strip(), m.group(2)) for m in re.finditer(r"^```([^\n]*)\n(.*?)^```", text, re.M | re.S)]
    for i, (info, body) in enumerate(found):
        nxt = found[i + 1] if i + 1 < len(found) else ("", "")
        yield info, body, nxt[0], nxt[1]


def code_lines(s: str) -> list[str]:
    out = []
    for line in s.splitlines():
        line = line.split("#", 1)[0].rstrip()
        if line.strip():
            out.append(line.strip())
    return out


def solve_example(f: Path) -> list[str]:
    """The failures of solving one example spec as SOLVES or EXPECTED_FAILURES says."""
    name, rel = f.name, f.relative_to(ROOT)
    if name in EXPECTED_FAILURES:
        command, error, why = EXPECTED_FAILURES[name]
        r = hypercheck(command, "-q", str(f))
        if r.returncode == 2 and error in r.stderr:
            return []
        return [f"{rel}: expected to fail ({why}), but {command} gave exit {r.returncode}: move it to SOLVES"
                f" with its result\n{r.stderr}"]
    if name not in SOLVES:
        return [f"{rel}: not in SOLVES of docs/examples/check_doc.py: add what solving it gives, and why"]
    command, code, why = SOLVES[name]
    summary = json.loads(hypercheck("check", "--json", str(f)).stdout)["summary"]
    if command is None:
        return [f"{rel}: has a formula now: solve it (SOLVES says: {why})"] if "formula" in summary else []
    exists_first = summary.get("formula", {}).get("prefix", "").startswith("exists")
    if command != ("synth" if exists_first else "verify"):
        return [f"{rel}: SOLVES says {command}, but the prefix is {summary.get('formula', {}).get('prefix')}"]
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "traces.json"
        r = hypercheck(command, "-q", str(f), "--out", str(out))
        if r.returncode != code:
            return [f"{rel}: {command} gave exit {r.returncode}, expected {code} ({why})\n{r.stderr}"]
        if code in (0, 1) and out.is_file():
            # The plan or counterexample gets the same verdict from the reference semantics.
            m = hypercheck("monitor", "-q", str(f), "--traces", str(out))
            if m.returncode != code:
                return [f"{rel}: monitor of the traces {command} wrote gave exit {m.returncode}, expected {code}"
                        f"\n{m.stderr}"]
    return []


def main() -> int:
    failures: list[str] = []
    for f in sorted(EX.glob("*.hstl")):
        r = hypercheck("check", "-q", str(f))
        if r.returncode != 0:
            failures.append(f"{f.relative_to(ROOT)}: exit {r.returncode}\n{r.stderr}")
        else:
            failures += solve_example(f)
    n = 0
    for info, body, next_info, next_body in blocks(DOC.read_text(encoding="utf-8")):
        words = info.split()
        if not words or words[0] != "hstl":
            continue
        n += 1
        first = body.splitlines()[0] if body.strip() else ""
        m = re.match(r"#\s*(\S+\.hstl)\b", first)
        if m and (ROOT / m.group(1)).is_file():
            # An excerpt: its code lines occur, in order, in that (checked) file.
            src = code_lines((ROOT / m.group(1)).read_text(encoding="utf-8"))
            pos = 0
            for line in code_lines(body):
                try:
                    pos = src.index(line, pos) + 1
                except ValueError:
                    failures.append(f"block {n}: line not found in {m.group(1)} (in order): {line}")
                    break
            continue
        fragment = "fragment" in words
        text = (HARNESS.read_text(encoding="utf-8") + body) if fragment else body
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / ("plane.hstl" if fragment else "spec.hstl")
            path.write_text(text, encoding="utf-8")
            r = hypercheck("check", "-q", str(path))
            err = r.stderr.replace(str(path), path.name)
        want = 2 if "error" in words else 0
        if r.returncode != want:
            failures.append(f"block {n} ({info}): exit {r.returncode}, expected {want}\n{err}\n{body}")
        elif want == 2 and next_info == "text" and next_body.strip() != err.strip():
            failures.append(f"block {n}: error output differs from the doc:\n{err}")
    # Monitor results quoted in the doc: (spec, traces, exit code, robustness).
    for spec, traces, code, rob in (
        ("until_seed.hstl", "until_trace.csv", 1, -0.5),
        ("until_mn.hstl", "until_trace.csv", 0, 0.5),
    ):
        r = hypercheck("monitor", "--json", str(EX / spec), "--traces", str(EX / traces))
        got = re.search(r'"robustness": (-?[0-9.e+-]+)', r.stdout)
        if r.returncode != code or not got or abs(float(got.group(1)) - rob) > 1e-9:
            failures.append(f"monitor {spec}: exit {r.returncode}, output {r.stdout}{r.stderr}")
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "pend.csv"
        r = hypercheck("simulate", "-q", str(EX / "continuous.hstl"), "--inputs", str(EX / "pendulum_inputs.csv"),
                       "--x0", str(EX / "pendulum_x0.csv"), "-o", str(out))
        m = hypercheck("monitor", "-q", str(EX / "continuous.hstl"), "--traces", str(out)) if r.returncode == 0 else r
        if r.returncode != 0 or m.returncode != 0:
            failures.append(f"simulate/monitor pendulum: exit {r.returncode}/{m.returncode}\n{r.stderr}{m.stderr}")
    for f in failures:
        print(f, file=sys.stderr)
    print(f"{n} blocks, {len(list(EX.glob('*.hstl')))} example specs: "
          + ("ok" if not failures else f"{len(failures)} failure(s)"))
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
