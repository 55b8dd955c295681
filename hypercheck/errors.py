"""The project's one error family, and compiler-style rendering of it."""

from __future__ import annotations

import re
import unicodedata
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Span:
    """A source range: 1-based line and column of its first and last character."""

    line: int
    column: int
    end_line: int
    end_column: int  # exclusive, as lark reports it

    @staticmethod
    def of(meta) -> "Span | None":
        """The span of a lark ``meta`` or token, or None if it has no position."""
        line = getattr(meta, "line", None)
        if line is None:
            return None
        return Span(line, meta.column, meta.end_line or line, meta.end_column or meta.column + 1)


# Columns of a source line an error echoes, and characters of a message it prints: a spec on one
# 10 MB line (or a message quoting a huge expression) must not echo megabytes to the terminal.
ECHO_COLUMNS = 100
MAX_MESSAGE = 500
_CUT = "..."


_CONTROL = re.compile("[\x00-\x1f\x7f-\x9f]")


def printable(line: str) -> str:
    """A quoted source line with its control characters (an escape sequence, a form feed) as U+FFFD.

    One column each, so a caret keeps its place, and the line cannot drive the terminal. So are
    its format characters (Unicode category Cf: a right-to-left override, a zero-width space),
    which would reorder or hide the text around them.
    """
    out = _CONTROL.sub("\ufffd", line)
    if out.isascii():
        return out
    return "".join("\ufffd" if unicodedata.category(c) == "Cf" else c for c in out)


def _window(text: str, caret: int, width: int) -> tuple[str, int, int]:
    """``text`` cut to at most :data:`ECHO_COLUMNS` columns around the 0-based ``caret`` (each cut end marked
    with "..."), the caret's column in what is kept and the underline's width, clipped to it."""
    if len(text) <= ECHO_COLUMNS:
        return text, caret, width
    start = max(0, caret - ECHO_COLUMNS // 3)
    end = min(len(text), start + ECHO_COLUMNS)
    start = max(0, end - ECHO_COLUMNS)
    head = _CUT if start > 0 else ""
    tail = _CUT if end < len(text) else ""
    width = max(1, min(width, end - caret))
    return head + text[start:end] + tail, len(head) + caret - start, width


def _shorten(message: str) -> str:
    """``message``, its middle cut out past :data:`MAX_MESSAGE` characters."""
    if len(message) <= MAX_MESSAGE:
        return message
    keep = (MAX_MESSAGE - len(_CUT)) // 2
    return message[:keep] + _CUT + message[-keep:]


class HypercheckError(Exception):
    """Base class: a message, and where in the spec it applies (if anywhere)."""

    kind = "error"

    def __init__(self, message: str, span: Span | None = None, hint: str | None = None):
        super().__init__(message)
        self.message = message
        self.span = span
        self.hint = hint

    def render(self, path: str = "<spec>", source: str | None = None) -> str:
        """``path:line:col: error: message``, the source line with a caret, and the hint."""
        if self.span is None:
            head = f"{path}: {self.kind}: {_shorten(self.message)}"
            return head + (f"\n  hint: {_shorten(self.hint)}" if self.hint else "")
        sp = self.span
        out = [f"{path}:{sp.line}:{sp.column}: {self.kind}: {_shorten(self.message)}"]
        # Lines as the parser counts them: only "\n" ends a line (not form feeds or U+2028).
        lines = source.split("\n") if source is not None else []
        if 1 <= sp.line <= len(lines):
            text = printable(lines[sp.line - 1].rstrip("\r").expandtabs(1))
            width = 1
            if sp.end_line == sp.line and sp.end_column > sp.column:
                width = sp.end_column - sp.column
            width = max(1, min(width, len(text) - sp.column + 1))
            text, caret, width = _window(text, sp.column - 1, width)
            out.append(f"  {text}")
            out.append("  " + " " * caret + "^" + "~" * (width - 1))
        if self.hint:
            out.append(f"  hint: {_shorten(self.hint)}")
        return "\n".join(out)


class SpecSyntaxError(HypercheckError):
    """The text does not follow the grammar."""


class SpecError(HypercheckError):
    """The text parses but does not make sense (unknown name, bad interval, ...)."""


class SpecErrors(HypercheckError):
    """Several independent spec errors found in one pass, in source order."""

    def __init__(self, errors: list[HypercheckError]):
        # A definition's body is checked at each call: report each mistake once.
        unique: dict = {}
        for e in errors:
            unique.setdefault((e.span, e.message), e)
        errors = sorted(unique.values(), key=lambda e: (e.span.line, e.span.column) if e.span else (0, 0))
        super().__init__(errors[0].message, errors[0].span, errors[0].hint)
        self.errors = errors

    def render(self, path: str = "<spec>", source: str | None = None) -> str:
        parts = [e.render(path, source) for e in self.errors]
        n = len(self.errors)
        if n > 1:
            parts.append(f"{n} errors")
        return "\n".join(parts)


class SpecWarning(HypercheckError):
    """Not an error: something in the spec a user probably wants to know about."""

    kind = "warning"


class InputDataError(HypercheckError):
    """A traces or inputs file that cannot be used with this spec."""


class SimulatorError(HypercheckError):
    """A spec's Python simulator that may not run (no ``--allow-python``), cannot be imported, or returned
    something that is not a trace; located at the spec's ``from "..."``."""


class EncodingError(HypercheckError):
    """A spec the encoder cannot express (e.g. outside the supported fragment)."""


class SolverError(HypercheckError):
    """The solver failed in a way that is not a verdict."""


class UnsupportedSpec(HypercheckError):
    """A valid spec that this command cannot decide (e.g. synth of a forall-prefixed formula)."""


class ClusterLost(HypercheckError):
    """A Dask cluster lost work that has no row to be an error in (a piece of a monitored trace set): exit 3."""


class UsageError(HypercheckError):
    """A value given to a command or to the API that cannot be used (a negative time limit, ...)."""
