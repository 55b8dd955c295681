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
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from .errors import InputDataError, Span


@dataclass(frozen=True)
class SignalSet:
    """Signals of several traces: ``values[i, t, k]`` is column ``columns[k]`` of trace ``ids[i]`` at ``t``."""

    ids: tuple[str, ...]
    columns: tuple[str, ...]
    values: np.ndarray
    source: str | None = None  # the file(s) it was read from, for messages


class DataFileError(InputDataError):
    """A problem in a data file; carries the file's own path and text for rendering."""

    def __init__(self, path: str, message: str, line: int | None = None, hint: str | None = None,
                 text: str | None = None):
        super().__init__(message, Span(line, 1, line, 2) if line else None, hint)
        self.path = path
        self.text = text

    def render(self, path: str = "", source: str | None = None) -> str:  # noqa: ARG002 - own file
        return super().render(self.path, self.text)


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


def read_bounded(path: str | Path, limit: int) -> bytes:
    """The bytes of the regular file at ``path``; raises :class:`UnreadableFile` past ``limit`` bytes, or OSError.

    Opened without blocking, so a FIFO with no writer is refused rather than
    waited on; a device such as /dev/zero is not a regular file; and at most
    ``limit + 1`` bytes are ever read, in case the file grows meanwhile.
    """
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise UnreadableFile("not a regular file")
        if st.st_size > limit:
            raise UnreadableFile(f"it has {st.st_size:,} bytes, more than the limit of {_mib(limit)}")
        data = f.read(limit + 1)
    if len(data) > limit:
        raise UnreadableFile(f"it has more than the limit of {_mib(limit)}")
    return data


def read_signals(path: str | Path, columns: tuple[str, ...], kind: str) -> SignalSet:
    """The signals in a CSV or .npz file, with exactly ``columns`` (in that order)."""
    path = Path(path)
    try:
        data = read_bounded(path, MAX_DATA_BYTES)
        if path.suffix == ".npz":
            return _read_npz(path, data, columns, kind)
        text = data.decode("utf-8").replace("\r\n", "\n").replace("\r", "\n")  # as text mode reads it
    except UnreadableFile as e:
        raise DataFileError(str(path), f"cannot read {kind} file: {e.reason}") from None
    except OSError as e:
        raise DataFileError(str(path), f"cannot read {kind} file: {e.strerror or e}") from None
    except UnicodeDecodeError as e:
        raise DataFileError(str(path), f"cannot read {kind} file: it is not UTF-8 text ({e.reason} at byte"
                                       f" {e.start})") from None
    if path.suffix == ".json":
        return _read_json(str(path), text, columns, kind)
    return _read_csv(str(path), text, columns, kind)


_DOCUMENT = "hypercheck-result/1"
_WHICH = "a .json file must be a document of synth or verify (--out FILE.json, --json) or of simulate (--json)"


def _read_json(path: str, text: str, columns, kind) -> SignalSet:
    """The traces (or inputs) of a result document, labelled by their trace names."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise DataFileError(path, f"the {kind} file is not valid JSON: {e.msg} (column {e.colno})", e.lineno,
                            text=text) from None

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
        raise bad(f"the {command} document holds no traces (only synth, verify and simulate documents do)")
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
        except (TypeError, ValueError):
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
    return SignalSet(tuple(str(t) for t in traces), tuple(columns), values, path)


def _read_npz(path: Path, data: bytes, columns, kind) -> SignalSet:
    # States (traces, and initial states: their first sample, as an x0 CSV's t = 0 rows) are
    # in 'traces'; input sequences in 'inputs'.
    key = "inputs" if kind == "inputs" else "traces"
    try:
        # An .npz is a zip: a small file can hold arrays of any size, so its members are measured first.
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            unpacked = sum(i.file_size for i in zf.infolist())
        if unpacked > MAX_DATA_BYTES:
            raise DataFileError(str(path), f"cannot read {kind} file: its arrays have {unpacked:,} bytes, more than"
                                           f" the limit of {_mib(MAX_DATA_BYTES)}")
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            if key not in z:
                raise DataFileError(str(path), f"the .npz file has no array '{key}' (it has: {', '.join(z.files)})")
            values = np.asarray(z[key], dtype=float)
            if values.ndim == 2:  # one trace
                values = values[None]
            ids = tuple(str(i) for i in z["ids"]) if "ids" in z else tuple(str(i) for i in range(len(values)))
    except (OSError, ValueError, zipfile.BadZipFile) as e:
        raise DataFileError(str(path), f"cannot read {kind} file: {e}") from None
    if values.ndim != 3 or values.shape[2] != len(columns):
        raise DataFileError(str(path), f"array '{key}' has shape {values.shape}; expected (n, T, {len(columns)})"
                            f" for columns {', '.join(columns)}")
    if len(ids) != len(values):
        raise DataFileError(str(path), f"'ids' has {len(ids)} entries but '{key}' has {len(values)} traces")
    if not np.isfinite(values).all():
        i, t, k = (int(v) for v in np.argwhere(~np.isfinite(values))[0])
        raise DataFileError(str(path), f"value {values[i, t, k]} of column '{columns[k]}' (trace {ids[i]}, t={t})"
                            " is not finite")
    return SignalSet(ids, tuple(columns), values, str(path))


def _read_csv(path: str, text: str, columns, kind) -> SignalSet:
    reader = csv.reader(io.StringIO(text))
    try:
        rows = list(reader)
    except csv.Error as e:  # a field over csv's size limit, a NUL byte: not a CSV file of signals
        raise DataFileError(path, f"the {kind} file is not valid CSV: {e}", reader.line_num or None,
                            text=text) from None
    if not rows or not any(c.strip() for c in rows[0]):
        raise DataFileError(path, f"the {kind} file is empty", text=text)
    header = [c.strip() for c in rows[0]]
    need = ["trace", "t", *columns]
    missing = [c for c in need if c not in header]
    if missing:
        raise DataFileError(path, f"missing column(s) {', '.join(missing)}", 1,
                            f"the header must name: {', '.join(need)}", text)
    pos = {c: header.index(c) for c in need}
    data: dict[str, dict[int, list[float]]] = {}
    lines: dict[str, dict[int, int]] = {}
    order: list[str] = []
    # A trace has one more state than inputs, so the last row of a plan file (states and inputs,
    # as synth --out writes it) has blank inputs: read as inputs, such a row is the end of its trace.
    blank_end: dict[str, tuple[int, int, str]] = {}
    for lineno, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) < len(header):
            raise DataFileError(path, f"row has {len(row)} fields but the header has {len(header)}", lineno, text=text)
        tid = row[pos["trace"]].strip()
        try:
            t = int(row[pos["t"]])
        except ValueError:
            raise DataFileError(path, f"time step {row[pos['t']]!r} is not a whole number", lineno, text=text) from None
        if kind == "inputs" and all(not row[pos[c]].strip() for c in columns):
            blank_end.setdefault(tid, (t, lineno, columns[0]))
            continue
        vals = []
        for c in columns:
            try:
                v = float(row[pos[c]])
            except ValueError:
                raise DataFileError(path, f"value {row[pos[c]]!r} of column '{c}' is not a number", lineno,
                                    text=text) from None
            if not math.isfinite(v):
                raise DataFileError(path, f"value {row[pos[c]].strip()!r} of column '{c}' is not finite", lineno,
                                    text=text)
            vals.append(v)
        if tid not in data:
            data[tid] = {}
            order.append(tid)
        if t in data[tid]:
            raise DataFileError(path, f"trace {tid} has time step {t} twice", lineno, text=text)
        data[tid][t] = vals
        lines.setdefault(tid, {})[t] = lineno
    for tid, (t, lineno, c) in blank_end.items():
        if tid in data and any(s > t for s in data[tid]):  # blank inputs before the end: not a plan's last row
            raise DataFileError(path, f"value '' of column '{c}' is not a number", lineno, text=text)
    if not order:
        raise DataFileError(path, f"the {kind} file has a header but no rows", text=text)
    lengths = {}
    for tid in order:
        steps = sorted(data[tid])
        if steps != list(range(len(steps))):
            gap = next(i for i, s in enumerate(steps) if s != i)
            after = lines[tid][steps[gap]]  # the first row past the gap
            raise DataFileError(path, f"trace {tid} is missing time step {gap} (steps must run 0, 1, 2, ...)",
                                after, text=text)
        lengths[tid] = len(steps)
    if len(set(lengths.values())) > 1:
        desc = ", ".join(f"{k}: {v}" for k, v in list(lengths.items())[:5])
        odd = next(k for k in order if lengths[k] != lengths[order[0]])
        last = lines[odd][lengths[odd] - 1]
        raise DataFileError(path, f"traces have different lengths ({desc})", last, text=text)
    values = np.array([[data[tid][t] for t in range(lengths[tid])] for tid in order], dtype=float)
    return SignalSet(tuple(order), tuple(columns), values.reshape(len(order), -1, len(columns)), path)


@contextlib.contextmanager
def replacing(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` (same suffix) to write to; it replaces ``path`` when the block ends.

    The file appears whole or not at all: an interrupted or failed write leaves ``path``
    as it was and removes the temporary file (``os.replace`` is atomic on one file system).
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix or ".tmp", dir=path.parent or ".")
    os.close(fd)
    try:
        yield Path(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # the permissions of a file opened for writing, not mkstemp's 0600
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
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
        arrays = {"traces": sig.values, "ids": np.array(sig.ids)}
        if extra is not None:
            arrays["inputs"] = extra.values
        with replacing(path) as tmp:
            np.savez(tmp, **arrays)
        return
    write_text(path, format_csv(sig, extra))


def format_csv(sig: SignalSet, extra: SignalSet | None = None) -> str:
    """``sig`` (and ``extra``'s columns, blank where it is shorter) as CSV text."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    cols = list(sig.columns) + (list(extra.columns) if extra is not None else [])
    w.writerow(["trace", "t", *cols])
    for i, tid in enumerate(sig.ids):
        for t in range(sig.values.shape[1]):
            row = [tid, t, *(repr(float(v)) for v in sig.values[i, t])]
            if extra is not None:
                if t < extra.values.shape[1]:
                    row += [repr(float(v)) for v in extra.values[i, t]]
                else:
                    row += [""] * len(extra.columns)
            w.writerow(row)
    return buf.getvalue()
