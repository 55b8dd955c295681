"""The analysed grammar ships as JSON tables (issue 32): no pickle is loaded, no file outside the
package is read, the tables are fresh, and the parser they give is lark's own analysis of the grammar.

The reference for the parser is lark analysing ``grammar/hyperstl.lark`` in this process
(``tables.build``), compared on every shipped spec and on random damage to them: the same tree, or
the same error at the same place with the same expected tokens.
"""

from __future__ import annotations

import json
import os
import pickle
import random
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import lark
import pytest

from hypercheck.lang import parse as P
from hypercheck.lang import tables as T
import lanes

ROOT = Path(__file__).resolve().parent.parent
SPECS = sorted((ROOT / "specs").rglob("*.hstl"))
SHIPPED = json.loads(T.tables_path().read_text(encoding="ascii"))
SAME_LARK = SHIPPED["lark"] == lark.__version__


@pytest.fixture(scope="module")
def both() -> tuple[lark.Lark, lark.Lark]:
    """(the parser from the shipped tables, lark's analysis of the grammar here)."""
    text = T.grammar_text()
    shipped = T.load(text)
    if shipped is None:
        pytest.skip(f"the tables are for lark {SHIPPED['lark']}, this is lark {lark.__version__}")
    return shipped, T.build(text)


# ---------------------------------------------------------------- fresh


def test_the_tables_are_for_the_grammar_in_the_package():
    # Fails when the grammar is edited without `python -m hypercheck.lang.tables`.
    assert SHIPPED["grammar_sha256"] == T.grammar_sha256(T.grammar_text()), (
        "grammar/hyperstl.lark changed: regenerate the tables with `python -m hypercheck.lang.tables`")
    assert SHIPPED["format"] == T.FORMAT and SHIPPED["options"] == T.OPTIONS


def test_the_tables_hold_the_terminals_and_rules_of_a_fresh_analysis(both):
    # With the parse-table test below: the tables are lark's analysis of today's grammar, up to
    # the numbering of states (which differs between any two analyses).
    shipped, analysed = both

    def terminals(p):
        return sorted((t.name, t.pattern.type, t.pattern.value, tuple(sorted(t.pattern.flags)), t.priority)
                      for t in p.terminals)

    def rules(p):
        return sorted((str(r.origin.name), tuple((type(x).__name__, str(x.name)) for x in r.expansion),
                       r.alias, r.order,
                       repr(r.options)) for r in p.rules)

    assert terminals(shipped) == terminals(analysed)
    assert rules(shipped) == rules(analysed)
    assert sorted(shipped.lexer_conf.ignore) == sorted(analysed.lexer_conf.ignore)


def test_the_parser_comes_from_the_tables_when_lark_matches():
    P._parser.cache_clear()
    try:
        source = P._parser().source_path
    finally:
        P._parser.cache_clear()
    assert source == ("<deserialized>" if SAME_LARK else "<string>")


# ---------------------------------------------------------------- the same parser as lark's analysis


def _outcome(parser: lark.Lark, text: str):
    try:
        return ("tree", parser.parse(text))
    except lark.UnexpectedInput as e:
        expected = getattr(e, "expected", None) or getattr(e, "allowed", None)
        token = getattr(e, "token", None)
        return (type(e).__name__, e.line, e.column, sorted(expected or ()), str(token),
                getattr(getattr(e, "state", None), "position", None) is not None)


@pytest.mark.parametrize("path", SPECS, ids=lambda p: p.name)
def test_every_shipped_spec_parses_to_the_same_tree(both, path):
    shipped, analysed = both
    text = path.read_text(encoding="utf-8")
    a, b = _outcome(shipped, text), _outcome(analysed, text)
    assert a[0] == "tree" and a == b


def test_damaged_specs_fail_alike(both):
    # Random deletions, duplications and swaps of a few characters: the tree, or the error (its kind,
    # line, column, expected tokens, token) must be what lark's own analysis gives.
    shipped, analysed = both
    rng = random.Random(lanes.seed())
    n = 400 if lanes.full() else 60
    for _ in range(n):
        text = SPECS[rng.randrange(len(SPECS))].read_text(encoding="utf-8")
        i = rng.randrange(len(text))
        j = min(len(text), i + rng.randrange(1, 8))
        kind = rng.randrange(3)
        if kind == 0:
            bad = text[:i] + text[j:]
        elif kind == 1:
            bad = text[:j] + text[i:j] + text[j:]
        else:
            k = rng.randrange(len(text))
            bad = text[:i] + text[k] + text[i + 1:]
        assert _outcome(shipped, bad) == _outcome(analysed, bad), (lanes.seed(), i, j, kind)


def test_the_parse_table_is_lark_s_analysis_up_to_state_numbers(both):
    # The numbering of LALR states follows set iteration; the tables' states, mapped through the
    # start states by following shifts, must give the same actions as the analysis here.
    shipped, analysed = both

    def table(p):
        return p.parser.parser.parser.parse_table

    ta, tb = table(shipped), table(analysed)
    assert set(ta.start_states) == set(tb.start_states)
    mapping = {ta.start_states[s]: tb.start_states[s] for s in ta.start_states}
    todo = list(mapping.items())
    while todo:
        sa, sb = todo.pop()
        acts_a, acts_b = ta.states[sa], tb.states[sb]
        assert set(acts_a) == set(acts_b)
        for tok, (kind_a, arg_a) in acts_a.items():
            kind_b, arg_b = acts_b[tok]
            assert kind_a is kind_b
            if kind_a is lark.parsers.lalr_analysis.Shift:
                if arg_a in mapping:
                    assert mapping[arg_a] == arg_b
                else:
                    mapping[arg_a] = arg_b
                    todo.append((arg_a, arg_b))
            else:
                assert str(arg_a) == str(arg_b)
    assert len(mapping) == len(ta.states) == len(tb.states)
    assert len(set(mapping.values())) == len(mapping)


# ---------------------------------------------------------------- stale or damaged tables


def _write(tmp_path: Path, doc) -> Path:
    f = tmp_path / "tables.json"
    f.write_text(doc if isinstance(doc, str) else T.dumps(doc), encoding="ascii")
    return f


@pytest.mark.parametrize("change", ["grammar", "lark", "format", "options"])
def test_tables_for_another_grammar_or_lark_are_not_used(tmp_path, change):
    doc = dict(SHIPPED)
    if change == "grammar":
        doc["grammar_sha256"] = T.grammar_sha256(T.grammar_text() + "\n")
    elif change == "lark":
        doc["lark"] = "0.0.1"
    elif change == "format":
        doc["format"] = T.FORMAT + 1
    else:
        doc["options"] = {**T.OPTIONS, "propagate_positions": False}
    assert T.load(path=_write(tmp_path, doc)) is None


@pytest.mark.parametrize("content", [
    "", "not json", '{"format": 1', "[1, 2, 3]", '{"#tuple": 5}', '{"#dict": [1]}',
], ids=["empty", "garbage", "truncated", "a list", "bad tuple", "odd dict"])
def test_damaged_tables_are_not_used(tmp_path, content):
    assert T.load(path=_write(tmp_path, content)) is None


def test_damaged_tables_that_look_current_are_not_used(tmp_path):
    doc = dict(SHIPPED)
    doc["tables"] = {"data": {}, "memo": {}}
    assert T.load(path=_write(tmp_path, doc)) is None


def test_a_missing_file_means_the_grammar_is_analysed(tmp_path):
    assert T.load(path=tmp_path / "nothing-here.json") is None
    assert T.parser().parse("horizon 3\n")


def test_encoding_round_trips_what_json_lacks():
    value = {"a": (1, "x", None), 3: [True, {"#tuple": 1}], ("k",): 2.5, "#dict": "y"}
    assert T._decode(json.dumps(T._encode(value))) == value
    with pytest.raises(TypeError):
        T._encode({"a": {1, 2}})


# ---------------------------------------------------------------- nothing planted is run

# A pickle that, when loaded, creates the marker directory: what an attacker would plant in the old
# cache's place. lark's cache was a hash line, then pickles it loaded before checking the hash;
# the old parser handed lark any file at its cache path. Nothing is loaded now.
class _Payload:
    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.mkdir, (self.marker,))


OLD_NAME = f"grammar-lark{lark.__version__}-py{sys.version_info[0]}.{sys.version_info[1]}.pickle"


def _plant(path: Path, marker: Path, mode: int = 0o600) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"0" * 64 + b"\n" + pickle.dumps(_Payload(marker)))
    path.chmod(mode)


def _check(env: dict[str, str]) -> subprocess.CompletedProcess:
    full = {k: v for k, v in os.environ.items() if k not in ("HYPERCHECK_CACHE_DIR", "XDG_CACHE_HOME")}
    full.update(env)
    return subprocess.run([sys.executable, "-m", "hypercheck", "check", "specs/examples/grid_walker.hstl"],
                          cwd=ROOT, env=full, capture_output=True, text=True)


@pytest.mark.parametrize("where", ["HYPERCHECK_CACHE_DIR", "XDG_CACHE_HOME", "HOME"])
def test_planted_cache_files_are_never_loaded(tmp_path, where):
    # The three places the old cache lived, each holding a payload the old code ran: 0666 in the
    # user's 0700 folder, owned by another user (where this process may give it away), ordinary.
    marker = tmp_path / "ran"
    root = tmp_path / "place"
    folder = {"HYPERCHECK_CACHE_DIR": root, "XDG_CACHE_HOME": root / "hypercheck",
              "HOME": root / ".cache" / "hypercheck"}[where]
    folder.mkdir(parents=True, mode=0o700)
    _plant(folder / OLD_NAME, marker, 0o666 if where == "HYPERCHECK_CACHE_DIR" else 0o600)
    if where == "XDG_CACHE_HOME" and hasattr(os, "geteuid") and os.geteuid() == 0:
        os.chown(folder / OLD_NAME, 12345, 12345)
    out = _check({where: str(root)})
    assert out.returncode == 0, out.stderr
    assert not marker.exists(), f"a planted pickle ran from {where}"


@pytest.mark.skipif(not hasattr(os, "symlink"), reason="no symbolic links here")
def test_a_swapped_symlink_runs_nothing(tmp_path):
    # HYPERCHECK_CACHE_DIR names a symlink in a folder anyone can write; a thread swaps it between
    # the user's own folder and one holding a payload for the whole run.
    marker = tmp_path / "ran"
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    mine, theirs = tmp_path / "mine", tmp_path / "theirs"
    mine.mkdir(mode=0o700)
    theirs.mkdir(mode=0o700)
    _plant(theirs / OLD_NAME, marker)
    link = shared / "cache"
    link.symlink_to(mine)
    stop = threading.Event()

    def swap():
        targets = [theirs, mine]
        i = 0
        while not stop.is_set():
            tmp = shared / f"next{i % 2}"
            tmp.symlink_to(targets[i % 2])
            os.replace(tmp, link)
            i += 1
            stop.wait(0.0002)

    t = threading.Thread(target=swap, daemon=True)
    t.start()
    try:
        out = _check({"HYPERCHECK_CACHE_DIR": str(link)})
        assert out.returncode == 0, out.stderr
    finally:
        stop.set()
        t.join()
    assert not marker.exists()


_AUDIT = textwrap.dedent("""
    import sys
    seen = []
    def hook(event, args):
        if event == "open" and isinstance(args[0], str):
            seen.append(("open", args[0]))
        elif event == "pickle.find_class":
            seen.append((event, ""))
    sys.addaudithook(hook)
    sys.argv = ["hypercheck", "check", sys.argv[1]]
    from hypercheck.cli import run
    try:
        run()
    except SystemExit as e:
        code = e.code
    else:
        code = 0
    import json
    sys.__stderr__.write(json.dumps([code, seen]))
""")


def test_check_unpickles_nothing_and_reads_nothing_outside_the_package(tmp_path):
    spec = ROOT / "specs/examples/grid_walker.hstl"
    out = subprocess.run([sys.executable, "-c", _AUDIT, str(spec)], cwd=tmp_path, capture_output=True,
                         text=True, env={**os.environ, "HOME": str(tmp_path), "XDG_CACHE_HOME": str(tmp_path)})
    code, seen = json.loads(out.stderr.strip().splitlines()[-1])
    assert code == 0
    assert not [e for e in seen if e[0] != "open"], "something was unpickled"
    opened = {Path(p).resolve() for _, p in seen}
    assert not [p for p in opened if p.is_relative_to(tmp_path.resolve())], "a file under HOME was read"
    assert T.tables_path().resolve() in opened or not SAME_LARK
