"""Reading .npz traces in place: the stored member's bytes are viewed, not copied, and checked.

The reference for the values is numpy's own reader (``numpy.load``) and, for archives
``numpy.load`` does not open, the general path of :mod:`hypercheck.traceio`
(``_read_member``, zipfile's and numpy's reads).
"""

from __future__ import annotations

import io
import struct
import zipfile

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.lib import format as npy

from hypercheck import traceio
from hypercheck.traceio import DataFileError, read_signals
import lanes

DTYPES = ["<f8", ">f8", "<f4", "<i2", ">i4", "|u1", "|b1", "<i8"]


def _npz(arrays: dict, *, version=(1, 0), compression=zipfile.ZIP_STORED, prefix: bytes = b"") -> bytes:
    """An .npz archive of ``arrays`` written member by member (numpy.savez's layout, any header version)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=compression) as zf:
        for name, a in arrays.items():
            member = io.BytesIO()
            npy.write_array(member, a, version=version, allow_pickle=False)
            zf.writestr(name + ".npy", member.getvalue())
    return prefix + buf.getvalue()


def _members(data: bytes):
    zf = zipfile.ZipFile(io.BytesIO(data))
    return zf, {n.removesuffix(".npy"): n for n in zf.namelist()}


@st.composite
def _arrays(draw):
    dtype = np.dtype(draw(st.sampled_from(DTYPES)))
    n, T, k = draw(st.integers(1, 3)), draw(st.integers(1, 9)), draw(st.integers(1, 3))
    values = draw(st.lists(st.integers(-100, 100), min_size=n * T * k, max_size=n * T * k))
    a = np.array(values).reshape(n, T, k).astype(dtype)
    if draw(st.booleans()):
        a = np.asfortranarray(a)
    if draw(st.booleans()) and n == 1:
        a = a[0]  # one trace, as a (T, k) array
    return a


@settings(max_examples=lanes.examples(80), deadline=None)
@given(a=_arrays(), version=st.sampled_from([(1, 0), (2, 0)]))
def test_a_stored_member_reads_in_place_as_numpys_reader_reads_it(tmp_path_factory, a, version):
    """Every dtype, byte order, memory order and header version: the values numpy.load gives."""
    path = tmp_path_factory.mktemp("npz") / "t.npz"
    path.write_bytes(_npz({"traces": a, "ids": np.array([f"tr{i}" for i in range(len(a) if a.ndim == 3 else 1)])},
                          version=version))
    zf, names = _members(path.read_bytes())
    view = traceio._stored_member(path.read_bytes(), zf, names["traces"])
    assert view is not None and not view.flags.owndata and not view.flags.writeable  # read in place
    with np.load(path) as ref:
        want = ref["traces"]
    assert view.dtype == want.dtype and view.shape == want.shape and np.array_equal(view, want)
    sig = read_signals(path, tuple(f"c{j}" for j in range(a.shape[-1])), "traces")
    want3 = want.astype(float)[None] if want.ndim == 2 else want.astype(float)
    assert sig.values.dtype == float and np.array_equal(sig.values, want3)


def test_a_compressed_archive_is_read_by_the_general_path_with_the_same_values(tmp_path):
    a = np.arange(24.0).reshape(2, 6, 2) / 7
    stored, packed = tmp_path / "s.npz", tmp_path / "c.npz"
    np.savez(stored, traces=a)
    np.savez_compressed(packed, traces=a)
    zf, names = _members(packed.read_bytes())
    assert traceio._stored_member(packed.read_bytes(), zf, names["traces"]) is None
    got = [read_signals(p, ("x", "y"), "traces").values for p in (stored, packed)]
    assert np.array_equal(got[0], a) and np.array_equal(got[1], a)


def test_an_archive_after_a_prefix_reads_at_its_members_offsets(tmp_path):
    """zipfile finds an archive after leading bytes (a self-extracting prefix); the member's offset is followed."""
    a = np.linspace(-1, 1, 30).reshape(3, 10, 1)
    data = _npz({"traces": a}, prefix=b"#!prefix\n" * 7)
    zf, names = _members(data)
    fast = traceio._stored_member(data, zf, names["traces"])
    general = traceio._read_member(zf, names["traces"], "traces", None, numeric=True)
    assert fast is not None and np.array_equal(fast, general) and np.array_equal(fast, a)


def test_a_damaged_byte_of_the_values_is_refused_by_the_crc(tmp_path, capsys):
    """A bit flipped in the stored values is not read as a signal: the member's CRC-32 refuses it."""
    from hypercheck.cli import main

    a = np.full((1, 50, 1), 0.25)
    data = bytearray(_npz({"traces": a}))
    at = bytes(data).index(a.tobytes()) + 8 * 17 + 7  # the sign and exponent byte of sample 17
    data[at] ^= 0x40
    path = tmp_path / "bad.npz"
    path.write_bytes(bytes(data))
    zf, names = _members(bytes(data))
    assert traceio._stored_member(bytes(data), zf, names["traces"]) is None
    with pytest.raises(DataFileError, match="Bad CRC-32 for file 'traces.npy'"):
        read_signals(path, ("x",), "traces")
    spec = tmp_path / "s.hstl"
    spec.write_text("system s\n  state x in [-10, 10]\n  input u in [-1, 1]\n  next x = x + u\n  init x = 0\nend\n"
                    "horizon 49\nformula exists a. G[0, 49] (a.x >= 0)\n")
    assert main(["monitor", str(spec), "--traces", str(path)]) == 2
    err = capsys.readouterr().err
    assert "error: cannot read traces file: Bad CRC-32" in err and "Traceback" not in err


@pytest.mark.parametrize("case", ["short_values", "bad_magic", "object"])
def test_what_the_in_place_read_does_not_take_goes_to_the_general_path(tmp_path, case):
    """A member whose values are cut short, that is not a .npy, or that holds objects: None, never a wrong array."""
    member = io.BytesIO()
    if case == "object":
        npy.write_array(member, np.array([None, 1], dtype=object), allow_pickle=True)
    else:
        npy.write_array(member, np.ones((1, 40, 1)))
    raw = member.getvalue()
    raw = raw[:-16] if case == "short_values" else b"\x93NUMPX" + raw[6:] if case == "bad_magic" else raw
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("traces.npy", raw)
    data = buf.getvalue()
    zf, names = _members(data)
    assert traceio._stored_member(data, zf, names["traces"]) is None
    path = tmp_path / "t.npz"
    path.write_bytes(data)
    with pytest.raises(DataFileError):
        read_signals(path, ("x",), "traces")


def test_a_damaged_compressed_archive_is_refused_or_reads_its_true_values(tmp_path, capsys):
    """A flipped byte in a deflated member: an error (the stream's or the CRC's), never other values, never a crash."""
    from hypercheck.cli import main

    a = np.linspace(0.0, 1.0, 5000).reshape(1, 5000, 1)
    path = tmp_path / "c.npz"
    np.savez_compressed(path, traces=a)
    raw = path.read_bytes()
    zf, names = _members(raw)
    info = zf.getinfo(names["traces"])
    start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra)
    spec = tmp_path / "s.hstl"
    spec.write_text("system s\n  state x in [-10, 10]\n  input u in [-1, 1]\n  next x = x + u\n  init x = 0\nend\n"
                    "horizon 10\nformula exists a. G[0, 10] (a.x >= 0)\n")
    messages = set()
    for at in range(start, start + info.compress_size, max(1, info.compress_size // 60)):
        damaged = bytearray(raw)
        damaged[at] ^= 0x55
        bad = tmp_path / "d.npz"
        bad.write_bytes(bytes(damaged))
        try:
            sig = read_signals(bad, ("x",), "traces")
        except DataFileError as e:
            messages.add(str(e).split(":")[0])
            assert main(["monitor", str(spec), "--traces", str(bad), "-q"]) == 2
            assert "internal error" not in capsys.readouterr().err
        else:
            assert np.array_equal(sig.values, a)  # the damage fell where no value is read
    assert messages == {"cannot read traces file"}


def test_a_member_at_an_unaligned_offset_monitors_as_the_same_values_in_aligned_memory(tmp_path):
    """numpy.savez's members start at odd offsets: the view is unaligned, and every result is the aligned copy's."""
    from hypercheck import api

    spec = api.loads("system s\n  state x in [-10, 10]\n  input u in [-1, 1]\n  next x = x + u\n  init x = 0\nend\n"
                     "horizon 30\nformula exists a. G[0, 5] (F[0, 9] (a.x >= 0.3) & a.x <= 0.9) | F[2, 20] (a.x <= -0.7)\n")
    rng = np.random.default_rng(5)
    a = rng.uniform(-1, 1, (4, 40, 1))
    path = tmp_path / "t.npz"
    for pad in range(8):  # a first member whose name puts the values at an odd offset
        path.write_bytes(_npz({"x" * pad + "ids": np.arange(4), "traces": a}))
        sig = read_signals(path, ("x",), "traces")
        if sig.values.ctypes.data % 8:
            break
    assert sig.values.ctypes.data % 8 != 0 and not sig.values.flags.writeable  # an unaligned view
    got = api.monitor(spec, sig)
    want = api.monitor(spec, np.array(a))
    assert got.robustness == want.robustness and got.satisfied == want.satisfied and got.choices == want.choices


def test_a_directory_entry_pointing_at_another_members_bytes_is_left_to_zipfile():
    """The directory says where 'traces.npy' is; the member there must be named so, or zipfile judges the file."""
    a, b = np.zeros((1, 5, 1)), np.ones((1, 5, 1))
    data = bytearray(_npz({"traces": a, "other": b}))
    zf, _ = _members(bytes(data))
    other = zf.getinfo("other.npy")  # as large as 'traces.npy'
    # Point the directory's 'traces.npy' at the other member, with its CRC: a forged archive.
    entry = bytes(data).index(b"PK\x01\x02")  # the central directory's first entry
    assert data[entry + 46:entry + 46 + 10] == b"traces.npy"
    data[entry + 16:entry + 20] = struct.pack("<I", other.CRC)
    data[entry + 42:entry + 46] = struct.pack("<I", other.header_offset)
    forged = bytes(data)
    zf2, names = _members(forged)
    assert traceio._stored_member(forged, zf2, names["traces"]) is None
    with pytest.raises(zipfile.BadZipFile):
        zf2.read("traces.npy")  # zipfile refuses it: the names differ


@pytest.mark.parametrize("shape", [b"(1,-7, 1)", b"(-1,7, 1)"])
@pytest.mark.parametrize("compression", [zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED])
def test_a_header_with_a_negative_extent_is_refused_as_damaged(shape, compression, tmp_path):
    """numpy's header reader takes any integers; the bytes were reshaped to the negative shape's guess."""
    buf = io.BytesIO()
    np.save(buf, np.arange(7.0).reshape(1, 7, 1))
    raw = buf.getvalue()
    damaged = raw.replace(b"(1, 7, 1)", shape.ljust(9))
    assert damaged != raw and len(damaged) == len(raw)
    path = tmp_path / "t.npz"
    with zipfile.ZipFile(path, "w", compression=compression) as zf:
        zf.writestr("traces.npy", damaged)
    with pytest.raises(DataFileError, match="with a negative extent: the file is damaged"):
        read_signals(path, ("x",), "traces")
