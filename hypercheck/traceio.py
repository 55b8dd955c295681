"""Reading and writing trace and input files (CSV or ``.npz``).

CSV layout, one row per trace and time step::

    trace,t,px,py,th
    0,0,0.5,6.5,0.785
    0,1,...

``trace`` is any label (rows of one trace need not be adjacent), ``t`` runs
0..T-1 without gaps, and there is one column per state (traces files) or per
input (inputs files); other columns are ignored.  ``.npz`` files hold an array
``traces`` of shape (n, T, nx) (or ``inputs``, (n, N, nu)) and optionally
``ids``.

``.json`` files are the result documents of ``synth``, ``verify`` and ``simulate``
(``--out FILE.json``, ``--json``; docs/json.md): every trace of the document's
``traces`` is read, labelled by its name, its ``states`` as traces and its
``inputs`` as inputs, columns matched by the document's ``states`` / ``inputs``
names.  Traces of every role are read, ``candidate`` ones included: a candidate
does not satisfy the formula, but it is a rollout of the system like any other.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import stat
import struct
import tempfile
import unicodedata
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from .errors import InputDataError, Span, UsageError, printable

# The columns a CSV file of signals gives the trace label and the time step, beside one column
# per state (or input): no state or input may take these names (the checker refuses them).
LABEL_COLUMNS = ("trace", "t")


@dataclass(frozen=True)
class SignalSet:
    """Signals of several traces: ``values[i, t, k]`` is column ``columns[k]`` of trace ``ids[i]`` at ``t``."""

    ids: tuple[str, ...]
    columns: tuple[str, ...]
    values: np.ndarray
    source: str | None = None  # the file(s) it was read from, for messages


class DataFileError(InputDataError):
    """A problem in a data file; carries its path and the offending line (not the whole text) for rendering."""

    def __init__(self, path: str, message: str, line: int | None = None, hint: str | None = None,
                 text: str | None = None, column: int = 1, quote: str | None = None):
        super().__init__(message, Span(line, column, line, column + 1) if line else None, hint)
        self.path = path
        # Only the quoted line is kept: a file of millions of rows is not split to show one of them.
        self.quote = quote if quote is not None else (_line_of(text, line) if text is not None and line else None)

    def render(self, path: str = "", source: str | None = None) -> str:  # noqa: ARG002 - own file
        head = super().render(self.path, None)  # the first line, and the hint
        if self.span is None or self.quote is None:
            return head
        quote = printable(self.quote.rstrip("\r").expandtabs(1))
        col = self.span.column
        if len(quote) > _QUOTE_WIDTH:  # a line of megabytes is cut, the caret's place kept
            quote = quote[:max(_QUOTE_WIDTH, col + 20)] + " ..."
        first, *rest = head.split("\n", 1)
        return "\n".join([first, f"  {quote}", "  " + " " * (col - 1) + "^", *rest])


_QUOTE_WIDTH = 200


def _line_of(text: str, line: int) -> str | None:
    """Line ``line`` (1-based, lines ended by "\\n") of ``text``, found without splitting the whole text."""
    start, skip, step = 0, line - 1, 1 << 16
    while skip and start + step < len(text):  # whole blocks first: count, don't find, the newlines
        n = text.count("\n", start, start + step)
        if n >= skip:
            break
        skip -= n
        start += step
    for _ in range(skip):
        start = text.find("\n", start) + 1
        if start == 0:
            return None
    end = text.find("\n", start)
    return text[start:] if end < 0 else text[start:end]


# The largest data file read: a CSV's bytes, or an .npz's arrays once decompressed.  Reading
# takes several times this in memory, so the limit is what keeps a stray path bounded.
MAX_DATA_BYTES = 128 << 20  # 128 MiB


class UnreadableFile(Exception):
    """A file refused before it is read: not a regular file, or larger than its limit; ``reason`` says which."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


def _mib(n: int) -> str:
    return f"{n / (1 << 20):g} MiB"


@contextlib.contextmanager
def _opened(path: str | Path, limit: int) -> Iterator[Any]:
    """The regular file at ``path``, open for reading; :class:`UnreadableFile` if it is not one or is over ``limit``.

    Opened without blocking, so a FIFO with no writer is refused rather than waited on; a
    device such as /dev/zero is not a regular file.
    """
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise UnreadableFile("not a regular file")
        if st.st_size > limit:
            raise UnreadableFile(f"it has {st.st_size:,} bytes, more than the limit of {_mib(limit)}")
        yield f


def read_bounded(path: str | Path, limit: int) -> bytes:
    """The bytes of the regular file at ``path``; raises :class:`UnreadableFile` past ``limit`` bytes, or OSError.

    At most ``limit + 1`` bytes are ever read, in case the file grows meanwhile.
    """
    with _opened(path, limit) as f:
        size = os.fstat(f.fileno()).st_size
        # As many bytes as the file has (not a buffer of the limit's size), then whatever it grew by.
        data = f.read(size + 1)
        if len(data) > size:
            data += f.read(limit + 1 - len(data))
    if len(data) > limit:
        raise UnreadableFile(f"it has more than the limit of {_mib(limit)}")
    return data


# A CSV file is read a block of whole lines at a time and kept as compact arrays, never whole as
# text: some 12 bytes a row beside 8 a value (a million rows of one column in 20 MB). So it may be
# larger than the other data files.
MAX_CSV_BYTES = 1 << 30  # 1 GiB
_BLOCK = 1 << 20
_BOM = b"\xef\xbb\xbf"


def _blocks(f, limit: int) -> Iterator[bytes]:
    """The bytes of ``f`` in blocks of whole lines, each cut just after a line feed (the last block
    may end without one); :class:`UnreadableFile` once more than ``limit`` bytes have come."""
    block = _BLOCK
    pieces: list[bytes] = []  # the start of a line longer than a block, until its end comes
    total = 0
    while chunk := f.read(block):
        total += len(chunk)
        if total > limit:
            raise UnreadableFile(f"it has more than the limit of {_mib(limit)}")
        cut = chunk.rfind(b"\n") + 1
        if not cut:
            pieces.append(chunk)
            continue
        yield b"".join([*pieces, chunk[:cut]]) if pieces else chunk[:cut]
        pieces = [chunk[cut:]] if cut < len(chunk) else []
    if pieces:
        yield b"".join(pieces)


def _quote_at(path: str, line: int) -> str | None:
    """Line ``line`` of the CSV file at ``path`` as the reader numbers them, read again for an error message."""
    try:
        with _opened(path, MAX_CSV_BYTES) as f:
            first = 1
            for k, blk in enumerate(_blocks(f, MAX_CSV_BYTES)):
                if k == 0 and blk.startswith(_BOM):
                    blk = blk[len(_BOM):]
                text = _normalised(blk.decode("utf-8", "replace"))
                n = text.count("\n")
                if line < first + n or not text.endswith("\n"):
                    return _line_of(text, line - first + 1)
                first += n
    except (OSError, UnreadableFile):
        pass
    return None


def read_signals(path: str | Path, columns: tuple[str, ...], kind: str) -> SignalSet:
    """The signals in a CSV, .npz or .json file, with exactly ``columns`` (in that order)."""
    path = Path(path)
    try:
        if path.suffix not in (".npz", ".json"):
            with _opened(path, MAX_CSV_BYTES) as f:
                return _CsvRows(str(path), columns, kind).read(_blocks(f, MAX_CSV_BYTES))
        data = read_bounded(path, MAX_DATA_BYTES)
    except UnreadableFile as e:
        raise DataFileError(str(path), f"cannot read {kind} file: {e.reason}") from None
    except OSError as e:
        raise DataFileError(str(path), f"cannot read {kind} file: {e.strerror or e}") from None
    if path.suffix == ".npz":
        return _read_npz(path, data, columns, kind)
    text = _decode(str(path), data, kind)
    del data  # the text is all that is needed from here: a 128 MiB file is not held twice
    return _read_json(str(path), text, columns, kind)


def _normalised(text: str) -> str:
    """``text`` with its line ends as text mode reads them."""
    return text.replace("\r\n", "\n").replace("\r", "\n") if "\r" in text else text


def _decode(path: str, data: bytes, kind: str, line: int = 1) -> str:
    """The UTF-8 text of a data file (or of a block of its lines, the first numbered ``line``), a leading
    byte-order mark dropped, line ends as text mode reads them."""
    try:
        # A spreadsheet's "CSV UTF-8" starts with a BOM.
        text = data.decode("utf-8-sig" if line == 1 else "utf-8")
    except UnicodeDecodeError as e:
        line = line + data.count(b"\n", 0, e.start)
        start = data.rfind(b"\n", 0, e.start) + 1
        end = data.find(b"\n", e.start)
        row = data[start:end if end >= 0 else len(data)].decode("utf-8", "replace")
        column = len(data[start:e.start].decode("utf-8", "replace")) + 1
        quotable = row.replace("\t", " ").rstrip("\r").isprintable()
        raise DataFileError(path, f"cannot read {kind} file: it is not UTF-8 text (byte 0x{data[e.start]:02x}:"
                                  f" {e.reason})", line,
                            "save it as UTF-8 (a spreadsheet's 'CSV UTF-8'); a file of another encoding"
                            " (Latin-1, UTF-16) or a binary file is not read", column=column,
                            quote=row if quotable else None) from None
    return _normalised(text)


_DOCUMENT = "hypercheck-result/1"
_WHICH = "a .json file must be a document of synth or verify (--out FILE.json, --json) or of simulate (--json)"


def _label_fault(label: str) -> str | None:
    """Why a trace label cannot be one (it is printed in reports and written to files), or None."""
    try:
        label.encode("utf-8")
    except UnicodeEncodeError:
        return f"trace label {label!r} is not valid Unicode text (it holds a lone surrogate)"
    fmt = next((c for c in label if unicodedata.category(c) == "Cf"), None)
    if fmt is not None:  # a right-to-left override, a zero-width space: they reorder or hide the report's text
        return (f"trace label {label.encode('unicode_escape').decode('ascii')!r} holds the format character"
                f" U+{ord(fmt):04X} ({unicodedata.name(fmt, 'unnamed')}), which would reorder or hide the"
                " text around it in reports")
    if printable(label) != label:  # the characters a quoted line shows as U+FFFD
        return f"trace label {label!r} holds a control character (a line break, an escape, ...)"
    return None


def _json_int(digits: str) -> int | float:
    """A JSON integer; one too long for a float is read as one (and refused below as not finite)."""
    return int(digits) if len(digits) <= 300 else float(digits)


def _read_json(path: str, text: str, columns, kind) -> SignalSet:
    """The traces (or inputs) of a result document, labelled by their trace names."""
    try:
        doc = json.loads(text, parse_int=_json_int)
    except json.JSONDecodeError as e:
        raise DataFileError(path, f"the {kind} file is not valid JSON: {e.msg} (column {e.colno})", e.lineno,
                            text=text) from None
    except RecursionError:
        raise DataFileError(path, f"the {kind} file nests arrays or objects too deeply to be read") from None

    def bad(message: str, hint: str | None = _WHICH) -> DataFileError:
        return DataFileError(path, message, hint=hint)

    if not isinstance(doc, dict) or not isinstance(doc.get("schema"), str) \
            or not doc["schema"].startswith("hypercheck-result/"):
        raise bad("the JSON file is not a hypercheck result document (it has no 'schema': \"hypercheck-result/1\")")
    if doc["schema"] != _DOCUMENT:
        raise bad(f"the document's schema is {doc['schema']!r}; this version reads {_DOCUMENT!r}", None)
    command = doc.get("command") or "unknown"
    if doc.get("verdict") == "error":
        raise bad(f"the document reports an error (exit {doc.get('exit_code')}) of the {command} command:"
                  " it holds no traces")
    if "traces" not in doc:
        raise bad(f"the {command} document holds no traces (only synth, verify, falsify and simulate documents do)")
    traces = doc["traces"]
    field = "inputs" if kind == "inputs" else "states"
    names = doc.get(field)
    if not isinstance(traces, dict) or not isinstance(names, list):
        raise bad(f"the document's 'traces' or '{field}' is malformed")
    if not traces:
        raise bad(f"the {command} document has no traces (verdict {doc.get('verdict')})", None)
    missing = [c for c in columns if c not in names]
    if missing:
        raise bad(f"the document's {field} are {', '.join(map(str, names)) or 'none'}: it has no column(s)"
                  f" {', '.join(missing)}", "is it a document of this spec's system?")
    pick = [names.index(c) for c in columns]
    arrays = []
    for tid, tr in traces.items():
        rows = tr.get(field) if isinstance(tr, dict) else None
        try:
            arr = np.array(rows, dtype=float)
            if arr.size == 0 and isinstance(rows, list):  # no inputs at all: N rows of nothing
                arr = arr.reshape(len(rows), len(names))
        except (TypeError, ValueError, OverflowError):
            raise bad(f"'{field}' of trace {tid} is not a matrix of numbers (a null is a value that was not"
                      " finite)", None) from None
        if arr.ndim != 2 or arr.shape[1] != len(names):
            raise bad(f"'{field}' of trace {tid} has shape {arr.shape}; expected (T, {len(names)})", None)
        arrays.append(arr[:, pick])
    lengths = {tid: len(a) for tid, a in zip(traces, arrays)}
    if len(set(lengths.values())) > 1:
        raise bad(f"traces have different lengths ({', '.join(f'{k}: {v}' for k, v in lengths.items())})", None)
    values = np.stack(arrays)
    if not np.isfinite(values).all():
        i, t, k = (int(v) for v in np.argwhere(~np.isfinite(values))[0])
        raise bad(f"value {values[i, t, k]} of column '{columns[k]}' (trace {list(traces)[i]}, t={t})"
                  " is not finite", None)
    for tid in traces:
        if fault := _label_fault(tid):
            raise bad(fault, None)
    return SignalSet(tuple(str(t) for t in traces), tuple(columns), values, path)


_NPZ_HINT = "an .npz file is a zip of .npy arrays, as numpy.savez writes it"


def _read_npz(path: Path, data: bytes, columns, kind) -> SignalSet:
    # States (traces, and initial states: their first sample, as an x0 CSV's t = 0 rows) are
    # in 'traces'; input sequences in 'inputs'.
    key = "inputs" if kind == "inputs" else "traces"

    def bad(message: str, hint: str | None = None) -> DataFileError:
        return DataFileError(str(path), message, hint=hint)

    try:
        zf = zipfile.ZipFile(io.BytesIO(data))
    except (zipfile.BadZipFile, OSError, ValueError):
        raise bad(f"cannot read {kind} file: it is not an .npz (zip) archive", _NPZ_HINT) from None
    try:
        with zf:
            # A zip's directory gives each member's size unpacked: a small file can hold arrays of
            # any size, so the members are measured before any is read.
            unpacked = sum(i.file_size for i in zf.infolist())
            if unpacked > MAX_DATA_BYTES:
                raise bad(f"cannot read {kind} file: its arrays have {unpacked:,} bytes, more than the limit"
                          f" of {_mib(MAX_DATA_BYTES)}")
            names = [n for n in zf.namelist() if n.endswith(".npy")]
            twice = sorted({n for n in names if names.count(n) > 1})
            if twice:  # the zip's directory names a member twice: which one is meant is not said
                raise bad(f"the .npz file has two members named '{twice[0]}': which one holds the data is"
                          " ambiguous", _NPZ_HINT)
            arrays = {n.removesuffix(".npy"): n for n in names}
            if key not in arrays:
                raise bad(f"the .npz file has no array '{key}' (it has: {', '.join(arrays) or 'none'})")
            values = _stored_member(data, zf, arrays[key])
            if values is None:
                values = _read_member(zf, arrays[key], key, bad, numeric=True)
            raw_ids = _read_member(zf, arrays["ids"], "ids", bad, numeric=False) if "ids" in arrays else None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, NotImplementedError, zlib.error) as e:
        raise bad(f"cannot read {kind} file: {e}") from None
    values = values.astype(float, copy=False)  # integers and Booleans as numbers; complex was refused
    if values.ndim == 2:  # one trace
        values = values[None]
    if values.ndim != 3 or values.shape[2] != len(columns):
        raise bad(f"array '{key}' has shape {values.shape}; expected (n, T, {len(columns)})"
                  f" for columns {', '.join(columns)}")
    if len(values) == 0:
        raise bad(f"array '{key}' has shape {values.shape}: the file holds no traces")
    if raw_ids is not None and raw_ids.dtype.kind == "S":  # byte strings: labels only if they are UTF-8 text
        try:
            raw_ids = np.array([b.decode("utf-8") for b in raw_ids.reshape(-1)])
        except UnicodeDecodeError as e:
            raise bad(f"'ids' holds the byte string {e.object!r}, which is not UTF-8 text: a trace label"
                      " must be text", "write the labels as str (numpy's 'U' arrays), not bytes") from None
    ids = tuple(str(i) for i in raw_ids.reshape(-1)) if raw_ids is not None else tuple(str(i) for i in range(len(values)))
    if len(ids) != len(values):
        raise bad(f"'ids' has {len(ids)} entries but '{key}' has {len(values)} traces")
    if not np.isfinite(values).all():
        i, t, k = (int(v) for v in np.argwhere(~np.isfinite(values))[0])
        raise bad(f"value {values[i, t, k]} of column '{columns[k]}' (trace {ids[i]}, t={t}) is not finite")
    for tid in ids:
        if fault := _label_fault(tid):
            raise bad(fault, None)
    return SignalSet(ids, tuple(columns), values, str(path))


_LOCAL_HEADER = struct.Struct("<4s22xHH")  # a zip member's local header: signature, ..., name and extra lengths
_NPY_PREFIX = 12  # a .npy's magic string and version, and the header's length (2 bytes in version 1, 4 in 2)


def _stored_member(data: bytes, zf: zipfile.ZipFile, member: str) -> np.ndarray | None:
    """The numeric array of an uncompressed .npy member, read in place from ``data``; None for any other case.

    ``numpy.savez`` stores its members uncompressed, so the array's bytes are a slice of the
    file: they are checked against the member's CRC-32 and viewed, not copied twice through
    zipfile's and numpy's reads (a read-only array over ``data``). Anything out of the
    ordinary (compressed or encrypted, a header that does not check out, a CRC that does not
    match, non-numeric values, a declared size the member does not hold) returns None, and
    :func:`_read_member` reads the member, with its messages.
    """
    from numpy.lib import format as npy

    info = zf.getinfo(member)
    if info.compress_type != zipfile.ZIP_STORED or info.flag_bits & 0x1 or info.compress_size != info.file_size:
        return None
    at = info.header_offset
    if at < 0 or at + _LOCAL_HEADER.size > len(data):
        return None
    signature, name_len, extra_len = _LOCAL_HEADER.unpack_from(data, at)
    start = at + _LOCAL_HEADER.size + name_len + extra_len
    end = start + info.file_size
    if signature != b"PK\x03\x04" or end > len(data) or info.file_size < _NPY_PREFIX:
        return None
    # The member's own header must name it, as zipfile requires before it reads a member.
    name = data[at + _LOCAL_HEADER.size:at + _LOCAL_HEADER.size + name_len]
    if name.decode("utf-8" if info.flag_bits & 0x800 else "cp437", "replace") != info.orig_filename:
        return None
    view = memoryview(data)[start:end]
    if zlib.crc32(view) != info.CRC:
        return None
    try:
        version = npy.read_magic(io.BytesIO(view[:_NPY_PREFIX]))
        if version == (1, 0):
            prefix, (length,) = 10, struct.unpack_from("<H", view, 8)
        elif version == (2, 0):
            prefix, (length,) = 12, struct.unpack_from("<I", view, 8)
        else:
            return None
        head = io.BytesIO(view[:prefix + length])  # the header alone is copied
        npy.read_magic(head)
        read_header = npy.read_array_header_1_0 if version == (1, 0) else npy.read_array_header_2_0
        shape, fortran, dtype = read_header(head)
    except ValueError:
        return None
    if dtype.kind not in "biuf" or dtype.hasobject or any(d < 0 for d in shape):
        return None  # a negative extent is refused by the reading below
    offset, count = head.tell(), math.prod(shape)
    if offset + count * dtype.itemsize > len(view):
        return None
    # numpy.savez's members start at odd offsets (its zip64 extra field), so the view is often not
    # aligned to 8 bytes: numpy computes on such arrays exactly, and a copy would cost what was saved.
    array = np.frombuffer(view, dtype=dtype, count=count, offset=offset)
    return array.reshape(shape[::-1]).transpose() if fortran else array.reshape(shape)


def _read_member(zf: zipfile.ZipFile, member: str, name: str, bad, numeric: bool) -> np.ndarray:
    """The array in one .npy member, its header checked before anything is allocated.

    numpy allocates the array its header declares before reading the data, so a header that
    claims more than the member holds (or than the limit) is refused here, not by a MemoryError.
    """
    from numpy.lib import format as npy

    size = zf.getinfo(member).file_size
    with zf.open(member) as f:
        try:
            version = npy.read_magic(f)
            read_header = npy.read_array_header_1_0 if version == (1, 0) else npy.read_array_header_2_0
            shape, _, dtype = read_header(f)
        except ValueError:
            raise bad(f"array '{name}' is not a numpy array (.npy)", _NPZ_HINT) from None
        if numeric and dtype.kind == "c":
            raise bad(f"array '{name}' holds complex numbers ({dtype}); signals are real",
                      "save the real part (numpy.real) if the imaginary parts are meant to be zero")
        if numeric and dtype.kind not in "biuf":
            raise bad(f"array '{name}' holds {dtype} values, not numbers")
        if dtype.hasobject:
            raise bad(f"array '{name}' holds Python objects, which are not read (they would need pickle)")
        if any(d < 0 for d in shape):
            raise bad(f"array '{name}' declares shape {shape}, with a negative extent: the file is damaged")
        nbytes = math.prod(shape) * dtype.itemsize
        if nbytes > size:
            raise bad(f"array '{name}' declares shape {shape} of {dtype} ({nbytes:,} bytes), but its member"
                      f" has {size:,} bytes: the file is damaged")
    with zf.open(member) as f:
        return npy.read_array(f, allow_pickle=False)


def _lines(text: str, block: int = 1 << 20) -> Iterator[str]:
    """The lines of ``text`` with their "\\n", for csv.reader: a block at a time, never the whole text copied.

    (``io.StringIO(text)`` would hold the text again at four bytes a character.)
    """
    start = 0
    while start < len(text):
        end = text.find("\n", start + block)
        end = len(text) if end < 0 else end + 1
        yield from io.StringIO(text[start:end])
        start = end


def _plain(text: str) -> str:
    """``text`` if it is ASCII without underscores, else a ValueError: int() and float() also read
    '1_0' and other scripts' digits, which a number in a trace file is not written with."""
    if "_" in text or not text.isascii():
        raise ValueError(text)
    return text


def _field(text: str, width: int = 40) -> str:
    """A CSV field quoted for a message, cut if it is long."""
    return repr(text) if len(text) <= width else repr(text[:width]) + f"... ({len(text):,} characters)"


class _CsvRows:
    """The rows of a CSV file of signals, read a block of whole lines at a time, then checked as a whole.

    A block in the plain form (:mod:`hypercheck.csvblocks`) is split with numpy; any other block
    is read row by row with the ``csv`` module, which gives the same rows or words the error,
    at the first offending row in file order. Once a block holds a quote (a quoted field may
    hold a line break, and so run into the next block), the rest of the file is read row by row.
    Only compact arrays are kept: the trace number and the step of each row, and its values.
    Duplicates, gaps and uneven lengths are found once all rows are in, with numpy.
    """

    def __init__(self, path: str, columns: tuple[str, ...], kind: str):
        self.path, self.columns, self.kind = path, tuple(columns), kind
        self.index: dict[str, int] = {}  # trace label -> its number, in order of first appearance
        self.parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (trace, step, values) per piece
        # Where each piece starts: its first row, its first line, and its rows' lines where they
        # are not consecutive (a piece read row by row skips blank lines, and a field may span lines).
        self.starts: list[tuple[int, int, np.ndarray | None]] = []
        self.rows = 0
        # A trace has one more state than inputs, so the last row of a plan file (states and inputs,
        # as synth --out writes it) has blank inputs: read as inputs, such a row is the end of its trace.
        self.blank_end: dict[str, tuple[int, int, str]] = {}

    def fail(self, message: str, line: int | None = None, hint: str | None = None) -> DataFileError:
        return DataFileError(self.path, message, line, hint,
                             quote=_quote_at(self.path, line) if line else None)

    def read(self, blocks: Iterator[bytes]) -> SignalSet:
        from itertools import chain

        from .csvblocks import scan

        first = next(blocks, b"")
        if first.startswith(_BOM):
            first = first[len(_BOM):]
        if not first.isascii():  # a binary file is told so before anything about its header
            _decode(self.path, first, self.kind)
        end = first.find(b"\n") + 1 or len(first)
        head, rest = first[:end], first[end:]
        if b'"' in head or b"\r" in head.replace(b"\r\n", b""):  # the header may run past its line
            return self._by_rows(chain([first], blocks), 1, header=True)
        try:
            self._header(next(csv.reader([_decode(self.path, head, self.kind)]), []))
        except csv.Error as e:  # a header over csv's field limit
            raise self.fail(f"the {self.kind} file is not valid CSV: {e}", 1) from None
        line = 2  # the number of the next line
        for blk in chain([rest] if rest else [], blocks):
            if b'"' in blk:
                return self._by_rows(chain([blk], blocks), line, header=False)
            plain = blk.replace(b"\r\n", b"\n") if b"\r" in blk else blk
            got = scan(plain if plain.endswith(b"\n") else plain + b"\n", len(self.header), self.pos["trace"],
                       self.pos["t"], self.vpos)
            if got is None:
                text = _decode(self.path, blk, self.kind, line)
                self._rows(csv.reader(_lines(text)), line)
                line += text.count("\n")
            else:
                self._fast(got, line)
                line += len(got.steps)
        return self._finish()

    def _header(self, first: list[str]) -> None:
        if not first or not any(c.strip() for c in first):
            raise self.fail(f"the {self.kind} file is empty")
        header = [c.strip() for c in first]
        need = [*LABEL_COLUMNS, *self.columns]
        twice = [c for c in need if header.count(c) > 1]  # which of them would be read is a guess
        if twice:
            raise self.fail(f"column(s) {', '.join(twice)} appear more than once in the header", 1)
        missing = [c for c in need if c not in header]
        if missing:
            raise self.fail(f"missing column(s) {', '.join(missing)}", 1, f"the header must name: {', '.join(need)}")
        self.header = header
        self.pos = {c: header.index(c) for c in need}
        self.vpos = [self.pos[c] for c in self.columns]

    def _by_rows(self, blocks: Iterator[bytes], line: int, header: bool) -> SignalSet:
        """The rest of the file, from line ``line``, row by row (its header too, if ``header``)."""
        def lines() -> Iterator[str]:
            at = line
            for blk in blocks:
                text = _decode(self.path, blk, self.kind, at)
                at += text.count("\n")
                yield from _lines(text)

        reader = csv.reader(lines())
        if header:
            try:
                self._header(next(reader, []))
            except csv.Error as e:
                raise self.fail(f"the {self.kind} file is not valid CSV: {e}", reader.line_num or None) from None
        self._rows(reader, line)
        return self._finish()

    def _fast(self, got, line: int) -> None:
        numbers = []
        for r, tid in enumerate(got.labels):
            if tid not in self.index:
                if fault := _label_fault(tid):
                    raise self.fail(fault, line + int(np.flatnonzero(got.label_of == r)[0]))
                self.index[tid] = len(self.index)
            numbers.append(self.index[tid])
        trace = np.asarray(numbers, dtype=np.intc)[got.label_of]
        self.starts.append((self.rows, line, None))
        self.parts.append((trace, got.steps, got.values))
        self.rows += len(trace)

    def _rows(self, reader, line: int) -> None:
        """The rows ``reader`` gives, its first line numbered ``line``."""
        from array import array

        path, kind, columns, header, pos, vpos = self.path, self.kind, self.columns, self.header, self.pos, self.vpos
        index, blank_end = self.index, self.blank_end
        base = line - 1
        # A 1 GiB file has fewer than 2^31 rows and traces: their numbers fit in 32 bits.
        trace_of, step_of, line_of = array("i"), array("q"), array("i")
        vals = array("d")
        try:
            for row in reader:
                lineno = base + reader.line_num
                if not row or all(not c.strip() for c in row):
                    continue
                if len(row) < len(header):
                    raise self.fail(f"row has {len(row)} fields but the header has {len(header)}", lineno)
                tid = row[pos["trace"]].strip()
                try:
                    t = int(_plain(row[pos["t"]]))
                except ValueError:
                    raise self.fail(f"time step {_field(row[pos['t']])} is not a whole number", lineno) from None
                if kind == "inputs" and all(not row[k].strip() for k in vpos):
                    blank_end.setdefault(tid, (t, lineno, columns[0]))
                    continue
                for c, k in zip(columns, vpos):
                    try:
                        v = float(_plain(row[k]))
                    except ValueError:
                        raise self.fail(f"value {_field(row[k])} of column '{c}' is not a number", lineno) from None
                    if not math.isfinite(v):
                        raise self.fail(f"value {_field(row[k].strip())} of column '{c}' is not finite", lineno)
                    vals.append(v)
                if tid not in index and (fault := _label_fault(tid)):
                    raise self.fail(fault, lineno)
                trace_of.append(index.setdefault(tid, len(index)))
                step_of.append(t)
                line_of.append(lineno)
        except csv.Error as e:  # a field over csv's size limit, a NUL byte: not a CSV file of signals
            raise self.fail(f"the {kind} file is not valid CSV: {e}", (base + reader.line_num) or None) from None
        except OverflowError:  # a time step past 2^63
            raise self.fail("a time step is too large (steps must run 0, 1, 2, ...)", base + reader.line_num) from None
        if trace_of:
            self.starts.append((self.rows, line, np.frombuffer(line_of, dtype=np.intc)))
            self.parts.append((np.frombuffer(trace_of, dtype=np.intc), np.frombuffer(step_of, dtype=np.int64),
                               np.frombuffer(vals, dtype=float).reshape(len(trace_of), len(columns))))
            self.rows += len(trace_of)

    def _line(self, row: int) -> int:
        """The line of row ``row`` (in file order)."""
        from bisect import bisect_right

        first, line, lines = self.starts[bisect_right([s[0] for s in self.starts], row) - 1]
        return int(lines[row - first]) if lines is not None else line + row - first

    def _finish(self) -> SignalSet:
        index, columns, path = self.index, self.columns, self.path
        if not index:
            raise self.fail(f"the {self.kind} file has a header but no rows")
        order = list(index)
        if len(self.parts) == 1:
            tr, st, values = self.parts[0]
        else:
            tr, st, values = (np.concatenate([p[k] for p in self.parts]) for k in range(3))
        self.parts = []
        # Rows sorted by trace, then step; among equal keys in file order (a stable sort). A file of
        # one trace after another, each in order, is sorted already: no copy.
        later = (tr[1:] > tr[:-1]) | ((tr[1:] == tr[:-1]) & (st[1:] > st[:-1]))
        if later.all():
            by = None
        else:
            by = np.lexsort((st, tr))
            tr, st, values = tr[by], st[by], values[by]
        del later

        def row(i) -> int:  # the file row of sorted row i
            return int(i if by is None else by[i])

        same = (tr[1:] == tr[:-1]) & (st[1:] == st[:-1])
        if same.any():  # the earliest row that repeats a step, as a reading in file order meets it
            at = np.flatnonzero(same) + 1
            i = int(at[np.argmin(by[at])]) if by is not None else int(at[0])
            raise self.fail(f"trace {order[tr[i]]} has time step {st[i]} twice", self._line(row(i)))
        del same
        starts = np.flatnonzero(np.r_[True, tr[1:] != tr[:-1]])  # where each trace's rows begin
        lengths = np.diff(np.r_[starts, len(tr)])
        for tid, (t, lineno, c) in self.blank_end.items():
            if tid in index and st[starts[index[tid]] + lengths[index[tid]] - 1] > t:
                # blank inputs before the end: not a plan's last row
                raise self.fail(f"value '' of column '{c}' is not a number", lineno)
        # The steps run 0, 1, 2, ... within each trace.
        off = st != np.arange(len(tr)) - np.repeat(starts, lengths)
        if off.any():
            i = int(np.flatnonzero(off)[0])  # the first trace (in order of appearance) with a gap, at its first
            expected = i - int(starts[tr[i]])
            raise self.fail(f"trace {order[tr[i]]} is missing time step {expected} (steps must run 0, 1, 2, ...)",
                            self._line(row(i)))
        del off
        if (lengths != lengths[0]).any():
            desc = ", ".join(f"{order[k]}: {lengths[k]}" for k in range(min(5, len(order))))
            odd = int(np.flatnonzero(lengths != lengths[0])[0])
            raise self.fail(f"traces have different lengths ({desc})", self._line(row(starts[odd] + lengths[odd] - 1)))
        return SignalSet(tuple(order), columns, values.reshape(len(order), -1, len(columns)), path)


class OutputFileError(UsageError):
    """A file that cannot be written where the command was told to write it; rendered with its path."""

    def __init__(self, path: str | Path, message: str, hint: str | None = None):
        super().__init__(message, None, hint)
        self.path = str(path)

    def render(self, path: str = "", source: str | None = None) -> str:  # noqa: ARG002 - own path
        return super().render(self.path, None)


def check_destination(path: str | Path, what: str = "output") -> None:
    """Nothing if a file can be written at ``path``; else raises :class:`OutputFileError` saying why.

    Run before the work whose result goes there, so that a typo in ``--out`` costs no solve.
    A directory, a missing or unwritable directory are refused; the directory is tried for real
    (a temporary file is made and removed), so a read-only file system or missing permission is
    found whoever runs it.  An existing device or FIFO (``/dev/null``) is written in place.
    """
    p = Path(path)
    try:
        st = os.stat(p)
    except (FileNotFoundError, NotADirectoryError):
        st = None
    except OSError as e:
        raise OutputFileError(p, f"cannot write the {what} file: {e.strerror or e}") from None
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise OutputFileError(p, f"cannot write the {what} file: it is a directory",
                              "give the path of a file (in that directory or elsewhere), not of a directory")
    if st is not None and not stat.S_ISREG(st.st_mode):
        return  # a device or a FIFO: written in place (see replacing)
    target = _target(p)
    parent = target.parent
    if not parent.is_dir():
        first = next(d for d in [*reversed(parent.parents), parent] if not d.is_dir())  # from the root down
        if first.exists():
            raise OutputFileError(p, f"cannot write the {what} file: {first} is not a directory")
        raise OutputFileError(p, f"cannot write the {what} file: directory {first} does not exist")
    if st is not None and not os.access(target, os.W_OK):
        raise OutputFileError(p, f"cannot write the {what} file: it is read-only")
    try:
        fd, probe = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".probe", dir=parent)
    except OSError as e:
        raise OutputFileError(p, f"cannot write the {what} file: cannot create a file in {parent}:"
                                 f" {e.strerror or e}") from None
    os.close(fd)
    os.unlink(probe)


def _target(path: Path) -> Path:
    """The file a write to ``path`` changes: symbolic links followed, as ``open`` follows them."""
    return Path(os.path.realpath(path))


@contextlib.contextmanager
def replacing(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` (same suffix) to write to; it replaces ``path`` when the block ends.

    The file appears whole or not at all: an interrupted or failed write leaves ``path``
    as it was and removes the temporary file (``os.replace`` is atomic on one file system).
    A symbolic link is followed: the file it points to is replaced, not the link.  A path that
    exists and is not a regular file (``/dev/null``, a FIFO) is written in place: replacing
    would put a regular file where the device was.  An OSError (a full disk, ``/dev/full``,
    a missing directory) becomes an :class:`OutputFileError` naming the path.
    """
    given = Path(path)
    path = _target(given)
    try:
        special = path.exists() and not path.is_file() and not path.is_dir()
    except OSError:
        special = False
    if special:
        try:
            yield path
        except OSError as e:
            raise OutputFileError(given, f"cannot write the file: {e.strerror or e}") from None
        return
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix or ".tmp", dir=path.parent)
    except OSError as e:
        raise OutputFileError(given, f"cannot write the file: {e.strerror or e}") from None
    os.close(fd)
    try:
        yield Path(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # the permissions of a file opened for writing, not mkstemp's 0600
        os.replace(tmp, path)
    except BaseException as e:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(e, OSError):
            raise OutputFileError(given, f"cannot write the file: {e.strerror or e}") from None
        raise


def write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` as UTF-8, atomically (:func:`replacing`)."""
    with replacing(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_signals(path: str | Path, sig: SignalSet, extra: SignalSet | None = None) -> None:
    """Write ``sig`` (and optionally ``extra`` columns, e.g. inputs, padded with blanks) as CSV or .npz.

    The file is written atomically: it appears whole or not at all.
    """
    path = Path(path)
    if path.suffix == ".npz":
        arrays: dict[str, Any] = {"traces": sig.values, "ids": np.array(sig.ids)}  # savez's **kwds (its stub types them as allow_pickle's bool)
        if extra is not None:
            arrays["inputs"] = extra.values
        with replacing(path) as tmp:
            np.savez(tmp, **arrays)
        return
    with replacing(path) as tmp, open(tmp, "wb") as f:
        for block in _csv_blocks(sig, extra):
            f.write(block)


def format_csv(sig: SignalSet, extra: SignalSet | None = None) -> str:
    """``sig`` (and ``extra``'s columns, blank where it is shorter) as CSV text."""
    return b"".join(_csv_blocks(sig, extra)).decode("utf-8")


def _csv_field(text: str) -> bytes:
    """``text`` as one CSV field, quoted as ``csv.writer`` quotes it (a comma, a quote, a line break)."""
    if not text:
        return b""  # csv.writer writes a lone empty field as "", but an empty field among others as nothing
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([text])
    return buf.getvalue()[:-1].encode("utf-8")


def _csv_blocks(sig: SignalSet, extra: SignalSet | None = None, rows: int = 1 << 16) -> Iterator[bytes]:
    """The CSV of :func:`format_csv`, a block of at most ``rows`` lines at a time: a trace's label, its
    step and its values (as ``repr`` writes them) on each line, the traces one after another."""
    from .csvblocks import float_text, int_text, join_rows

    cols = list(sig.columns) + (list(extra.columns) if extra is not None else [])
    yield b",".join(_csv_field(c) for c in [*LABEL_COLUMNS, *cols]) + b"\n"
    T = sig.values.shape[1]
    for i, tid in enumerate(sig.ids):
        label = _csv_field(tid)
        for start in range(0, T, rows):
            stop = min(T, start + rows)
            fields = [np.full(stop - start, label, dtype=f"S{max(1, len(label))}"), int_text(np.arange(start, stop))]
            fields += [float_text(sig.values[i, start:stop, c]) for c in range(len(sig.columns))]
            if extra is not None:
                have = max(0, min(stop, extra.values.shape[1]) - start)  # the inputs end a step before the states
                blank = np.zeros(stop - start - have, dtype="S1")
                fields += [np.concatenate([float_text(extra.values[i, start:start + have, c]), blank])
                           for c in range(len(extra.columns))]
            yield join_rows(fields)
