"""The bad-input corpus (tests/bad/*.hstl) run through the real command line.

Every corpus file is a small spec with one (or a few) deliberate mistakes.  Its
first comment lines say what the checker must report::

    # xfail: <reason>                 (optional, first line: a known bug; strict xfail)
    # expect: 14:22: unknown region   (line:col and a substring of the message)
    # expect: -: the spec has no system   (an error without a position)
    # expect-hint: did you mean       (optional: a substring of the hint of the
                                       error on the preceding '# expect:' line)

One ``# expect:`` line per error, in the order the errors are printed (source
order; errors without a position first).  The run must exit with 2, print
nothing on stdout, print exactly the expected errors on stderr (each with the
quoted source line and a caret under the reported column), a trailing
"N errors" line when there are several, and never a traceback.

The bulk runs in-process through ``hypercheck.cli.main`` (fast); a handful of
files also go through ``python -m hypercheck`` in a subprocess to prove the
real entry point behaves the same.  Data-file errors (``monitor --traces``,
``simulate --inputs``) use the fixtures under ``tests/bad/data/``.
"""

from __future__ import annotations

import io
import json
import re
import subprocess
import sys
import unicodedata
import warnings
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from hypercheck import cli
from hypercheck.errors import ECHO_COLUMNS

HERE = Path(__file__).resolve().parent
BAD = HERE / "bad"
DATA = BAD / "data"
CORPUS = sorted(BAD.glob("*.hstl"))
GOOD_WALKER = DATA / "good_walker.hstl"  # depth-6 formula over one state x; inputs: step in {-1, 0, 1}
GOOD_TRACES = DATA / "good_traces.csv"
GOOD_INPUTS = DATA / "good_inputs.csv"
GOOD_CART = DATA / "good_cart.hstl"  # real-valued input a in [-1, 1]

EXPECT_RE = re.compile(r"^#\s*expect:\s*(?:(?P<line>\d+):(?P<col>\d+)|(?P<none>-))\s*:\s*(?P<msg>.+?)\s*$")
HINT_RE = re.compile(r"^#\s*expect-hint:\s*(?P<hint>.+?)\s*$")
XFAIL_RE = re.compile(r"^#\s*xfail:\s*(?P<reason>.+?)\s*$")


@dataclass
class Expect:
    line: int | None
    col: int | None
    message: str
    hints: list[str] = field(default_factory=list)


@dataclass
class Case:
    path: Path
    expects: list[Expect]
    xfail: str | None
    text: str


def parse_case(path: Path) -> Case:
    text = path.read_text(encoding="utf-8")
    expects: list[Expect] = []
    xfail = None
    for i, raw in enumerate(text.split("\n")):
        if not raw.startswith("#"):
            break  # the header is the leading block of comment lines
        if m := XFAIL_RE.match(raw):
            assert i == 0, f"{path.name}: '# xfail:' must be the first line"
            xfail = m["reason"]
        elif m := EXPECT_RE.match(raw):
            if m["none"]:
                expects.append(Expect(None, None, m["msg"]))
            else:
                expects.append(Expect(int(m["line"]), int(m["col"]), m["msg"]))
        elif m := HINT_RE.match(raw):
            assert expects, f"{path.name}: '# expect-hint:' before any '# expect:'"
            expects[-1].hints.append(m["hint"])
        elif re.match(r"#\s*(expect|xfail)[\w-]*\s*:", raw):
            raise AssertionError(f"{path.name}: malformed header line {raw!r}")
    return Case(path, expects, xfail, text)


HEAVY = {"deep_nesting_always"}  # about 0.6 CPU s each: the full lane only (tests/lanes.py)


def _corpus_params():
    params = []
    for p in CORPUS:
        case = parse_case(p)
        marks = [pytest.mark.xfail(strict=True, reason=case.xfail)] if case.xfail else []
        if p.stem in HEAVY:
            marks.append(pytest.mark.slow)
        params.append(pytest.param(case, id=p.stem, marks=marks))
    return params


def run_inprocess(capsys, argv: list[str]) -> tuple[int, str, str]:
    capsys.readouterr()  # drop anything printed before
    try:
        rc = cli.main(argv)
    except SystemExit as e:  # argparse usage errors exit through SystemExit
        rc = e.code
    out, err = capsys.readouterr()
    return rc, out, err


def run_subprocess(argv: list[str]) -> tuple[int, str, str]:
    proc = subprocess.run([sys.executable, "-m", "hypercheck", *argv], capture_output=True, text=True,
                          timeout=60, cwd=HERE.parent)
    return proc.returncode, proc.stdout, proc.stderr


def _error_line_re(path: str) -> re.Pattern:
    return re.compile(rf"^{re.escape(path)}(?::(?P<line>\d+):(?P<col>\d+))?: error: (?P<msg>.*)$")


def assert_reports(case: Case, rc: int, out: str, err: str, path: str | None = None) -> None:
    """The run reported exactly ``case.expects``, rendered compiler-style, with exit code 2."""
    path = path or str(case.path)
    assert "Traceback" not in out + err, err
    assert "internal error" not in err, err
    assert rc == 2, f"exit code {rc}, stderr:\n{err}"
    assert out == "", f"stdout should be empty, got:\n{out}"
    lines = err.rstrip("\n").split("\n")
    head = _error_line_re(path)
    starts = [i for i, ln in enumerate(lines) if head.match(ln)]
    assert len(starts) == len(case.expects), (
        f"expected {len(case.expects)} error(s), got {len(starts)}:\n{err}")
    source_lines = case.text.split("\n")
    for k, (exp, i) in enumerate(zip(case.expects, starts)):
        m = head.match(lines[i])
        end = starts[k + 1] if k + 1 < len(starts) else len(lines)
        block = lines[i:end]
        if exp.line is None:
            assert m["line"] is None, f"error {k + 1} should have no position:\n{err}"
        else:
            assert (int(m["line"]), int(m["col"])) == (exp.line, exp.col), (
                f"error {k + 1} at {m['line']}:{m['col']}, expected {exp.line}:{exp.col}:\n{err}")
            # The quoted source line is the file's own line; the caret sits under the column.
            assert len(block) >= 3, f"error {k + 1} has no source line and caret:\n{err}"
            quoted = source_lines[exp.line - 1].expandtabs(1)
            caret = block[2]
            assert re.fullmatch(r" *\^~*", caret), f"not a caret line: {caret!r}"
            if len(quoted) <= ECHO_COLUMNS:
                assert block[1] == "  " + quoted, f"quoted line {block[1]!r}, file line {quoted!r}"
                assert caret.index("^") == exp.col - 1 + 2, f"caret at {caret.index('^') - 1}, column {exp.col}"
            else:  # a long line is echoed as a window around the column, each cut end marked "..."
                shown = block[1][2:]
                head = "..." if shown.startswith("...") else ""
                kept = shown[len(head):].removesuffix("...")
                start = (exp.col - 1) - (caret.index("^") - 2 - len(head))
                assert len(kept) <= ECHO_COLUMNS and quoted[start:start + len(kept)] == kept, (
                    f"the window {shown!r} with the caret at {caret.index('^') - 1} is not the file's line"
                    f" around column {exp.col}")
                assert (start > 0) == bool(head) and (start + len(kept) < len(quoted)) == shown.endswith("...")
        assert exp.message in m["msg"], f"error {k + 1}: {exp.message!r} not in {m['msg']!r}"
        hints = [ln[len("  hint: "):] for ln in block if ln.startswith("  hint: ")]
        for h in exp.hints:
            assert any(h in x for x in hints), f"error {k + 1}: hint {h!r} not in {hints!r}"
    if len(case.expects) > 1:
        assert lines[-1] == f"{len(case.expects)} errors", f"no '{len(case.expects)} errors' line:\n{err}"
    else:
        assert not re.search(r"^\d+ errors$", err, re.M), err


# ---------------------------------------------------------------------------- the corpus itself


def test_corpus_is_non_trivial():
    assert len(CORPUS) >= 40, f"only {len(CORPUS)} corpus files"
    for p in CORPUS:
        case = parse_case(p)
        assert case.expects, f"{p.name} has no '# expect:' line"
        for e in case.expects:
            if e.line is not None:
                assert 1 <= e.line <= len(case.text.split("\n")), f"{p.name}: line {e.line} is past the end"


@pytest.mark.parametrize("case", _corpus_params())
def test_check_reports_expected_errors(case, capsys):
    rc, out, err = run_inprocess(capsys, ["check", str(case.path)])
    assert_reports(case, rc, out, err)


@pytest.mark.parametrize("case", [c for c in _corpus_params() if not any(m.name == "xfail" for m in c.marks)])
def test_monitor_rejects_bad_spec_the_same_way(case, capsys):
    rc, out, err = run_inprocess(capsys, ["monitor", str(case.path), "--traces", str(GOOD_TRACES)])
    assert_reports(case, rc, out, err)


# A few files through the real entry point: a syntax error, a semantic error with
# a hint, several errors, an error without a position, one on a tab-indented line.
SUBPROCESS_SAMPLE = ["syntax_unexpected_eof", "unknown_region", "three_errors", "missing_system", "syntax_after_tab",
                     "deep_nesting_implies", "deep_nesting_definitions"]


@pytest.mark.parametrize("name", SUBPROCESS_SAMPLE)
def test_real_entry_point(name):
    case = parse_case(BAD / f"{name}.hstl")
    assert not case.xfail
    rel = f"tests/bad/{name}.hstl"  # relative path: the message repeats it as given
    rc, out, err = run_subprocess(["check", rel])
    assert_reports(case, rc, out, err, path=rel)


def test_real_entry_point_monitor_bad_spec():
    case = parse_case(BAD / "interval_reversed.hstl")
    rc, out, err = run_subprocess(["monitor", str(case.path), "--traces", str(GOOD_TRACES)])
    assert_reports(case, rc, out, err)


def test_missing_spec_file(capsys, tmp_path):
    missing = tmp_path / "nope.hstl"
    rc, out, err = run_inprocess(capsys, ["check", str(missing)])
    assert rc == 2 and out == ""
    assert err.startswith(f"{missing}: error: cannot read spec file"), err
    assert "Traceback" not in err


# ---------------------------------------------------------------------------- data files


def test_good_fixtures_are_good(capsys):
    """The fixtures the bad data files are paired with work, so failures below are the data's."""
    rc, out, err = run_inprocess(capsys, ["check", str(GOOD_WALKER)])
    assert rc == 0, err
    rc, out, err = run_inprocess(capsys, ["check", str(GOOD_CART)])
    assert rc == 0, err
    rc, out, err = run_inprocess(capsys, ["monitor", str(GOOD_WALKER), "--traces", str(GOOD_TRACES)])
    assert rc in (0, 1) and err == "", err
    rc, out, err = run_inprocess(capsys, ["simulate", str(GOOD_WALKER), "--inputs", str(GOOD_INPUTS)])
    assert rc == 0 and err == "", err


@dataclass(frozen=True)
class BadData:
    file: str
    message: str
    line: int | None  # the CSV line the message must point at
    xfail: str | None = None


BAD_TRACES = [
    BadData("traces_missing_column.csv", "missing column(s) x", 1),
    BadData("traces_not_a_number.csv", "value 'abc' of column 'x' is not a number", 5),
    BadData("traces_time_not_integer.csv", "time step '1.5' is not a whole number", 3),
    BadData("traces_short_row.csv", "row has 2 fields but the header has 3", 4),
    BadData("traces_duplicate_step.csv", "trace up has time step 2 twice", 5),
    BadData("traces_gap_in_t.csv", "trace up is missing time step 3", 5),
    BadData("traces_different_lengths.csv", "traces have different lengths", 14),
    BadData("traces_too_few_samples.csv", "the traces have 4 samples but the formula looks 6 steps ahead", None),
    BadData("traces_not_finite.csv", "not finite", 4),
    BadData("traces_column_twice.csv", "column(s) x appear more than once in the header", 1),
    # .npz files (issue 15): each of these was an internal error, a warning, or a misleading message
    BadData("traces_empty.npz", "array 'traces' has shape (0, 7, 1): the file holds no traces", None),
    BadData("traces_complex.npz", "array 'traces' holds complex numbers (complex128); signals are real", None),
    BadData("traces_strings.npz", "array 'traces' holds <U1 values, not numbers", None),
    BadData("traces_not_a_zip.npz", "cannot read traces file: it is not an .npz (zip) archive", None),
    BadData("traces_header_claims_too_much.npz", "array 'traces' declares shape (1000000000, 7, 1) of float64"
            " (56,000,000,000 bytes), but its member has 184 bytes: the file is damaged", None),
]


def _data_id(d: BadData) -> str:
    return d.file.removesuffix(".csv").replace(".npz", "_npz")


@pytest.mark.parametrize("bad", BAD_TRACES, ids=_data_id)
def test_monitor_bad_traces_exit_2(bad, capsys):
    """Every bad traces file is bad input: exit 2, a message, nothing on stdout, no traceback."""
    rc, out, err = run_inprocess(capsys, ["monitor", str(GOOD_WALKER), "--traces", str(DATA / bad.file)])
    assert rc == 2, err
    assert out == ""
    assert "Traceback" not in err and "internal error" not in err
    assert ": error: " in err and bad.message in err, err


@pytest.mark.parametrize(
    "bad", [pytest.param(b, marks=[pytest.mark.xfail(strict=True, reason=b.xfail)] if b.xfail else [])
            for b in BAD_TRACES], ids=_data_id)
def test_monitor_bad_traces_names_file_and_line(bad, capsys):
    """The message is located in the CSV: ``path:line:1: error: ...`` and the quoted row."""
    path = DATA / bad.file
    rc, out, err = run_inprocess(capsys, ["monitor", str(GOOD_WALKER), "--traces", str(path)])
    first = err.split("\n")[0]
    if bad.line is None:
        assert first.startswith(f"{path}: error: ") or first.startswith(f"{path}:"), err
    else:
        assert first.startswith(f"{path}:{bad.line}:1: error: "), err
        row = path.read_text(encoding="utf-8").split("\n")[bad.line - 1]
        assert err.split("\n")[1] == "  " + row, err
    assert bad.message in first, err


@pytest.mark.parametrize("bad,line,col,row", [
    ("traces_latin1.csv", 4, 4, "caf\ufffd,0,0"),  # 'café' in Latin-1
    ("traces_binary.csv", 2, 1, "\ufffdPNG"),  # the start of a PNG
])
def test_monitor_traces_not_utf8_is_located(bad, line, col, row, capsys):
    """A file of another encoding is bad input at the first byte that is not UTF-8, with the row shown."""
    path = DATA / bad
    rc, out, err = run_inprocess(capsys, ["monitor", str(GOOD_WALKER), "--traces", str(path)])
    assert rc == 2 and out == "", err
    lines = err.split("\n")
    assert lines[0].startswith(f"{path}:{line}:{col}: error: cannot read traces file: it is not UTF-8 text"), err
    assert lines[1] == "  " + row and lines[2] == "  " + " " * (col - 1) + "^", err
    assert "hint: save it as UTF-8" in err


def test_simulate_inputs_not_utf8_is_bad_input(capsys):
    rc, out, err = run_inprocess(capsys, ["simulate", str(GOOD_WALKER), "--inputs", str(DATA / "traces_binary.csv")])
    assert rc == 2 and out == "", err
    assert "cannot read inputs file: it is not UTF-8 text (byte 0x89: invalid start byte)" in err, err


def test_traces_csv_with_byte_order_mark_is_accepted(capsys, tmp_path):
    """A spreadsheet's "CSV UTF-8" starts with a BOM: the header's first column is still 'trace'."""
    path = tmp_path / "bom.csv"
    path.write_bytes(b"\xef\xbb\xbf" + GOOD_TRACES.read_bytes())
    with_bom = run_inprocess(capsys, ["monitor", str(GOOD_WALKER), "--traces", str(path), "--json"])
    plain = run_inprocess(capsys, ["monitor", str(GOOD_WALKER), "--traces", str(GOOD_TRACES), "--json"])
    assert with_bom[0] == plain[0] == 0 and with_bom[2] == "", with_bom[2]
    got, want = json.loads(with_bom[1]), json.loads(plain[1])
    for k in ("verdict", "robustness", "trace_count", "samples", "choices"):
        assert got[k] == want[k], k


def test_npz_of_integers_reads_as_numbers(tmp_path):
    """Only complex and non-numeric arrays are refused: integer states are numbers."""
    import numpy as np

    from hypercheck.traceio import read_signals

    path = tmp_path / "ints.npz"
    np.savez(path, traces=np.array([[[0], [1], [2]]], dtype=np.int16), ids=np.array(["up"]))
    sig = read_signals(path, ("x",), "traces")
    assert sig.ids == ("up",) and sig.values.dtype == float and sig.values[0, :, 0].tolist() == [0.0, 1.0, 2.0]


def test_error_in_a_long_row_quotes_its_start(capsys, tmp_path):
    """A bad row of 100,000 characters is quoted cut, not echoed whole."""
    path = tmp_path / "wide.csv"
    path.write_text("trace,t,x\nup,0,0\nup,1," + "9" * 50_000 + "z" * 50_000 + "\n", encoding="utf-8")
    rc, out, err = run_inprocess(capsys, ["monitor", str(GOOD_WALKER), "--traces", str(path)])
    assert rc == 2 and out == "", err[:300]
    first, quote, caret, *_ = err.split("\n")
    assert first.startswith(f"{path}:3:1: error: value '999") and caret == "  ^", err[:300]
    assert "... (100,000 characters) of column 'x' is not a number" in first and len(first) < 300, first[:300]
    assert quote.startswith("  up,1,999") and quote.endswith(" ...") and len(quote) < 300, quote[:300]


def test_traces_over_a_lowered_size_limit_are_refused(capsys, monkeypatch):
    """The data limit is read where it is used: with a limit below the fixture's size, the fixture is refused."""
    from hypercheck import traceio

    size = GOOD_TRACES.stat().st_size
    monkeypatch.setattr(traceio, "MAX_CSV_BYTES", size - 1)
    rc, out, err = run_inprocess(capsys, ["monitor", str(GOOD_WALKER), "--traces", str(GOOD_TRACES)])
    assert rc == 2 and out == "", err
    assert err.startswith(f"{GOOD_TRACES}: error: cannot read traces file: it has {size:,} bytes, more than the"
                          " limit of"), err


@pytest.mark.slow
def test_large_csv_is_read_in_bounded_memory(tmp_path):
    """A CSV is read row by row into arrays: the peak is a few times the file, not tens of times.

    (Reading into lists of rows took about 50 bytes per byte of file, so 10^7 rows, 120 MB,
    ran out of memory under a 4 GB cap.)  The values read are checked against the rows written.
    """
    import tracemalloc

    import numpy as np

    from hypercheck.traceio import read_signals

    path = tmp_path / "long.csv"
    n, traces = 50_000, 4
    with open(path, "w", encoding="utf-8") as f:
        f.write("trace,t,x,y\n")
        f.writelines(f"tr{i % traces},{i // traces},{i * 0.5},{-i}\n" for i in range(n * traces))
    size = path.stat().st_size
    tracemalloc.start()
    try:
        sig = read_signals(path, ("y", "x"), "traces")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 12 * size, (peak, size)
    assert sig.ids == tuple(f"tr{k}" for k in range(traces)) and sig.values.shape == (traces, n, 2)
    i = np.arange(n)[None, :] * traces + np.arange(traces)[:, None]  # the row number of (trace, t)
    assert np.array_equal(sig.values[:, :, 0], -i) and np.array_equal(sig.values[:, :, 1], i * 0.5)


def test_monitor_traces_files_of_different_lengths_exit_2(capsys):
    rc, out, err = run_inprocess(capsys, ["monitor", str(GOOD_WALKER), "--traces", str(GOOD_TRACES),
                                          str(DATA / "traces_short.csv")])
    assert rc == 2 and out == "", err
    assert "different lengths" in err and "Traceback" not in err


def test_monitor_traces_files_of_different_lengths_names_files(capsys):
    short = DATA / "traces_short.csv"
    rc, out, err = run_inprocess(capsys, ["monitor", str(GOOD_WALKER), "--traces", str(GOOD_TRACES), str(short)])
    assert str(short) in err, err


def test_monitor_missing_traces_file(capsys, tmp_path):
    missing = tmp_path / "nope.csv"
    rc, out, err = run_inprocess(capsys, ["monitor", str(GOOD_WALKER), "--traces", str(missing)])
    assert rc == 2 and out == "", err
    assert err.startswith(f"{missing}: error: cannot read traces file"), err


@pytest.mark.parametrize("bad", ["traces_not_a_number.csv", "traces_gap_in_t.csv", "traces_too_few_samples.csv"])
def test_real_entry_point_monitor_bad_traces(bad):
    rc, out, err = run_subprocess(["monitor", str(GOOD_WALKER), "--traces", str(DATA / bad)])
    assert rc == 2 and out == "", err
    assert "Traceback" not in out + err and ": error: " in err, err


SIMULATE_BAD = [
    (GOOD_CART, "inputs_out_of_bounds.csv", "input 'a'", "outside [-1, 1]"),
    (GOOD_WALKER, "inputs_out_of_bounds_set.csv", "input 'step'", "outside [-1, 1]"),
    (GOOD_WALKER, "inputs_not_in_set.csv", "input 'step'", "not in {-1, 0, 1}: 0.5"),
    (GOOD_WALKER, "inputs_missing_column.csv", "missing column(s) step", ""),
]


@pytest.mark.parametrize("spec,inputs,what,detail", SIMULATE_BAD, ids=[s[1].removesuffix(".csv") for s in SIMULATE_BAD])
def test_simulate_bad_inputs_exit_2(spec, inputs, what, detail, capsys):
    rc, out, err = run_inprocess(capsys, ["simulate", str(spec), "--inputs", str(DATA / inputs)])
    assert rc == 2, err
    assert out == "", out
    assert "Traceback" not in err and ": error: " in err, err
    assert what in err and detail in err, err


def test_real_entry_point_simulate_bad_inputs():
    rc, out, err = run_subprocess(["simulate", str(GOOD_WALKER), "--inputs", str(DATA / "inputs_not_in_set.csv")])
    assert rc == 2 and out == "", err
    assert "Traceback" not in out + err and "input 'step'" in err, err


def test_simulate_bad_inputs_names_file_and_trace(capsys):
    path = DATA / "inputs_not_in_set.csv"
    rc, out, err = run_inprocess(capsys, ["simulate", str(GOOD_WALKER), "--inputs", str(path)])
    assert rc == 2
    assert err.startswith(f"{path}:"), err
    assert "trace up" in err, err


# ---------------------------------------------------------------------------- command-line usage


@pytest.mark.parametrize("argv", [["check"], ["monitor", str(GOOD_WALKER)], ["simulate", str(GOOD_WALKER)],
                                  ["frobnicate", str(GOOD_WALKER)]], ids=["no-spec", "no-traces", "no-inputs",
                                                                          "unknown-command"])
def test_usage_errors_exit_2(argv, capsys):
    rc, out, err = run_inprocess(capsys, argv)
    assert rc == 2, err
    assert "hypercheck: error:" in err and "Traceback" not in err


def test_spec_with_byte_order_mark_is_accepted(capsys, tmp_path):
    spec = tmp_path / "bom.hstl"
    spec.write_bytes(b"\xef\xbb\xbf" + GOOD_WALKER.read_bytes())
    rc, out, err = run_inprocess(capsys, ["check", str(spec)])
    assert rc == 0, err


# ---------------------------------------------------------------------------- hostile files (issue 13)

# Paths that are not regular files, or are over the size limit, are refused unread:
# each of these once hung (a FIFO with no writer, /dev/zero) or ran out of memory.
DEVICES = [p for p in ("/dev/zero", "/dev/urandom") if Path(p).exists()]


def _fifo(tmp_path: Path, name: str) -> Path:
    if not hasattr(__import__("os"), "mkfifo"):
        pytest.skip("no FIFOs on this platform")
    p = tmp_path / name
    __import__("os").mkfifo(p)
    return p


def _sparse(tmp_path: Path, name: str, size: int) -> Path:
    p = tmp_path / name
    with open(p, "wb") as f:
        f.truncate(size)  # sparse: no disk or time spent on the bytes
    return p


@pytest.mark.parametrize("device", DEVICES)
def test_spec_device_is_refused(device, capsys):
    rc, out, err = run_inprocess(capsys, ["check", device])
    assert rc == 2 and out == "", err
    assert err.startswith(f"{device}: error: cannot read spec file: not a regular file"), err


def test_spec_fifo_is_refused(capsys, tmp_path):
    fifo = _fifo(tmp_path, "spec.hstl")
    rc, out, err = run_inprocess(capsys, ["check", str(fifo)])
    assert rc == 2 and out == "", err
    assert err.startswith(f"{fifo}: error: cannot read spec file: not a regular file"), err


def test_spec_over_the_size_limit_is_refused(capsys, tmp_path):
    from hypercheck.lang.limits import MAX_SPEC_BYTES

    big = _sparse(tmp_path, "big.hstl", MAX_SPEC_BYTES + 1)
    rc, out, err = run_inprocess(capsys, ["check", str(big)])
    assert rc == 2 and out == "", err
    assert err.startswith(f"{big}: error: cannot read spec file: it has {MAX_SPEC_BYTES + 1:,} bytes,"
                          " more than the limit of 1 MiB"), err


def test_spec_at_the_size_limit_is_read(capsys, tmp_path):
    """The limit is on the size, not below it: a spec padded with a comment to exactly the limit loads."""
    from hypercheck.lang.limits import MAX_SPEC_BYTES

    text = GOOD_WALKER.read_text(encoding="utf-8")
    spec = tmp_path / "padded.hstl"
    spec.write_text(text + "#" * (MAX_SPEC_BYTES - len(text.encode("utf-8"))), encoding="utf-8")
    assert spec.stat().st_size == MAX_SPEC_BYTES
    rc, out, err = run_inprocess(capsys, ["check", str(spec)])
    assert rc == 0, err


@pytest.mark.parametrize("device", DEVICES)
def test_traces_device_is_refused(device, capsys):
    rc, out, err = run_inprocess(capsys, ["monitor", str(GOOD_WALKER), "--traces", device])
    assert rc == 2 and out == "", err
    assert err.startswith(f"{device}: error: cannot read traces file: not a regular file"), err


def test_traces_fifo_is_refused(capsys, tmp_path):
    fifo = _fifo(tmp_path, "traces.csv")
    rc, out, err = run_inprocess(capsys, ["monitor", str(GOOD_WALKER), "--traces", str(fifo)])
    assert rc == 2 and out == "", err
    assert err.startswith(f"{fifo}: error: cannot read traces file: not a regular file"), err


def test_inputs_over_the_size_limit_is_refused(capsys, tmp_path):
    from hypercheck.traceio import MAX_CSV_BYTES

    big = _sparse(tmp_path, "inputs.csv", MAX_CSV_BYTES + 1)
    rc, out, err = run_inprocess(capsys, ["simulate", str(GOOD_WALKER), "--inputs", str(big)])
    assert rc == 2 and out == "", err
    assert err.startswith(f"{big}: error: cannot read inputs file: it has {MAX_CSV_BYTES + 1:,} bytes"), err


def test_npz_that_decompresses_past_the_limit_is_refused(capsys, tmp_path):
    """An .npz is a zip: a few kilobytes can unpack to more than the limit, so the members are measured."""
    import numpy as np

    from hypercheck.traceio import MAX_DATA_BYTES

    n = MAX_DATA_BYTES // 8 + 8  # float64 zeros: compresses to almost nothing
    path = tmp_path / "bomb.npz"
    np.savez_compressed(path, traces=np.zeros((1, n, 1)))
    assert path.stat().st_size < MAX_DATA_BYTES // 100
    rc, out, err = run_inprocess(capsys, ["monitor", str(GOOD_WALKER), "--traces", str(path)])
    assert rc == 2 and out == "", err
    assert "cannot read traces file: its arrays have" in err and "more than the limit of 128 MiB" in err, err


def test_traces_csv_field_over_csv_limit_is_bad_input(capsys, tmp_path):
    path = tmp_path / "one_field.csv"
    path.write_text("#" * 200_000 + "\n", encoding="utf-8")
    rc, out, err = run_inprocess(capsys, ["monitor", str(GOOD_WALKER), "--traces", str(path)])
    assert rc == 2 and out == "", err
    assert err.startswith(f"{path}:1:1: error: the traces file is not valid CSV: field larger than field limit"), err


def test_spec_with_crlf_line_ends_reads_as_before(capsys, tmp_path):
    """Specs are read as bytes now (to bound them); Windows line ends still read as text mode read them."""
    spec = tmp_path / "crlf.hstl"
    spec.write_bytes(GOOD_WALKER.read_bytes().replace(b"\n", b"\r\n"))
    rc, out, err = run_inprocess(capsys, ["check", str(spec)])
    assert rc == 0, err
    bad = tmp_path / "crlf_bad.hstl"
    bad.write_bytes(b"system s\r\n  state x in [0, 1]\r\n  next x = x\r\n  init x = 0\r\nend\r\nhorizon 0\r\n")
    rc, out, err = run_inprocess(capsys, ["check", str(bad)])
    assert rc == 2 and err.startswith(f"{bad}:6:9: error: "), err
    assert "\r" not in err


@pytest.mark.parametrize("args,message", [
    (["verify", str(GOOD_WALKER), "--node-limit", "2147483648"], "from 1 to 2,147,483,647"),
    (["falsify", str(GOOD_WALKER), "--seed", "4294967296"], "from 0 to 4,294,967,295"),
])
def test_limits_past_what_the_solvers_take_are_usage_errors(args, message, capsys):
    """A seed numpy refuses, or a node limit HiGHS refuses, was an internal error or 'unknown' mid-run."""
    rc, out, err = run_inprocess(capsys, args)
    assert rc == 2 and out == "" and message in err, err
    assert "Traceback" not in err and "internal error" not in err


def _document(label: str, first: str) -> str:
    """A result document of the walker's states, one trace, its first value written as ``first``."""
    rows = ",".join(f"[{v}]" for v in [first, 1, 2, 3, 4, 5, 6])
    return ('{"schema": "hypercheck-result/1", "states": ["x"], "traces": {' + json.dumps(label)
            + ': {"states": [' + rows + ']}}}')


@pytest.mark.parametrize("name,content,message", [
    ("huge.json", _document("a", "1" * 400), "value inf of column 'x' (trace a, t=0) is not finite"),
    ("huger.json", _document("a", "1" * 5000), "value inf of column 'x' (trace a, t=0) is not finite"),
    ("surrogate.json", _document("\ud800", "0"), "is not valid Unicode text (it holds a lone surrogate)"),
    ("escape.json", _document("a\x1b[31mb", "0"), "holds a control character"),
    ("deep.json", "[" * 100_000 + "]" * 100_000, "nests arrays or objects too deeply"),
    ("escape.csv", 'trace,t,x\n"a\x1b[31mb",0,0\n', "holds a control character"),
    ("newline.csv", 'trace,t,x\n"a\nb",0,0\n', "holds a control character"),
])
def test_trace_files_that_were_internal_errors_are_bad_input(name, content, message, capsys, tmp_path):
    """Each was an internal error (an integer too large for a float, a label the terminal cannot print), a
    message that blamed the spec (deep nesting), or a label echoed raw to the terminal."""
    path = tmp_path / name
    path.write_text(content, encoding="utf-8", errors="surrogatepass")
    rc, out, err = run_inprocess(capsys, ["monitor", str(GOOD_WALKER), "--traces", str(path)])
    assert rc == 2 and out == "", err
    assert err.startswith(f"{path}") and message in err.split("\n")[0], err
    assert "Traceback" not in err and "internal error" not in err
    assert not any(ord(ch) < 32 and ch != "\n" for ch in err), repr(err)  # nothing raw reaches the terminal


def test_a_spec_that_is_not_utf8_is_located_at_its_first_bad_byte(capsys, tmp_path):
    """It said only "'utf-8' codec can't decode byte 0xe9 in position 32", with no line or column."""
    spec = tmp_path / "latin1.hstl"
    spec.write_bytes(b"system s\n  state x in [0, 1] # caf\xe9\nend\n")
    rc, out, err = run_inprocess(capsys, ["check", str(spec)])
    lines = err.split("\n")
    assert rc == 2 and out == "", err
    assert lines[0] == (f"{spec}:2:26: error: cannot read spec file: it is not UTF-8 text"
                        " (byte 0xe9: invalid continuation byte)"), err
    assert lines[1] == "    state x in [0, 1] # caf\ufffd" and lines[2].index("^") == 2 + 25, err


@pytest.mark.parametrize("written", ["1_0", "\u0663", "\uff13"])
def test_numbers_python_reads_but_the_language_does_not_write_are_refused(written, capsys, tmp_path):
    """float() and int() read '1_0', Arabic-Indic and full-width digits: in a CSV value, a time step, a flag."""
    for row, what in ((f"up,0,{written}", "of column 'x' is not a number"), (f"up,{written},0", "is not a whole number")):
        path = tmp_path / "t.csv"
        path.write_text(f"trace,t,x\n{row}\n", encoding="utf-8")
        rc, out, err = run_inprocess(capsys, ["monitor", str(GOOD_WALKER), "--traces", str(path)])
        assert rc == 2 and what in err.split("\n")[0], err
    rc, out, err = run_inprocess(capsys, ["verify", str(GOOD_WALKER), "--time-limit", written])
    assert rc == 2 and "needs a positive number of seconds" in err, err


@pytest.mark.parametrize("name,content", [
    ("rtl.json", _document("a\u202eb", "0")),
    ("rtl.csv", 'trace,t,x\n"a\u202eb",0,0\n'),
    ("zwsp.csv", 'trace,t,x\n"a\u200bb",0,0\n'),
])
def test_a_label_with_a_format_character_is_refused(name, content, capsys, tmp_path):
    """A right-to-left override (U+202E) in a trace label was printed raw and reordered the report's text."""
    path = tmp_path / name
    path.write_text(content, encoding="utf-8")
    rc, out, err = run_inprocess(capsys, ["monitor", str(GOOD_WALKER), "--traces", str(path)])
    assert rc == 2 and out == "", err
    assert "holds the format character U+20" in err.split("\n")[0], err
    assert not any(unicodedata.category(ch) == "Cf" for ch in err), repr(err)  # nothing of it reaches the terminal


def _npz_bytes(members: list[tuple[str, np.ndarray]]) -> bytes:
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # zipfile warns of a duplicate name: that is the point here
        with zipfile.ZipFile(buf, "w") as zf:
            for name, arr in members:
                b = io.BytesIO()
                np.save(b, arr)
                zf.writestr(name, b.getvalue())
    return buf.getvalue()


def test_an_npz_with_two_members_of_one_name_is_refused(capsys, tmp_path):
    """The second 'traces.npy' won silently, and it changed the verdict."""
    path = tmp_path / "twice.npz"
    path.write_bytes(_npz_bytes([("traces.npy", np.zeros((1, 7, 1))), ("traces.npy", np.ones((1, 7, 1)))]))
    rc, out, err = run_inprocess(capsys, ["monitor", str(GOOD_WALKER), "--traces", str(path)])
    assert rc == 2 and "two members named 'traces.npy'" in err.split("\n")[0], err


@pytest.mark.parametrize("ids, ok", [(np.array([b"up"]), True), (np.array([b"\xff\xfe"]), False)])
def test_byte_string_ids_are_decoded_as_utf8_or_refused(ids, ok, capsys, tmp_path):
    """b'\\xff\\xfe' became the label "b'\\xff\\xfe'"; b'up' became "b'up'"."""
    path = tmp_path / "ids.npz"
    path.write_bytes(_npz_bytes([("traces.npy", np.arange(7.0).reshape(1, 7, 1)), ("ids.npy", ids)]))
    rc, out, err = run_inprocess(capsys, ["monitor", str(GOOD_WALKER), "--traces", str(path), "--json"])
    if ok:
        assert rc in (0, 1), err
        assert '"up"' in out and "b'up'" not in out, out
    else:
        assert rc == 2 and "is not UTF-8 text" in err.split("\n")[0], err
