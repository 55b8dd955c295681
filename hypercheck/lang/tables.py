"""The analysed grammar, shipped with the package as data: lark's LALR tables in JSON.

Analysing ``hyperstl.lark`` takes lark about 0.08 s, which every process would pay. Earlier
versions kept the analysis in a per-user pickle cache; loading a pickle runs whatever the file
says, so anyone who could plant or swap that file ran code in the user's process. Instead the
tables are generated once, from the grammar, into ``grammar_tables.json`` beside this module, and
committed: a JSON document cannot run anything, and no file outside the package is read.

The document records the sha256 of the grammar it was made from and the lark version that made
it. ``load()`` uses it only when both match what is installed (lark's serialised form is lark's
own and may change between versions); otherwise the parser is analysed from the grammar, as
before, and the result is the same. ``tests/test_grammar_tables.py`` fails when the committed
tables are stale.

Regenerate after editing the grammar::

    python -m hypercheck.lang.tables

JSON has no tuples and only string keys: a tuple is written as ``{"#tuple": [...]}`` and a dict
with other keys as ``{"#dict": [key, value, key, value, ...]}``, and json's object hook turns them
back as it reads (about 4 ms, against lark's 80 ms of analysis). lark numbers the LALR states as
it iterates over sets of objects, so two analyses of one grammar differ in their numbering: the
freshness test compares the tables with a fresh analysis up to that numbering, not byte for byte.
"""

from __future__ import annotations

import hashlib
import json
import sys
from importlib import resources
from pathlib import Path
from typing import Any

import lark

TABLES_NAME = "grammar_tables.json"
FORMAT = 1
_DICT, _TUPLE = "#dict", "#tuple"  # the wrappers of what JSON lacks (see the module's docstring)

# Everything lark is told about the grammar; part of what the tables are a function of.
OPTIONS: dict[str, Any] = dict(parser="lalr", lexer="contextual", propagate_positions=True,
                               maybe_placeholders=True)


def grammar_text() -> str:
    from .parse import grammar_path

    return grammar_path().read_text(encoding="utf-8")


def grammar_sha256(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def build(text: str | None = None) -> lark.Lark:
    """The parser analysed from the grammar (about 0.08 s)."""
    return lark.Lark(grammar_text() if text is None else text, **OPTIONS)


def tables_path() -> Path:
    return Path(str(resources.files("hypercheck.lang") / TABLES_NAME))


def _encode(x: Any) -> Any:
    if isinstance(x, dict):
        if all(type(k) is str for k in x) and not x.keys() & {_DICT, _TUPLE}:
            return {k: _encode(v) for k, v in x.items()}
        return {_DICT: [y for k, v in x.items() for y in (_encode(k), _encode(v))]}
    if isinstance(x, list):
        return [_encode(v) for v in x]
    if isinstance(x, tuple):
        return {_TUPLE: [_encode(v) for v in x]}
    if x is None or isinstance(x, (str, int, float, bool)):
        return x
    raise TypeError(f"lark's serialised parser holds a {type(x).__name__}, which the tables cannot carry")


def _decode_object(o: dict[str, Any]) -> Any:
    """json's object hook: a JSON object is a dict with string keys, unless it is one of the two wrappers."""
    if len(o) == 1:
        if _DICT in o:
            it = iter(o[_DICT])
            return dict(zip(it, it))
        if _TUPLE in o:
            return tuple(o[_TUPLE])
    return o


def _decode(text: str) -> Any:
    return json.loads(text, object_hook=_decode_object)


def document(text: str | None = None) -> dict[str, Any]:
    """What ``grammar_tables.json`` holds for this grammar, lark and Python."""
    from lark.grammar import Rule
    from lark.lexer import TerminalDef

    text = grammar_text() if text is None else text
    data, memo = build(text).memo_serialize([TerminalDef, Rule])
    return {
        "format": FORMAT,
        "grammar_sha256": grammar_sha256(text),
        "lark": lark.__version__,
        "options": _encode(OPTIONS),
        "tables": _encode({"data": data, "memo": memo}),
    }


def dumps(doc: dict[str, Any]) -> str:
    return json.dumps(doc, separators=(",", ":"), ensure_ascii=True) + "\n"


def usable(doc: Any, text: str) -> bool:
    """Whether ``doc`` is tables for this grammar, these options and the installed lark."""
    return (isinstance(doc, dict) and doc.get("format") == FORMAT and doc.get("lark") == lark.__version__
            and doc.get("grammar_sha256") == grammar_sha256(text) and doc.get("options") == OPTIONS)


def from_document(doc: dict[str, Any]) -> lark.Lark:
    return lark.Lark.load(doc["tables"])


def load(text: str | None = None, path: Path | None = None) -> lark.Lark | None:
    """The parser from the shipped tables, or None when they are missing, stale or for another lark."""
    text = grammar_text() if text is None else text
    try:
        doc = _decode((tables_path() if path is None else path).read_text(encoding="ascii"))
        if not usable(doc, text):
            return None
        return from_document(doc)
    except Exception:  # noqa: BLE001 - lark asserts, indexes and looks up as it loads
        return None  # unreadable or damaged: the grammar is analysed instead, with the same result


def parser() -> lark.Lark:
    """The parser: from the shipped tables when they fit, else analysed from the grammar."""
    text = grammar_text()
    return load(text) or build(text)


def main() -> int:
    """Writes the tables beside this module (into the checkout, with an editable install)."""
    target = tables_path()
    target.write_text(dumps(document()), encoding="ascii")
    return 0


if __name__ == "__main__":  # pragma: no cover - the generator's entry point
    sys.exit(main())
