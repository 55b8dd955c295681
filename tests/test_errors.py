"""The error renderer: ``path:line:col: error: message``, the source line with a caret, cut to a window."""

from __future__ import annotations

import pytest

from hypercheck import api
from hypercheck.errors import ECHO_COLUMNS, MAX_MESSAGE, HypercheckError, Span, SpecSyntaxError


def _echo(rendered: str) -> tuple[str, str]:
    """The echoed source line and the caret line of a rendering (without their two-space indent)."""
    lines = rendered.split("\n")
    return lines[1][2:], lines[2][2:]


def test_a_short_line_is_echoed_whole_with_the_caret_under_the_column():
    src = "formula exists a. a.x >= @\n"
    text, caret = _echo(HypercheckError("bad", Span(1, 26, 1, 27)).render("f", src))
    assert text == src.rstrip("\n") and caret == " " * 25 + "^"


@pytest.mark.parametrize("column", [1, 40, 500_026, 999_990, 1_000_000])
def test_a_long_line_is_cut_to_a_window_and_the_caret_still_points_at_its_character(column):
    line = "".join("abcdefghijklmnopqrstuvwxyz"[i % 26] for i in range(1_000_000))
    rendered = HypercheckError("bad", Span(1, column, 1, column + 1)).render("f", line)
    text, caret = _echo(rendered)
    assert len(rendered) < 3 * ECHO_COLUMNS
    assert len(text) <= ECHO_COLUMNS + 6 and (text.startswith("...") == (column > ECHO_COLUMNS // 3 + 1))
    assert text.endswith("...") == (column < 1_000_000 - 2 * ECHO_COLUMNS // 3)
    at = caret.index("^")
    assert caret == " " * at + "^" and text[at] == line[column - 1]
    # the characters around the caret are the source's
    assert text[at - 3 if at >= 3 else 0:at + 1] in line[max(0, column - 4):column]


def test_an_underline_is_clipped_to_the_window():
    line = "q" * 10_000
    text, caret = _echo(HypercheckError("bad", Span(1, 5, 1, 10_001)).render("f", line))
    assert caret.startswith(" " * 4 + "^~") and len(caret) <= len(text) - len("...")


def test_a_huge_message_and_hint_are_shortened_in_the_middle():
    e = HypercheckError("unknown name '" + "q" * 100_000 + "'", None, "did you mean '" + "q" * 100_000 + "'?")
    head, hint = e.render("f").split("\n")
    assert len(head) < MAX_MESSAGE + 20 and head.endswith("q'") and "..." in head
    assert len(hint) < MAX_MESSAGE + 20 and hint.endswith("'?")
    assert len(e.message) > 100_000  # the error itself keeps the whole message


def test_a_syntax_error_on_a_ten_megabyte_line_renders_a_few_hundred_characters():
    head = "system s\n state x in [0,1]\n input u in [0,1]\n next x = u\n init x = 0\nend\nhorizon 2\n"
    src = head + "formula exists a. a.x >= " + " " * 10_000_000 + "@ 1\n"
    with pytest.raises(SpecSyntaxError) as ei:
        api.loads(src)
    rendered = ei.value.render("big.hstl", src)
    assert rendered.startswith("big.hstl:8:10000026: error: unexpected character '@'")
    text, caret = _echo(rendered)
    assert len(rendered) < 400 and text[caret.index("^")] == "@"
