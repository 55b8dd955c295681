"""The CSV reader's block scan (hypercheck.csvblocks) against the csv module read row by row.

The scan may decline any block (None); when it gives rows, they must be exactly the rows that
csv.reader, int() and float() give, bit for bit. And a whole file read in blocks, some scanned
and some read row by row, gives the same signals, or the same error at the same line, as the
file read row by row alone.
"""

from __future__ import annotations

import csv
import io
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hypercheck import csvblocks, traceio
from hypercheck.errors import InputDataError
import lanes


def _reference(block: bytes, fields: int, label: int, step: int, value_fields):
    """The rows as the row-by-row reader reads them, or None where it would refuse one (or skip a blank)."""
    rows = list(csv.reader(io.StringIO(block.decode("ascii"))))
    out = []
    for row in rows:
        if len(row) != fields:
            return None
        try:
            t = int(traceio._plain(row[step]))
            vals = [float(traceio._plain(row[k])) for k in value_fields]
        except ValueError:
            return None
        if not all(math.isfinite(v) for v in vals):
            return None
        out.append((row[label].strip(), t, vals))
    return out


def _check(block: bytes, fields: int, label: int, step: int, value_fields) -> bool:
    got = csvblocks.scan(block, fields, label, step, value_fields)
    if got is None:
        return False
    ref = _reference(block, fields, label, step, value_fields)
    assert ref is not None, f"the scan read {block!r}, which the row-by-row reading refuses"
    assert len(ref) == len(got.steps)
    for r, (tid, t, vals) in enumerate(ref):
        assert got.labels[got.label_of[r]] == tid
        assert int(got.steps[r]) == t
        # Bit for bit: -0.0 and 0.0 differ, and so would a value rounded differently.
        assert got.values[r].tobytes() == np.array(vals, dtype=float).tobytes(), (block, r)
    assert list(got.labels) == list(dict.fromkeys(t for t, _, _ in ref))  # first appearance
    return True


# Fields of every kind the scan must tell apart: numbers it reads exactly, numbers it leaves to
# float, and text that is no number (or only one to Python, like '1_0' or ' 1').
_FIELD = st.one_of(
    st.integers(-10**20, 10**20).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(-1e6, 1e6).map(lambda v: f"{v:.{abs(hash(v)) % 9}f}"),
    st.text("0123456789.+-eE_ aintfxX", max_size=8),
    st.sampled_from(["", ".", "-", "+.5", "5.", "-0", "-0.0", "1e5", "1E-3", "00.50", "1_0", " 1", "nan", "inf",
                     "123456789012345", "1234567890123456", "0.000000000000001", "9" * 18, "9" * 19, "robot",
                     '"1"', "\t2"]),
)


@settings(max_examples=lanes.examples(400), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.lists(_FIELD, min_size=3, max_size=4), min_size=1, max_size=6))
def test_a_scanned_block_is_what_the_row_by_row_reading_gives(rows):
    block = "".join(",".join(r) + "\n" for r in rows).encode()
    if not block.isascii():
        return
    _check(block, 3, 0, 1, [2])
    _check(block, 4, 2, 0, [1, 3])


@settings(max_examples=lanes.examples(200), deadline=None)
@given(st.lists(st.tuples(st.sampled_from(["a", "b", "trace7", "0", "12"]), st.integers(0, 10**6),
                          st.floats(-1e9, 1e9, allow_nan=False), st.integers(-10**6, 10**6), st.integers(0, 9)),
                min_size=1, max_size=40))
def test_plain_blocks_are_scanned(rows):
    """Blocks in the plain form are not declined: repr of doubles (17 digits, through float) and
    decimals of few digits (the exact path) both."""
    text = "".join(f"{tid},{t},{v!r},{m / 10**k:.{k}f}\n" for tid, t, v, m, k in rows)
    assert _check(text.encode(), 4, 0, 1, [2, 3])


def test_the_exact_path_rounds_as_float_does():
    """Decimals of up to 15 digits, read as M / 10**k, against float on each: 200,000 of them."""
    rng = np.random.default_rng(20261225)
    m = rng.integers(0, 10**15, size=200_000).tolist()
    k = rng.integers(0, 16, size=len(m)).tolist()
    text = "".join(f"0,0,{'-' if i % 3 == 0 else ''}{_decimal(a, b)}\n" for i, (a, b) in enumerate(zip(m, k)))
    got = csvblocks.scan(text.encode(), 3, 0, 1, [2])
    assert got is not None
    want = np.array([float(line.split(",")[2]) for line in text.splitlines()])
    assert got.values[:, 0].tobytes() == want.tobytes()


def _decimal(m: int, k: int) -> str:
    s = str(m).rjust(k + 1, "0")
    return s[:len(s) - k] + "." + s[len(s) - k:] if k else s


def test_declined_blocks():
    scan = csvblocks.scan
    assert scan(b"a,0,1\n", 3, 0, 1, [2]) is not None
    for block in [b"a,0,1", b"a,0,1\r\n", b"a, 0,1\n", b'"a",0,1\n', b"a,0\n", b"a,0,1,2\n", b"a,+1,1\n",
                  b"a,0,\n", b"a,0,nan\n", b"a,0,1e999\n", b"a,0,1_0\n", b"\xc3\xa9,0,1\n", b"a,0,1\n\n",
                  b"a,1.0,1\n", b"a," + b"9" * 19 + b",1\n", b""]:
        assert scan(block, 3, 0, 1, [2]) is None, block


# -- whole files, in small blocks, against the row-by-row reading alone ------------------------------

def _read(path, columns, kind, block: int | None, scanned: bool, monkeypatch):
    with monkeypatch.context() as m:
        if block is not None:
            m.setattr(traceio, "_BLOCK", block)
        if not scanned:
            m.setattr(csvblocks, "scan", lambda *a, **k: None)
        try:
            s = traceio.read_signals(path, columns, kind)
            return ("ok", s.ids, s.values.tobytes(), s.values.shape)
        except InputDataError as e:
            return ("error", e.render())


_ROW = st.one_of(
    st.tuples(st.sampled_from(["a", "b", " c "]), st.integers(0, 6), st.floats(-5, 5, allow_nan=False)).map(
        lambda r: f"{r[0]},{r[1]},{r[2]!r}"),
    st.sampled_from(["", "a,1, 2.5", 'b,"2",1.5', "a,x,1", "c,0,1_0", "a,3,inf", "b,1", "a,2,3,extra",
                     '"a\nb",0,1']),
)


@settings(max_examples=lanes.examples(300), deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rows=st.lists(_ROW, max_size=30), block=st.integers(8, 80), eol=st.sampled_from(["\n", "\r\n"]),
       header=st.sampled_from(["trace,t,x", "t,trace,x,y", "\ufefftrace,t,x"]),
       kind=st.sampled_from(["traces", "inputs"]))
def test_files_read_in_blocks_read_as_row_by_row(rows, block, eol, header, kind, tmp_path_factory, monkeypatch):
    path = tmp_path_factory.mktemp("blocks") / "x.csv"
    path.write_bytes((eol.join([header, *rows]) + eol).encode())
    whole = _read(path, ("x",), kind, None, scanned=False, monkeypatch=monkeypatch)
    assert _read(path, ("x",), kind, block, scanned=True, monkeypatch=monkeypatch) == whole
    assert _read(path, ("x",), kind, None, scanned=True, monkeypatch=monkeypatch) == whole


def test_a_long_file_in_blocks_with_an_error_late(tmp_path, monkeypatch):
    """Thousands of plain blocks, then one bad row: the same message and line as row by row."""
    orig = ["trace,t,x", *(f"{'ab'[i % 2]},{i // 2},{i * 0.25!r}" for i in range(20_000))]
    lines = list(orig)
    lines[15_000] = "b,7499,seven"
    path = tmp_path / "late.csv"
    path.write_text("\n".join(lines) + "\n")
    want = _read(path, ("x",), "traces", None, scanned=False, monkeypatch=monkeypatch)
    assert want[0] == "error" and ":15001:" in want[1], want
    assert _read(path, ("x",), "traces", 4096, scanned=True, monkeypatch=monkeypatch) == want
    lines = list(orig)
    lines[17_003] = lines[17_001]  # a step twice, after a sort (the traces interleave)
    path.write_text("\n".join(lines) + "\n")
    want = _read(path, ("x",), "traces", None, scanned=False, monkeypatch=monkeypatch)
    assert want[0] == "error" and "twice" in want[1] and ":17004:" in want[1], want
    assert _read(path, ("x",), "traces", 4096, scanned=True, monkeypatch=monkeypatch) == want


@pytest.mark.parametrize("kind", ["traces", "inputs"])
def test_interleaved_and_sequential_traces_read_alike(tmp_path, kind):
    rng = np.random.default_rng(7)
    x = rng.standard_normal((3, 500))
    v = x.tolist()
    seq = tmp_path / "seq.csv"
    seq.write_text("trace,t,x\n" + "".join(f"{i},{t},{v[i][t]!r}\n" for i in range(3) for t in range(500)))
    inter = tmp_path / "inter.csv"
    inter.write_text("trace,t,x\n" + "".join(f"{i},{t},{v[i][t]!r}\n" for t in range(500) for i in range(3)))
    a, b = traceio.read_signals(seq, ("x",), kind), traceio.read_signals(inter, ("x",), kind)
    assert a.ids == b.ids == ("0", "1", "2")
    assert a.values.tobytes() == b.values.tobytes() == x[:, :, None].tobytes()


def test_the_long_path_rounds_as_float_does():
    """16 to 18 digits (repr writes 17), through long double where it is wide: random doubles, and
    decimals within a digit of the midpoint between two neighbouring doubles, where rounding twice
    could differ from rounding once."""
    from decimal import Decimal, getcontext

    getcontext().prec = 60
    rng = np.random.default_rng(20261226)
    x = (rng.standard_normal(50_000) * 10.0 ** rng.integers(-8, 9, size=50_000)).tolist()
    fields = [repr(v) for v in x]
    for v in x[:5_000]:
        mid = (Decimal(v) + Decimal(float(np.nextafter(v, np.inf)))) / 2
        for digits in (16, 17, 18):
            s = f"{mid:.{digits}e}"  # rounded to digits + 1 significant digits
            mant, exp = s.split("e")
            shift = int(exp)
            whole, frac = mant.lstrip("-").split(".")
            dig = whole + frac
            point = len(whole) + shift
            if not 0 < point <= len(dig) or len(dig) - point > 27:
                continue
            fields.append(("-" if mant.startswith("-") else "") + dig[:point] + "." + dig[point:])
    text = "".join(f"0,0,{f}\n" for f in fields)
    got = csvblocks.scan(text.encode(), 3, 0, 1, [2])
    assert got is not None
    assert got.values[:, 0].tobytes() == np.array([float(f) for f in fields]).tobytes()


# -- writing ------------------------------------------------------------------------------------------

@settings(max_examples=lanes.examples(150), deadline=None)
@given(st.lists(st.one_of(st.floats(), st.sampled_from([0.0, -0.0, 1.0, -1.0])), min_size=1, max_size=60),
       st.integers(0, 10**12))
def test_written_rows_read_back_with_the_csv_module(values, t0):
    """int_text, float_text and join_rows against str, repr and csv.reader: the same text, cell for cell."""
    a = np.array(values)
    t = np.arange(t0, t0 + len(a))
    words = np.where(a > 0, b"true", b"false")
    blank = np.zeros(len(a), dtype="S1")
    text = csvblocks.join_rows([csvblocks.int_text(t), csvblocks.float_text(a), words, blank]).decode()
    rows = list(csv.reader(io.StringIO(text)))
    assert rows == [[str(ti), repr(v), "true" if v > 0 else "false", ""] for ti, v in zip(t.tolist(), values)]


def test_signal_csv_in_blocks_is_the_csv_modules_table():
    """The signal's CSV, written a block at a time, against csv.writer on the same rows."""
    from types import SimpleNamespace

    from hypercheck.present.results import signal_csv

    rng = np.random.default_rng(3)
    r = np.repeat(rng.standard_normal(40), 5)
    r[[3, 7]] = [np.nan, -0.0]
    part = SimpleNamespace(robustness=r[:150] * 2, holds=r[:150] > 0)
    sig = SimpleNamespace(robustness=r[:180], holds=r[:180] > 0, parts=[part, SimpleNamespace(robustness=r, holds=r > 0)])
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["t", "robustness", "holds", "robustness 1", "holds 1", "robustness 2", "holds 2"])
    for t in range(200):
        row: list = [t]
        for s in (sig, part, sig.parts[1]):
            row += [repr(float(s.robustness[t])), "true" if s.holds[t] else "false"] if t < len(s.robustness) else ["", ""]
        w.writerow(row)
    assert b"".join(signal_csv(sig, rows=7)).decode() == buf.getvalue()


@settings(max_examples=lanes.examples(60), deadline=None)
@given(st.lists(st.text(st.characters(blacklist_categories=("Cs", "Cc", "Cf")), max_size=5), min_size=1, max_size=3,
                unique=True),
       st.integers(1, 9), st.booleans(), st.integers(0, 2**32 - 1))
def test_trace_files_are_written_as_csv_writer_writes_them(ids, T, inputs, seed):
    """format_csv, written a block at a time, against csv.writer row by row: labels with commas,
    quotes and other scripts, the inputs a step shorter (blank), -0.0 and repeated values."""
    rng = np.random.default_rng(seed)
    values = rng.choice([0.0, -0.0, 1.5, -2.25, 1e300, 0.1, np.pi], size=(len(ids), T, 2))
    sig = traceio.SignalSet(tuple(ids), ("x", "y"), values)
    extra = traceio.SignalSet(tuple(ids), ("u",), values[:, :T - 1, :1] * 3) if inputs else None
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["trace", "t", "x", "y"] + (["u"] if inputs else []))
    for i, tid in enumerate(ids):
        for t in range(T):
            row = [tid, t, *(repr(float(v)) for v in values[i, t])]
            if inputs:
                row += [repr(float(extra.values[i, t, 0]))] if t < T - 1 else [""]
            w.writerow(row)
    assert b"".join(traceio._csv_blocks(sig, extra, rows=4)).decode() == buf.getvalue()
