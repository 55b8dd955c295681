"""Blocks of CSV rows read and written with numpy: read exactly as ``csv.reader``, ``int`` and
``float`` read them, written as ``repr`` writes the numbers.

:mod:`hypercheck.traceio` reads a CSV file a block of whole lines at a time. Most blocks are in a
plain form: ASCII with no quote, no whitespace but the line ends, no underscore, and every line
with exactly the header's number of fields. :func:`scan` splits such a block with whole-array
operations, some ten times faster than the ``csv`` module row by row. For any other block it
returns None, and the caller reads the block row by row, which also words the errors. So a
block scanned here gives what the row-by-row reading gives, or nothing:

- A field is the bytes between two separators, as ``csv.reader`` splits a line without quotes.
- A time step is digits only (``int`` would also take a sign: such a block is read row by row),
  at most 18 of them, so it fits in 64 bits.
- A value in the form ``[+-]digits[.digits]`` with at most 15 digits is ``M / 10**k`` for the
  integer ``M`` of its digits and ``k`` of them after the point. Both are exact doubles, so the
  division, rounded once, is the correctly rounded value that ``float`` gives (Clinger's fast
  path). With 16 to 18 digits (``repr`` writes 17), the division is done in long double where
  it has 64 significant bits or more, and the quotient rounded to a double is kept unless it sat
  on a midpoint between two doubles, the one case where rounding twice can differ from rounding
  once. Any other value is read by numpy's cast from bytes, which calls Python's ``float``.
- A value that is not finite, an empty field, or one that does not read: None, so that the row
  by row reading says which row and why.

:func:`join_rows` writes rows the other way: fields of bytes, made whole-array (:func:`int_text`,
:func:`float_text`), joined into the bytes of CSV lines.

Nothing here knows a file's path or its kind; this module imports nothing of the package.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

# The bytes of a block in the plain form: printable ASCII but the space, the quote and the
# underscore (int and float read '1_0' as 10, which a trace file's number is not written as),
# and the line feed. A carriage return, a tab or a byte of a multi-byte character sends the
# block to the row-by-row reading.
_PLAIN_BYTES = bytes(c for c in range(0x21, 0x7F) if c not in b'"_') + b"\n"
_COMMA, _NEWLINE = ord(","), ord("\n")
_ZERO, _NINE, _DOT, _MINUS, _PLUS = ord("0"), ord("9"), ord("."), ord("-"), ord("+")
_PAD = 64  # the widest field sliced; a wider number or step is read row by row
_MAX_STEP_DIGITS = 18  # 10^18 - 1 < 2^63
_MAX_EXACT_DIGITS = 15  # 10^15 - 1 < 2^53: the integer of the digits is an exact double
_POW10 = np.array([float(10**i) for i in range(_MAX_EXACT_DIGITS + 1)])  # exact doubles
# Up to 18 digits (the integer below 2^63) with at most 27 after the point (5^27 < 2^63): in a
# floating type of 64 or more significant bits, both are exact. x87's extended double has 64;
# where long double is the double itself (Windows, macOS on arm), such values go to float.
_MAX_WIDE_DIGITS = 18
_WIDE = np.finfo(np.longdouble).nmant >= 63
_POW10_WIDE = np.array([10**i for i in range(28)], dtype=np.longdouble) if _WIDE else None


@dataclass(frozen=True)
class Block:
    """The rows of a block: ``labels[label_of[r]]``, ``steps[r]`` and ``values[r]`` are row ``r``'s."""

    labels: tuple[str, ...]  # the distinct labels, in the order the block first gives them
    label_of: np.ndarray  # intc, one per row
    steps: np.ndarray  # int64
    values: np.ndarray  # float64, (rows, len(value_fields))


def scan(block: bytes, fields: int, label: int, step: int, value_fields: Sequence[int]) -> Block | None:
    """The rows of ``block`` (whole lines, each ended by a line feed), or None if it is not in the plain form.

    ``fields`` is the header's number of fields; ``label``, ``step`` and ``value_fields`` are the
    positions of the trace label, the time step and the values read. Other fields may hold
    anything plain, and may be empty.
    """
    if not block or block[-1] != _NEWLINE or fields < 1:
        return None
    if block.translate(None, _PLAIN_BYTES):  # a byte outside the plain form
        return None
    b = np.frombuffer(block, dtype=np.uint8)
    sep = np.flatnonzero((b == _COMMA) | (b == _NEWLINE))
    rows, rest = divmod(len(sep), fields)
    if rest:
        return None
    ends = sep.reshape(rows, fields)
    b = np.concatenate([b, np.zeros(_PAD, np.uint8)])  # so that every field's widest slice is in bounds
    kinds = b[ends]
    # Every line has exactly ``fields`` fields: its last separator is its line feed, the others commas.
    if not (kinds[:, -1] == _NEWLINE).all() or not (kinds[:, :-1] == _COMMA).all():
        return None
    starts = np.empty_like(ends)
    starts.reshape(-1)[0] = 0
    starts.reshape(-1)[1:] = sep[:-1] + 1
    widths = ends - starts
    if (widths[:, [step, *value_fields]] == 0).any():
        return None

    g = _columns(b, starts[:, step], widths[:, step])
    steps = None if g is None else _digits(g, widths[:, step])
    if steps is None:
        return None

    values = np.empty((rows, len(value_fields)))
    for j, k in enumerate(value_fields):
        g = _columns(b, starts[:, k], widths[:, k])
        col = None if g is None else _numbers(g, widths[:, k])
        if col is None:
            return None
        values[:, j] = col

    labels, label_of = _labels(b, starts[:, label], widths[:, label])
    return Block(labels, label_of, steps, values)


def _columns(b: np.ndarray, starts: np.ndarray, widths: np.ndarray) -> np.ndarray | None:
    """The fields' bytes column by column, ``(widest, rows)``: row ``j`` holds each field's ``j``-th byte
    (past a field's end, whatever follows it; compare with ``widths``). None past :data:`_PAD` bytes.

    Column by column, so that the passes below over one byte place read contiguous memory."""
    w = int(widths.max()) if len(widths) else 0
    if w > _PAD:
        return None
    if w == 0:
        return np.zeros((0, len(starts)), np.uint8)
    return np.ascontiguousarray(np.lib.stride_tricks.sliding_window_view(b, w)[starts].T)


def _digits(g: np.ndarray, widths: np.ndarray) -> np.ndarray | None:
    """Fields of digits alone as int64 (Horner's rule, a byte place at a time), or None."""
    if len(g) > _MAX_STEP_DIGITS:
        return None
    v = np.zeros(g.shape[1], dtype=np.int64)
    for j, c in enumerate(g):
        inside = j < widths
        d = c - np.uint8(_ZERO)  # wraps past 9 for a byte below '0'
        if ((d > 9) & inside).any():
            return None
        np.multiply(v, 10, out=v, where=inside)
        v += np.where(inside, d, 0)
    return v


def _numbers(g: np.ndarray, widths: np.ndarray) -> np.ndarray | None:
    """Fields as float64, each as ``float`` reads it; None if one does not read or is not finite."""
    w, rows = g.shape
    m = np.zeros(rows, dtype=np.int64)  # the integer of the digits: exact up to 18 of them
    after = np.zeros(rows, dtype=np.int64)  # digits after the point
    ndig = np.zeros(rows, dtype=np.int64)
    dots = np.zeros(rows, dtype=np.int64)
    seen = np.zeros(rows, dtype=bool)
    negative = g[0] == _MINUS
    form = np.ones(rows, dtype=bool)  # an optional sign first, then digits and points alone
    for j, c in enumerate(g):
        inside = j < widths
        d = c - np.uint8(_ZERO)
        digit = (d <= 9) & inside
        np.multiply(m, 10, out=m, where=digit)
        m += np.where(digit, d, 0)
        ndig += digit
        after += digit & seen
        dot = (c == _DOT) & inside
        seen |= dot
        dots += dot
        ok = digit | dot | ~inside
        form &= (ok | negative | (c == _PLUS)) if j == 0 else ok
    form &= (dots <= 1) & (ndig >= 1)
    exact = form & (ndig <= _MAX_EXACT_DIGITS)
    v = m / _POW10[np.minimum(after, _MAX_EXACT_DIGITS)]  # Clinger: both exact, one rounding
    done = exact
    if _WIDE and not exact.all():
        long = form & ~exact & (ndig <= _MAX_WIDE_DIGITS)
        if long.any():
            q = m[long].astype(np.longdouble) / _POW10_WIDE[after[long]]
            d = q.astype(np.float64)
            # q is the quotient rounded once to 64 bits or more; rounding it to 53 is the correct
            # rounding of the quotient unless q is a midpoint between two doubles (then the quotient
            # may have been on either side of it): those are left to float.
            half = np.abs(q - d.astype(np.longdouble)) * 2
            ulp = np.spacing(np.abs(d)).astype(np.longdouble)
            sure = (half != ulp) & (half * 2 != ulp)
            v[long] = d
            done = done.copy()
            done[np.flatnonzero(long)[sure]] = True
    out = np.where(negative, -v, v)
    if not done.all():
        rest = g[:, ~done].T.copy()
        rest[np.arange(w) >= widths[~done, None]] = 0
        try:
            out[~done] = rest.view(f"S{w}").reshape(-1).astype(np.float64)
        except (ValueError, OverflowError):
            return None
    if not np.isfinite(out).all():
        return None
    return out


def _labels(b: np.ndarray, starts: np.ndarray, widths: np.ndarray) -> tuple[tuple[str, ...], np.ndarray]:
    """The distinct labels in order of first appearance, and each row's number among them."""
    w = int(widths.max())
    if w == 0:  # every label empty
        return ("",), np.zeros(len(starts), dtype=np.intc)
    if w > _PAD:  # labels longer than the padding: one at a time
        return _order(np.array([bytes(b[s:s + n]) for s, n in zip(starts, widths)]))
    g = np.lib.stride_tricks.sliding_window_view(b, w)[starts]
    g[np.arange(w) >= widths[:, None]] = 0
    if (g == g[0]).all():
        return (bytes(g[0][: widths[0]]).decode("ascii"),), np.zeros(len(g), dtype=np.intc)
    return _order(np.ascontiguousarray(g).view(f"S{w}").reshape(-1))  # NUL padding: labels hold no NUL


def _order(keys: np.ndarray) -> tuple[tuple[str, ...], np.ndarray]:
    uniq, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return (tuple(uniq[i].decode("ascii") for i in order), rank[inverse.reshape(-1)].astype(np.intc))


# -- writing ----------------------------------------------------------------------------------------

def int_text(a: np.ndarray) -> np.ndarray:
    """The decimal digits of non-negative integers, ``(len(a), digits)`` bytes, NUL before the first digit."""
    a = np.asarray(a, dtype=np.int64)
    width = len(str(int(a.max()))) if len(a) else 1
    power = np.array([10**i for i in range(width - 1, -1, -1)], dtype=np.int64)
    out = (a[:, None] // power % 10 + _ZERO).astype(np.uint8)
    out[(a[:, None] < power) & (power > 1)] = 0  # no leading zeros, but 0 itself
    return out


def float_text(a: np.ndarray) -> np.ndarray:
    """``repr`` of each float (the shortest text that reads back as it), as an ``S`` array.

    ``repr`` runs once per distinct value: a robustness signal repeats its values for as long as
    a window's extreme stays in the window."""
    a = np.asarray(a, dtype=np.float64)
    values, inverse = np.unique(a, return_inverse=True)  # one nan; -0.0 and 0.0 together, told apart below
    out = np.array([repr(v) for v in values.tolist()], dtype="S")[inverse.reshape(-1)]
    zero = a == 0
    if zero.any():
        out = out.astype(f"S{max(out.itemsize, 4)}")
        out[zero] = np.where(np.signbit(a[zero]), b"-0.0", b"0.0")
    return out


def join_rows(fields: Sequence[np.ndarray]) -> bytes:
    """The CSV lines of ``fields`` (one entry per row each: an ``S`` array, or rows of bytes NUL-padded),
    joined by commas, each line ended by a line feed. Each entry is a field's CSV text already
    (quoted where it needs to be); none holds a NUL."""
    comma = np.full((len(fields[0]), 1), _COMMA, np.uint8)
    parts = []
    for f in fields:
        f = np.ascontiguousarray(f)
        parts += [f.view(np.uint8).reshape(len(f), -1) if f.dtype.kind == "S" else f, comma]
    parts[-1] = np.full_like(comma, _NEWLINE)
    table = np.concatenate(parts, axis=1)
    return table[table != 0].tobytes()
