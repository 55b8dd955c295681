"""Text to surface AST: the one grammar file, loaded once, and a Transformer that keeps spans."""

from __future__ import annotations

import functools
import re
import sys
from importlib import resources
from pathlib import Path
from types import FrameType

import lark
from lark import Token, Transformer, v_args

from ..errors import Span, SpecSyntaxError
from . import syntax as A
from .limits import MAX_NESTING

GRAMMAR_NAME = "hyperstl.lark"


def grammar_path() -> Path:
    """Where the grammar is: inside the installed package, else the checkout's ``grammar/``."""
    try:
        packaged = resources.files("hypercheck") / "grammar" / GRAMMAR_NAME
        if packaged.is_file():
            return Path(str(packaged))
    except (ModuleNotFoundError, FileNotFoundError):  # pragma: no cover - resources quirk
        pass
    checkout = Path(__file__).resolve().parents[2] / "grammar" / GRAMMAR_NAME
    if checkout.is_file():
        return checkout
    raise FileNotFoundError(
        f"hypercheck's grammar {GRAMMAR_NAME} is missing: looked inside the package and at {checkout}"
    )


@functools.lru_cache(maxsize=1)
def _parser() -> lark.Lark:
    """The LALR parser, from the tables shipped with the package (``tables.py``): no process
    analyses the grammar, and no file outside the package is read."""
    from . import tables

    return tables.parser()


def _sp(x) -> Span | None:
    return Span.of(x)


def _name(tok: Token) -> A.Name:
    return A.Name(str(tok), span=_sp(tok))


@v_args(meta=True)
class _ToAst(Transformer):
    """Builds ``syntax`` nodes; each carries the span of the text it came from."""

    # ------------------------------------------------------------ top level
    def start(self, meta, items):
        return A.SpecFile(tuple(items), span=_sp(meta))

    def system(self, meta, ch):
        return A.SystemDecl(_name(ch[0]), tuple(ch[2:]), ch[1], span=_sp(meta))

    def simulator_ref(self, meta, ch):
        return A.SimulatorRef(str(ch[0])[1:-1], span=_sp(ch[0]))

    def state_decl(self, meta, ch):
        return A.StateDecl(tuple(ch), span=_sp(meta))

    def state_item(self, meta, ch):
        return A.StateItem(_name(ch[0]), ch[1], span=_sp(meta))

    def input_decl(self, meta, ch):
        return A.InputDecl(tuple(ch), span=_sp(meta))

    def input_law(self, meta, ch):
        return A.InputItem(_name(ch[0]), "law", None, tuple(ch[2:]), span=_sp(meta), law=_name(ch[1]))

    def disturbance_decl(self, meta, ch):
        return A.InputDecl(tuple(ch), span=_sp(meta), disturbance=True)

    def input_real(self, meta, ch):
        return A.InputItem(_name(ch[0]), "real", ch[1], span=_sp(meta))

    def input_int(self, meta, ch):
        return A.InputItem(_name(ch[0]), "int", ch[1], span=_sp(meta))

    def input_set(self, meta, ch):
        return A.InputItem(_name(ch[0]), "set", None, tuple(ch[1:]), span=_sp(meta))

    def param_decl(self, meta, ch):
        return A.ParamDecl(tuple(ch), span=_sp(meta))

    def param_item(self, meta, ch):
        return A.ParamItem(_name(ch[0]), ch[1], span=_sp(meta))

    def next_decl(self, meta, ch):
        return A.Update(_name(ch[0]), ch[1], False, span=_sp(meta))

    def der_decl(self, meta, ch):
        return A.Update(_name(ch[0]), ch[1], True, span=_sp(meta))

    def step_decl(self, meta, ch):
        method = _name(ch[1]) if len(ch) > 1 and ch[1] is not None else None
        return A.StepDecl(ch[0], method, span=_sp(meta))

    def init_decl(self, meta, ch):
        return A.InitDecl(tuple(ch), span=_sp(meta))

    def init_point(self, meta, ch):
        return A.InitPoint(_name(ch[0]), ch[1], span=_sp(meta))

    def init_box(self, meta, ch):
        return A.InitBox(_name(ch[0]), ch[1], span=_sp(meta))

    def init_constraint(self, meta, ch):
        return A.InitConstraint(ch[0], str(ch[1]), ch[2], span=_sp(meta))

    def output_decl(self, meta, ch):
        return A.OutputDecl(_name(ch[0]), ch[1], span=_sp(meta))

    def horizon_decl(self, meta, ch):
        return A.HorizonDecl(ch[0], span=_sp(meta))

    def tolerance_decl(self, meta, ch):
        return A.ToleranceDecl(ch[0], span=_sp(meta))

    def option_decl(self, meta, ch):
        value = _name(ch[1]) if isinstance(ch[1], Token) else ch[1]  # the keywords `any`, `all`: words here
        return A.OptionDecl(_name(ch[0]), value, span=_sp(meta))

    def expect_decl(self, meta, ch):
        return A.ExpectDecl(_name(ch[0]), span=_sp(meta))

    def region_decl(self, meta, ch):
        return A.RegionDecl(_name(ch[0]), ch[1], span=_sp(meta))

    def box(self, meta, ch):
        out = _name(ch[0]) if isinstance(ch[0], Token) else None
        ivs = tuple(c for c in ch if isinstance(c, A.Interval))
        return A.Box(out, ivs, span=_sp(meta))

    def polytope(self, meta, ch):
        out = _name(ch[0]) if isinstance(ch[0], Token) else None
        rows = tuple(c for c in ch if isinstance(c, A.PolyRow))
        return A.Polytope(out, rows, span=_sp(meta))

    def union(self, meta, ch):
        return A.Union_(tuple(_name(t) for t in ch), span=_sp(meta))

    def poly_row(self, meta, ch):
        return A.PolyRow(tuple(ch[:-1]), ch[-1], span=_sp(meta))

    def define_decl(self, meta, ch):
        params = tuple(_name(t) for t in ch[1:-1] if t is not None)
        return A.DefineDecl(_name(ch[0]), params, ch[-1], span=_sp(meta))

    def formula_decl(self, meta, ch):
        return A.FormulaDecl(tuple(ch[:-1]), ch[-1], span=_sp(meta))

    def quantifier(self, meta, ch):
        return A.QuantifierDecl(str(ch[0]), tuple(_name(t) for t in ch[1:]), span=_sp(meta))

    def objective_decl(self, meta, ch):
        return A.ObjectiveDecl(str(ch[0]), ch[1], span=_sp(meta))

    def interval(self, meta, ch):
        return A.Interval(ch[0], ch[1], span=_sp(meta))

    # ------------------------------------------------------------ expansions
    def expansion(self, meta, ch):
        kind, (names, is_tuple), source, body = str(ch[0]), ch[1], ch[2], ch[3]
        return A.Expansion(kind, names, is_tuple, source, body, span=_sp(meta))

    def binder_name(self, meta, ch):
        return (_name(ch[0]),), False

    def binder_tuple(self, meta, ch):
        return tuple(_name(t) for t in ch), True

    def list_literal(self, meta, ch):
        return A.ListLit(tuple(c for c in ch if c is not None), span=_sp(meta))

    def list_call(self, meta, ch):
        return A.ListCall(str(ch[0]), tuple(ch[1:]), span=_sp(meta))

    # ------------------------------------------------------------ logic
    def iff(self, meta, ch):
        return A.Iff(ch[0], ch[1], span=_sp(meta))

    def implies(self, meta, ch):
        return A.Implies(ch[0], ch[1], span=_sp(meta))

    def disj(self, meta, ch):
        return A.Or(tuple(ch), span=_sp(meta))

    def conj(self, meta, ch):
        return A.And(tuple(ch), span=_sp(meta))

    def until(self, meta, ch):
        return A.Until(ch[1], ch[0], ch[2], span=_sp(meta))

    def not_(self, meta, ch):
        return A.Not(ch[0], span=_sp(meta))

    def eventually(self, meta, ch):
        return A.Eventually(ch[0], ch[1], span=_sp(meta))

    def always(self, meta, ch):
        return A.Always(ch[0], ch[1], span=_sp(meta))

    def compare(self, meta, ch):
        return A.Compare(tuple(str(t) for t in ch[1::2]), tuple(ch[0::2]), span=_sp(meta))

    def member(self, meta, ch):
        return A.Member(ch[0], ch[1], False, span=_sp(meta))

    def not_member(self, meta, ch):
        return A.Member(ch[0], ch[1], True, span=_sp(meta))

    def region_name(self, meta, ch):
        return _name(ch[0])

    def region_inline(self, meta, ch):
        return ch[0]

    # ------------------------------------------------------------ arithmetic
    def sum_chain(self, meta, ch):
        return _chain(meta, ch, "-", "+")

    def product_chain(self, meta, ch):
        return _chain(meta, ch, "/", "*")

    def pow(self, meta, ch):
        return A.Arith("^", ch[0], ch[1], span=_sp(meta))

    def neg(self, meta, ch):
        return A.Neg(ch[0], span=_sp(meta))

    def number(self, meta, ch):
        return A.Number(float(ch[0]), span=_sp(meta))

    def name(self, meta, ch):
        return _name(ch[0])

    def true(self, meta, ch):
        return A.BoolLit(True, span=_sp(meta))

    def false(self, meta, ch):
        return A.BoolLit(False, span=_sp(meta))

    def trace_ref(self, meta, ch):
        return A.TraceRef(_name(ch[0]), _name(ch[1]), span=_sp(meta))

    def call(self, meta, ch):
        return A.Call(_name(ch[0]), tuple(c for c in ch[1:] if c is not None), span=_sp(meta))

    def index(self, meta, ch):
        return A.Index(ch[0], ch[1], span=_sp(meta))

    def tuple(self, meta, ch):
        return A.Tuple(tuple(ch), span=_sp(meta))


# Terms a sum or product chain nests to the left as written; a longer chain is grouped in halves.
CHAIN_LEFT_TERMS = 32


def _chain(meta, ch: list, inverse: str, direct: str) -> A.Node:
    """The ``Arith`` tree of a flat chain ``t0 op1 t1 op2 t2 ...`` (``+``/``-`` or ``*``/``/``).

    Up to :data:`CHAIN_LEFT_TERMS` terms it nests to the left, as written.  A
    longer chain is the first term followed by at most ``CHAIN_LEFT_TERMS - 1``
    groups of the rest, each grouped the same way, so that it nests about
    32 * log32(n) levels rather than n: with groups of two, ``a - b - c - d - e``
    is ``a - (b + c) - (d + e)``, equal in real arithmetic (the rounding of the
    last bit may differ).  Printed, the groups get parentheses, and the text
    parses back to the same tree.
    """
    terms = [(direct, ch[0])] + [(str(op), t) for op, t in zip(ch[1::2], ch[2::2])]
    whole = _sp(meta)

    def span(i: int, j: int) -> Span | None:
        # From term i to term j; the chain's own span at its ends (it includes a parenthesis a term drops).
        first = whole if i == 0 else terms[i][1].span
        last = whole if j == len(terms) - 1 else terms[j][1].span
        if first is None or last is None:
            return None
        return Span(first.line, first.column, last.end_line, last.end_column)

    def left_chain(items: list) -> tuple[str, A.Node]:
        # items: (sign, node, first term, last term); the chain's value is its node or, with the sign
        # ``inverse``, the node's inverse (a subtrahend's, a divisor's): later signs are relative to the first.
        sign, node, i, _ = items[0]
        for op, t, _, j in items[1:]:
            node = A.Arith(direct if op == sign else inverse, node, t, span=span(i, j))
        return sign, node

    def build(i: int, j: int) -> tuple[str, A.Node]:
        # Terms i..j-1.
        if j - i <= CHAIN_LEFT_TERMS:
            return left_chain([(op, t, k, k) for k, (op, t) in enumerate(terms[i:j], i)])
        size = -(-(j - i - 1) // (CHAIN_LEFT_TERMS - 1))
        items = [(terms[i][0], terms[i][1], i, i)]
        for g in range(i + 1, j, size):
            end = min(g + size, j)
            items.append((*build(g, end), g, end - 1))
        return left_chain(items)

    sign, node = build(0, len(terms))
    assert sign == direct  # the first term is never inverted
    return node


_TRANSFORMER = _ToAst()

# Common mistakes, recognised by the LALR state they leave the parser in, each
# with the hint it deserves.  (lark's
# match_examples compares whole parser stacks, so an example would only match
# a mistake made at the same nesting depth; the state alone is context-free.)
_EXAMPLES: dict[str, list[str]] = {
    "an interval needs a lower and an upper bound: [a, b]": [
        "formula F[0] true",
        "formula exists a. F[0] true",
        "formula exists a. G[3] a.x >= 0",
        "formula F[0,] true",
        "formula exists a. F[0,] true",
        "formula exists a. a.x >= 0 U[2] true",
        "system s state x in [0] end",
        "system s input u in [1] end",
        "system s state x in [0, 1], y in [0] end",
    ],
    "write the quantified trace variable followed by '.', e.g. 'exists a. ...'": [
        "formula exists a true",
        "formula forall b F[0,1] true",
        "formula exists a, b G[0,1] true",
        "formula exists a. forall b F[0,1] true",
    ],
    "interval bounds are separated by ',': [a, b]": [
        "formula F[0:5] true",
        "formula exists a. F[0:5] true",
        "formula exists a. G[0;5] true",
        "formula F[0;5] true",
    ],
    "an expansion needs ':' before its body, e.g. 'any R in [A, B]: a.p in R'": [
        "formula any R in [A, B] true",
        "formula exists a. any R in [A, B] true",
        "formula exists a. any R in [A] true",
        "formula exists a. any R in [] true",
        "formula all (R, S) in zip([A], [B]) true",
        "formula exists a. all R in combinations([A, B], 1) true",
    ],
}

# Hints that follow from what the parser expected rather than from one state.
_HINT_EQ = "formulas compare with '==' (and '<=', '>=', '<', '>', '!='); '=' only defines names"
_HINT_END = "a system ends with 'end'"
_HINT_UNICODE = {"\u2265": ">=", "\u2264": "<=", "\u2260": "!=", "\u00ac": "!", "\u2227": "&", "\u2228": "|",
                 "\u2192": "->", "\u2194": "<->", "\u2200": "forall", "\u2203": "exists"}


@functools.lru_cache(maxsize=1)
def _example_states() -> dict[int, str]:
    parser = _parser()
    table: dict[int, str] = {}
    for hint, examples in _EXAMPLES.items():
        for ex in examples:
            try:
                parser.parse(ex)
            except lark.UnexpectedToken as e:
                table.setdefault(e.state.position, hint)
            except lark.UnexpectedInput:  # pragma: no cover - every example is a token-level mistake
                pass
    return table


def _stl_word(e: lark.UnexpectedInput, text: str) -> str | None:
    """An STL word another tool's user wrote where hypercheck has an operator: the token, or the word before it."""
    tok = getattr(e, "token", None)
    if tok is not None and str(tok) in A.STL_SPELLINGS:
        return str(tok)
    word = _word_before(text, getattr(e, "line", None), getattr(e, "column", None))
    return word if word in A.STL_SPELLINGS else None


@functools.lru_cache(maxsize=1)
def _keywords() -> frozenset[str]:
    """The grammar's words ('state', 'exists', 'horizon', ...): its literal terminals that look like names."""
    out = set()
    for t in _parser().terminals:
        pat = t.pattern
        if type(pat).__name__ == "PatternStr" and pat.value.isidentifier():
            out.add(pat.value)
    return frozenset(out)


def _word_before(text: str, line, col) -> str | None:
    """The word just before line ``line``, column ``col`` (1-based), or None."""
    if not isinstance(line, int) or not isinstance(col, int):
        return None
    rows = text.split("\n")
    if not 1 <= line <= len(rows):
        return None
    words = re.findall(r"[A-Za-z_][A-Za-z_0-9]*", rows[line - 1][:max(col - 1, 0)])
    return words[-1] if words else None


def _typo_hint(e: lark.UnexpectedToken, text: str) -> str | None:
    """'did you mean' for a misspelt keyword: the unexpected word itself, near a keyword the parser
    expected there ('stat x in ...' -> 'state'), or the word just before it, near any keyword
    ('exsts a.' -> 'exists', which the parser read as a name)."""
    import difflib

    keywords = _keywords()
    names = {x.name for x in _parser().terminals}
    expected = {getattr(_parser().get_terminal(t).pattern, "value", None) for t in (e.accepts or e.expected)
                if t in names}
    word = str(e.token)
    if e.token.type == "NAME" and word not in keywords:
        near = difflib.get_close_matches(word, sorted(k for k in expected if k in keywords), n=1, cutoff=0.75)
        if near:
            return f"'{word}' is not a keyword: did you mean '{near[0]}'?"
    before = _word_before(text, e.line, e.column)
    if before and len(before) >= 3 and before not in keywords:
        near = difflib.get_close_matches(before, sorted(keywords), n=1, cutoff=0.8)
        if near:
            return f"'{before}' is not a keyword: did you mean '{near[0]}'?"
    return None


def _doubled(e: lark.UnexpectedToken, text: str) -> str | None:
    """'&&' and '||', as C and other STL tools write them."""
    ch = str(e.token)
    start = e.token.start_pos
    if ch in ("&", "|") and isinstance(start, int) and start > 0 and text[start - 1] == ch:
        word = "and" if ch == "&" else "or"
        return f"write '{ch}' for '{word}': one '{ch}', not '{ch}{ch}'"
    return None


def _glued_not(e: lark.UnexpectedInput, text: str) -> str | None:
    """'x nothin A': the parser took 'not' and then met 'hin'."""
    pos = getattr(e, "pos_in_stream", None)
    if not isinstance(pos, int) or pos < 3 or text[pos - 3:pos] != "not" or not (text[pos:pos + 1].isalnum()):
        return None
    return "keywords are whole words: write 'not in' (two words) for a negated membership, '!' for a negation"


def _hint_for(e: lark.UnexpectedInput, text: str) -> str | None:
    glued = _glued_not(e, text)
    if glued is not None:
        return glued
    word = _stl_word(e, text)
    if word is not None:
        return A.stl_hint(word)
    if isinstance(e, lark.UnexpectedToken):
        hint = _doubled(e, text) or _typo_hint(e, text)
        if hint:
            return hint
    if isinstance(e, lark.UnexpectedCharacters):
        assert e.pos_in_stream is not None  # a character lark could not lex has its position
        ch = text[e.pos_in_stream] if 0 <= e.pos_in_stream < len(text) else ""
        if ch in _HINT_UNICODE:
            return f"write '{_HINT_UNICODE[ch]}' instead of '{ch}'"
        return None
    if not isinstance(e, lark.UnexpectedToken):
        return None
    expected = set(e.accepts or e.expected)
    state = getattr(e, "state", None)
    if state is not None:
        hint = _example_states().get(state.position)
        if hint:
            return hint
    if str(e.token) == "=" and "CMP_OP" in expected:
        return _HINT_EQ
    if "END" in expected and e.token.type != "END":
        return _HINT_END
    return None


def _describe_expected(expected: set[str], terminals) -> str:
    names = []
    for t in sorted(expected):
        if t == "$END":
            names.append("end of file")
            continue
        term = terminals.get(t) if terminals else None
        pat = getattr(term, "pattern", None)
        if pat is not None and type(pat).__name__ == "PatternStr":
            names.append(f"'{pat.value}'")
        elif t == "NAME":
            names.append("a name")
        elif t == "NUMBER":
            names.append("a number")
        elif t == "CMP_OP":
            names.append("a comparison")
        else:
            names.append(t.lower())
    if len(names) > 8:
        names = names[:8] + ["..."]
    return ", ".join(names)


def _end_position(text: str) -> tuple[int, int]:
    lines = text.split("\n")
    # Point just past the last non-blank character: "unexpected end of file" is about what came before.
    for i in range(len(lines) - 1, -1, -1):
        if lines[i].strip():
            return i + 1, len(lines[i].rstrip()) + 1
    return 1, 1


_TOO_DEEP_HINT = "split long sums or deep nestings into parameters or definitions"


def _too_deep(tree: lark.Tree) -> lark.Tree | None:
    """The first subtree (in source order) nested more than ``MAX_NESTING`` levels deep, or None.

    Iterative: the point is to look at a tree too deep to recurse over.
    """
    stack = [(tree, 0)]
    while stack:
        node, d = stack.pop()
        if d > MAX_NESTING:
            return node
        stack.extend((c, d + 1) for c in reversed(node.children) if isinstance(c, lark.Tree))
    return None


def parse(text: str, path: str = "<spec>") -> A.SpecFile:
    """The AST of ``text``; raises :class:`SpecSyntaxError` with position and hint."""
    parser = _parser()
    try:
        tree = parser.parse(text)
    except lark.UnexpectedInput as e:
        raise _syntax_error(e, text, parser) from None
    glued = _glued_keyword(tree, text)
    if glued is not None:
        raise glued
    deep = _too_deep(tree)
    if deep is not None:
        raise SpecSyntaxError(f"the spec nests more than {MAX_NESTING} levels deep here", _sp(deep.meta),
                              _TOO_DEEP_HINT)
    # The transformer recurses, about three frames per level: room for MAX_NESTING levels on top of the
    # caller's stack, whatever recursion limit the caller runs under (api.deep_stack raises it further).
    old_limit = sys.getrecursionlimit()
    sys.setrecursionlimit(max(old_limit, _stack_depth() + 4 * MAX_NESTING + 200))
    try:
        return _TRANSFORMER.transform(tree)
    except lark.exceptions.VisitError as e:  # keep our own error's span, drop lark's wrapper
        if isinstance(e.orig_exc, SpecSyntaxError):
            raise e.orig_exc from None
        if isinstance(e.orig_exc, RecursionError):
            raise _too_deep_error(tree) from None
        raise
    except RecursionError:  # lark's own recursion overflowed outside a callback: no wrapper
        raise _too_deep_error(tree) from None
    finally:
        sys.setrecursionlimit(old_limit)


def _span_at(text: str, start: int, end: int) -> Span:
    line = text.count("\n", 0, start) + 1
    col = start - (text.rfind("\n", 0, start) + 1) + 1
    return Span(line, col, line, col + (end - start))


def _glued_keyword(tree: lark.Tree, text: str) -> SpecSyntaxError | None:
    """Keywords are whole words. The parser takes a keyword wherever it is the only word that can come,
    so 'x notin A' read as 'x not in A', and 'x inA' as 'x in A', while 'x nothin A' was an error:
    now 'notin' and 'inA' are errors too, with the spelling to write. (The membership tests are where
    a keyword meets a name; elsewhere a name may come and 'existsa' reads as the name it is.)"""
    found: list[tuple[int, SpecSyntaxError]] = []
    for node in tree.iter_subtrees():
        if node.data not in ("member", "not_member") or len(node.children) != 2:
            continue
        left, right = node.children
        lm, rm = getattr(left, "meta", left), getattr(right, "meta", right)
        a, b = getattr(lm, "end_pos", None), getattr(rm, "start_pos", None)
        if not isinstance(a, int) or not isinstance(b, int):
            continue
        between = text[a:b]
        m = re.search(r"not(?=in)", between)
        if m:
            at = a + m.start()
            found.append((at, SpecSyntaxError("'notin' is not a keyword: keywords are whole words",
                                              _span_at(text, at, at + 5), "write 'not in', two words")))
        elif between.endswith("in") and (text[b:b + 1].isalnum() or text[b:b + 1] == "_"):
            end = b + len(re.match(r"\w*", text[b:])[0])
            found.append((b - 2, SpecSyntaxError(f"'in{text[b:end]}' is not a keyword and 'in' must stand apart from"
                                                 " the region's name", _span_at(text, b - 2, end),
                                                 f"write 'in {text[b:end]}'")))
    return min(found, key=lambda f: f[0])[1] if found else None  # the first in the text


def _stack_depth() -> int:
    """Frames on the stack now."""
    frame: FrameType | None
    depth, frame = 0, sys._getframe()
    while frame is not None:
        depth, frame = depth + 1, frame.f_back
    return depth


def _too_deep_error(tree: lark.Tree) -> SpecSyntaxError:
    """The error for a tree the stack could not hold, at its deepest node (found without recursion)."""
    deepest, best, stack = tree, 0, [(tree, 0)]
    while stack:
        node, d = stack.pop()
        if d > best:
            deepest, best = node, d
        stack.extend((c, d + 1) for c in reversed(node.children) if isinstance(c, lark.Tree))
    return SpecSyntaxError("the spec nests too deeply to be processed", _sp(deepest.meta), _TOO_DEEP_HINT)


def _syntax_error(e: lark.UnexpectedInput, text: str, parser: lark.Lark) -> SpecSyntaxError:
    hint = _hint_for(e, text)
    terminals = {t.name: t for t in parser.terminals}
    if isinstance(e, lark.UnexpectedToken):
        tok = e.token
        span: Span | None
        if tok.type == "$END":
            line, col = _end_position(text)
            msg = "unexpected end of file"
            span = Span(line, col, line, col + 1)
        else:
            msg = f"unexpected '{tok}'"
            span = Span.of(tok)
        expected = _describe_expected(set(e.accepts or e.expected), terminals)
        if expected:
            msg += f"; expected {expected}"
        return SpecSyntaxError(msg, span, hint)
    if isinstance(e, lark.UnexpectedCharacters):
        assert e.pos_in_stream is not None  # a character lark could not lex has its position
        ch = text[e.pos_in_stream] if 0 <= e.pos_in_stream < len(text) else "?"
        span = Span(e.line, e.column, e.line, e.column + 1)
        return SpecSyntaxError(f"unexpected character {ch!r}", span, hint)
    line, col = _end_position(text)
    return SpecSyntaxError("unexpected end of file", Span(line, col, line, col + 1), hint)
