"""Parser: every construct, spans, syntax errors with positions and hints, and the print/parse round trip."""

from __future__ import annotations

import inspect
import math
import random
import sys
from fractions import Fraction
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hypercheck import api
from hypercheck.core.expr import evaluate
from hypercheck.lang import printer
from hypercheck.lang import syntax as A
from hypercheck.errors import SpecSyntaxError
from hypercheck.lang.parse import grammar_path, parse
from hypercheck.lang.printer import to_text
import lanes

ROOT = Path(__file__).resolve().parent.parent


def body(text: str):
    """The formula body of ``formula <text>``."""
    (f,) = parse(f"formula {text}").items
    return f.body


def N(i):
    return A.Name(i)


def num(v):
    return A.Number(float(v))


# ---------------------------------------------------------------- constructs


def test_grammar_is_the_checkout_file():
    assert grammar_path().read_text() == (ROOT / "grammar" / "hyperstl.lark").read_text()


def test_system_block_every_item():
    spec = parse(
        """
        system s
          state x in [0, 10], y in [-1, 1]
          input u in [0, 1], k in int [0, 3], w in {-1, 0, 1}
          param dt = 0.5, g = 2 * dt
          next x = x + dt * u
          next y = y
          init x = 1, y in [0, 0.5], x + y <= 3
          output pos = (x, y)
          output d = x - y
        end
        """
    )
    (sd,) = spec.items
    assert sd.name == N("s")
    states, inputs, params, nx, ny, init, pos, d = sd.items
    assert states == A.StateDecl((A.StateItem(N("x"), A.Interval(num(0), num(10))),
                                  A.StateItem(N("y"), A.Interval(A.Neg(num(1)), num(1)))))
    assert [u.domain for u in inputs.items] == ["real", "int", "set"]
    assert inputs.items[2].values == (A.Neg(num(1)), num(0), num(1))
    assert params.items[1] == A.ParamItem(N("g"), A.Arith("*", num(2), N("dt")))
    assert nx == A.Update(N("x"), A.Arith("+", N("x"), A.Arith("*", N("dt"), N("u"))), False)
    assert [type(i) for i in init.items] == [A.InitPoint, A.InitBox, A.InitConstraint]
    assert init.items[2].op == "<="
    assert pos.value == A.Tuple((N("x"), N("y")))
    assert d.value == A.Arith("-", N("x"), N("y"))


def test_continuous_system_step_and_method():
    (sd,) = parse("system s state p in [0,1] input a in [0,1] der p = a step 0.5 method zoh init p = 0 end").items
    upd, step = sd.items[2], sd.items[3]
    assert upd.continuous and step == A.StepDecl(num(0.5), N("zoh"))
    (sd,) = parse("system s state p in [0,1] der p = 1 step 0.1 init p = 0 end").items
    assert sd.items[2] == A.StepDecl(num(0.1), None)


def test_top_level_items():
    spec = parse(
        """
        horizon 41
        tolerance 0.01
        param DT = 4
        region A = box(pos: [0, 2] x [8, 10])
        region B = box([0, 1])
        region P = polytope(pos: [1, 1] <= 3, [-1, 0] <= 0)
        region U2 = union(A, P)
        define task(r, R) = F[0, DT] (r.pos in R)
        define nothing() = true
        formula exists a, b. forall c. task(a, A)
        minimize 0.8 * pathlength(a.pos) - 0.2 * robustness
        option time_limit = 60
        expect sat
        """
    )
    kinds = [type(i).__name__ for i in spec.items]
    assert kinds == ["HorizonDecl", "ToleranceDecl", "ParamDecl", "RegionDecl", "RegionDecl", "RegionDecl",
                     "RegionDecl", "DefineDecl", "DefineDecl", "FormulaDecl", "ObjectiveDecl", "OptionDecl",
                     "ExpectDecl"]
    box = spec.items[3].region
    assert box == A.Box(N("pos"), (A.Interval(num(0), num(2)), A.Interval(num(8), num(10))))
    assert spec.items[4].region.output is None
    poly = spec.items[5].region
    assert poly.rows[0] == A.PolyRow((num(1), num(1)), num(3))
    assert spec.items[6].region == A.Union_((N("A"), N("P")))
    assert spec.items[8].params == ()
    f = spec.items[9]
    assert [(q.kind, [n.id for n in q.names]) for q in f.prefix] == [("exists", ["a", "b"]), ("forall", ["c"])]
    assert f.body == A.Call(N("task"), (N("a"), N("A")))
    assert spec.items[10].sense == "minimize"


def test_precedence_of_logic():
    # ! and temporal prefixes bind tighter than U, which binds tighter than &, |, ->, <->.
    x, y, z = (A.Compare((">=",), (A.TraceRef(N("a"), N(v)), num(0))) for v in "xyz")
    assert body("a.x >= 0 & a.y >= 0 | a.z >= 0") == A.Or((A.And((x, y)), z))
    assert body("a.x >= 0 -> a.y >= 0 -> a.z >= 0") == A.Implies(x, A.Implies(y, z))
    assert body("a.x >= 0 <-> a.y >= 0 | a.z >= 0") == A.Iff(x, A.Or((y, z)))
    assert body("!a.x >= 0 & a.y >= 0") == A.And((A.Not(x), y))
    iv = A.Interval(num(0), num(3))
    assert body("F[0,3] a.x >= 0 U[0,3] a.y >= 0 & a.z >= 0") == A.And((A.Until(iv, A.Eventually(iv, x), y), z))
    assert body("G[0,3] !a.x >= 0") == A.Always(iv, A.Not(x))


def test_precedence_of_arithmetic():
    a, b, c = N("p"), N("q"), N("r")
    f = body("p + q * r ^ 2 >= -p - q / r")
    lhs = A.Arith("+", a, A.Arith("*", b, A.Arith("^", c, num(2))))
    rhs = A.Arith("-", A.Neg(a), A.Arith("/", b, c))
    assert f == A.Compare((">=",), (lhs, rhs))
    # ^ is right-associative and takes a signed exponent; unary minus binds looser than ^.
    assert body("-p ^ -q ^ 2 == 0").operands[0] == A.Neg(A.Arith("^", a, A.Neg(A.Arith("^", b, num(2)))))
    assert body("p - q - r == 0").operands[0] == A.Arith("-", A.Arith("-", a, b), c)


def test_predicates():
    assert body("a.pos in A1") == A.Member(A.TraceRef(N("a"), N("pos")), N("A1"), False)
    assert body("a.pos not in A1").negated
    inline = body("a.px in box([0, 1])")
    assert inline.region == A.Box(None, (A.Interval(num(0), num(1)),))
    assert body("a.pos == b.pos == c.pos").ops == ("==", "==")
    assert body("(a.px, a.py) != (1, 2)").operands[0] == A.Tuple((A.TraceRef(N("a"), N("px")),
                                                                   A.TraceRef(N("a"), N("py"))))
    assert body("a.pos[0] < 3").operands[0] == A.Index(A.TraceRef(N("a"), N("pos")), num(0))
    assert body("sin(a.th) > 0").operands[0] == A.Call(N("sin"), (A.TraceRef(N("a"), N("th")),))
    assert body("true & false") == A.And((A.BoolLit(True), A.BoolLit(False)))


def test_expansions():
    f = body("any (R1, R2) in permutations([A, B, C], 2): a.p in R1 & b.p in R2")
    assert isinstance(f, A.Expansion) and f.kind == "any" and f.tuple_binder
    assert [n.id for n in f.names] == ["R1", "R2"]
    assert f.source == A.ListCall("permutations", (A.ListLit((N("A"), N("B"), N("C"))), num(2)))
    assert isinstance(f.body, A.And)  # the body extends as far right as possible
    g = body("all (t, R) in zip([a, b], [A, B]): t.p in R")
    assert g.source.func == "zip" and len(g.source.args) == 2
    h = body("a.x >= 0 & (all R in []: a.p in R)")
    assert h.args[1].source == A.ListLit(())
    assert not body("any R in combinations([A, B], 1): a.p in R").tuple_binder


def test_keywords_are_contextual_where_possible():
    # 'x' is the box product only inside box(...); elsewhere it is an ordinary name.
    spec = parse("system s state x in [0, 1] next x = x init x = 0 end region B = box(x: [0, 1] x [0, 1])")
    assert spec.items[0].items[0].items[0].name == N("x")
    # A state may be called U: after '.', only a name can follow.
    assert body("a.U >= 0").operands[0] == A.TraceRef(N("a"), N("U"))


def test_comments_and_whitespace_do_not_matter():
    a = parse("horizon 3 # a comment\nformula exists a.\n  a.x >= 0 # trailing\n")
    b = parse("horizon 3 formula exists a. a.x >= 0")
    assert a == b


def test_spans_point_at_the_source():
    text = "horizon 3\nformula exists a.\n  F[0, 2] (a.px >= 1)\n"
    f = parse(text).items[1]
    ev = f.body
    assert (ev.span.line, ev.span.column) == (3, 3)
    cmp_ = ev.arg
    assert (cmp_.span.line, cmp_.span.column, cmp_.span.end_column) == (3, 12, 21)
    ref = cmp_.operands[0]
    assert (ref.trace.span.column, ref.field.span.column) == (12, 14)


def test_equal_asts_ignore_spans():
    assert body("a.x >= 0") == body("  a.x   >=   0")


# ---------------------------------------------------------------- syntax errors


@pytest.mark.parametrize(
    "text, line, col, message, hint",
    [
        ("formula F[0] true", 1, 12, "unexpected ']'", "lower and an upper bound"),
        ("formula exists a true", 1, 18, "unexpected 'true'", "followed by '.'"),
        ("formula exists a. a.x = 1", 1, 23, "unexpected '='", "'=='"),
        ("formula F[0:5] true", 1, 12, "unexpected ':'", "separated by ','"),
        ("system s\n  state x in [0, 1]\n", 2, 20, "unexpected end of file", "ends with 'end'"),
        ("formula any R in [A, B] true", 1, 25, "unexpected 'true'", "needs ':'"),
        ("horizon 3\nformula exists a. a.x >= $", 2, 26, "unexpected character '$'", None),
        ("horizon 3\nformula exists a. (a.x >= 1\n", 2, 28, "unexpected end of file", None),
        ("horizon 3 horizon", 1, 18, "unexpected end of file", None),
        ("region A = box(pos: [0, 1] y [0, 1])", 1, 28, "unexpected 'y'", None),
    ],
)
def test_syntax_error_positions_and_hints(text, line, col, message, hint):
    with pytest.raises(SpecSyntaxError) as ei:
        parse(text, "t.hstl")
    e = ei.value
    assert (e.span.line, e.span.column) == (line, col)
    assert message in e.message
    if hint is None:
        assert e.hint is None
    else:
        assert hint in e.hint
    rendered = e.render("t.hstl", text)
    first, src, caret = rendered.splitlines()[:3]
    assert first.startswith(f"t.hstl:{line}:{col}: error: ")
    assert src.strip() == text.splitlines()[line - 1].strip()
    assert caret.index("^") - 2 == col - 1


# ---------------------------------------------------------------- round trip

KEYWORDS = {
    "system", "end", "state", "input", "param", "next", "der", "step", "method", "init", "output", "horizon",
    "tolerance", "option", "expect", "region", "box", "polytope", "union", "define", "formula", "exists",
    "forall", "minimize", "maximize", "any", "all", "combinations", "permutations", "zip", "in", "not", "int",
    "true", "false", "F", "G", "U", "x",
}
names = st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,6}", fullmatch=True).filter(lambda s: s not in KEYWORDS)
name_nodes = names.map(A.Name)
numbers = st.one_of(
    st.integers(0, 10**6).map(float),
    st.floats(0, 1e6, allow_nan=False, allow_infinity=False),
    st.sampled_from([1e-5, 2.5e-10, 1e20]),
).map(A.Number)
intervals = st.builds(A.Interval, numbers | name_nodes, numbers | name_nodes)


def _tuple(n):
    return st.lists(n, min_size=2, max_size=3).map(tuple)


def regions_of(expr):
    boxes = st.builds(A.Box, st.none() | name_nodes, st.lists(intervals, min_size=1, max_size=3).map(tuple))
    rows = st.builds(A.PolyRow, st.lists(expr, min_size=1, max_size=3).map(tuple), expr)
    polys = st.builds(A.Polytope, st.none() | name_nodes, st.lists(rows, min_size=1, max_size=2).map(tuple))
    unions = st.builds(A.Union_, st.lists(name_nodes, min_size=1, max_size=3).map(tuple))
    return boxes | polys | unions


def extend(children):
    lists = st.builds(A.ListLit, st.lists(children, max_size=3).map(tuple))
    list_calls = st.builds(
        A.ListCall, st.sampled_from(["combinations", "permutations"]),
        st.tuples(lists, numbers)
    ) | st.builds(A.ListCall, st.just("zip"), st.lists(lists, min_size=1, max_size=3).map(tuple))
    return st.one_of(
        st.builds(A.TraceRef, name_nodes, name_nodes),
        st.builds(A.Call, name_nodes, st.lists(children, max_size=3).map(tuple)),
        st.builds(A.Index, children, children),
        st.builds(A.Tuple, _tuple(children)),
        st.builds(A.Neg, children),
        st.builds(A.Arith, st.sampled_from("+-*/^"), children, children),
        st.builds(A.Compare, st.sampled_from(["<=", ">=", "<", ">", "==", "!="]).map(lambda o: (o,)),
                  st.tuples(children, children)),
        st.builds(lambda a, b, c, o1, o2: A.Compare((o1, o2), (a, b, c)), children, children, children,
                  st.sampled_from(["<=", "=="]), st.sampled_from([">", "!="])),
        st.builds(A.Member, children, name_nodes | regions_of(children), st.booleans()),
        st.builds(A.Not, children),
        st.builds(A.And, _tuple(children)),
        st.builds(A.Or, _tuple(children)),
        st.builds(A.Implies, children, children),
        st.builds(A.Iff, children, children),
        st.builds(A.Eventually, intervals, children),
        st.builds(A.Always, intervals, children),
        st.builds(A.Until, intervals, children, children),
        st.builds(lambda k, ns, src, b: A.Expansion(k, ns, len(ns) > 1 or k == "all", src, b),
                  st.sampled_from(["any", "all"]), st.lists(name_nodes, min_size=1, max_size=3).map(tuple),
                  lists | list_calls, children),
    )


exprs = st.recursive(
    numbers | name_nodes | st.builds(A.BoolLit, st.booleans()), extend, max_leaves=12
)


def spec_files():
    iv = st.builds(A.Interval, exprs, exprs)
    state = st.builds(A.StateDecl, st.lists(st.builds(A.StateItem, name_nodes, iv), min_size=1, max_size=2)
                      .map(tuple))
    inp = st.builds(A.InputDecl, st.lists(st.one_of(
        st.builds(lambda n, i: A.InputItem(n, "real", i), name_nodes, iv),
        st.builds(lambda n, i: A.InputItem(n, "int", i), name_nodes, iv),
        st.builds(lambda n, vs: A.InputItem(n, "set", None, vs), name_nodes,
                  st.lists(exprs, min_size=1, max_size=3).map(tuple)),
    ), min_size=1, max_size=2).map(tuple))
    params = st.builds(A.ParamDecl, st.lists(st.builds(A.ParamItem, name_nodes, exprs), min_size=1, max_size=2)
                       .map(tuple))
    init = st.builds(A.InitDecl, st.lists(st.one_of(
        st.builds(A.InitPoint, name_nodes, exprs),
        st.builds(A.InitBox, name_nodes, iv),
        st.builds(A.InitConstraint, numbers | name_nodes, st.sampled_from(["<=", ">="]), numbers | name_nodes),
    ), min_size=1, max_size=3).map(tuple))
    sys_items = st.one_of(
        state, inp, params, init,
        st.builds(A.Update, name_nodes, exprs, st.booleans()),
        st.builds(A.StepDecl, exprs, st.none() | name_nodes),
        st.builds(A.OutputDecl, name_nodes, exprs),
    )
    # The parser keeps any text between the quotes; the checker validates it as a reference.
    simulators = st.none() | st.builds(A.SimulatorRef, st.sampled_from(["m:f", "pkg.models:car", "a b", ""]))
    system = st.builds(A.SystemDecl, name_nodes, st.lists(sys_items, max_size=5).map(tuple), simulators)
    quant = st.builds(A.QuantifierDecl, st.sampled_from(["exists", "forall"]),
                      st.lists(name_nodes, min_size=1, max_size=2).map(tuple))
    items = st.one_of(
        system,
        st.builds(A.HorizonDecl, exprs),
        st.builds(A.ToleranceDecl, exprs),
        params,
        st.builds(A.RegionDecl, name_nodes, regions_of(exprs)),
        st.builds(A.DefineDecl, name_nodes, st.lists(name_nodes, max_size=3).map(tuple), exprs),
        st.builds(A.FormulaDecl, st.lists(quant, max_size=3).map(tuple), exprs),
        st.builds(A.ObjectiveDecl, st.sampled_from(["minimize", "maximize"]), exprs),
        st.builds(A.OptionDecl, name_nodes, exprs),
        st.builds(A.ExpectDecl, name_nodes),
    )
    return st.builds(A.SpecFile, st.lists(items, max_size=5).map(tuple))


@pytest.mark.slow  # 20 examples took 1.05-1.11 CPU s; the shipped specs' round trips (default lane) parse expressions too
@settings(max_examples=lanes.examples(400), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(exprs)
def test_round_trip_of_expressions(e):
    spec = A.SpecFile((A.FormulaDecl((), e),))
    text = to_text(spec)
    assert parse(text) == spec, text


# Ten random whole specs take 0.2-0.4 CPU s, and now and then (a large draw) 1.1 s: the full lane's.
@pytest.mark.slow
@settings(max_examples=lanes.examples(150), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(spec_files())
def test_round_trip_of_whole_specs(spec):
    text = to_text(spec)
    again = parse(text)
    assert again == spec, text
    assert to_text(again) == text


@pytest.mark.parametrize("path", sorted((ROOT / "specs").rglob("*.hstl")), ids=lambda p: p.name)
def test_round_trip_of_shipped_specs(path):
    spec = parse(path.read_text())
    assert parse(to_text(spec)) == spec


# ---------------------------------------------------------------- long sums and products (issue 15, item 5)


SYS = "system s\n  state x in [0, 1]\n  input u in [0, 1]\n  next x = u\n  init x = 0\nend\nhorizon 2\n"


def _depth(n) -> int:
    """Levels of Arith/Neg nesting of a syntax node (iterative)."""
    deepest, stack = 0, [(n, 1)]
    while stack:
        x, d = stack.pop()
        if isinstance(x, A.Arith):
            deepest = max(deepest, d)
            stack += [(x.left, d + 1), (x.right, d + 1)]
    return deepest


def _value(n) -> Fraction:
    """The exact value of a syntax tree of integers and + - * / (an independent reference: no floats)."""
    if isinstance(n, A.Number):
        return Fraction(int(n.value))
    ops = {"+": lambda a, b: a + b, "-": lambda a, b: a - b, "*": lambda a, b: a * b, "/": lambda a, b: a / b}
    return ops[n.op](_value(n.left), _value(n.right))


def _left_to_right(terms: list[int], ops: list[str]) -> Fraction:
    v = Fraction(terms[0])
    for op, t in zip(ops, terms[1:]):
        v = {"+": v + t, "-": v - t, "*": v * t, "/": v / t}[op]
    return v


@pytest.mark.slow
@pytest.mark.parametrize("family", ["+-", "*/"])
@pytest.mark.parametrize("n", [2, 31, 32, 33, 64, 100, 1000])
def test_a_long_chain_means_what_it_says_left_to_right_and_nests_logarithmically(family, n):
    rng = random.Random(n)
    terms = [rng.randint(1, 9) for _ in range(n)]
    ops = [rng.choice(family) for _ in range(n - 1)]
    text = " ".join(f"{t} {o}" for t, o in zip(terms, ops)) + f" {terms[-1]}"
    tree = body(text + " == 0").operands[0]
    assert _value(tree) == _left_to_right(terms, ops)
    assert _depth(tree) <= 32 * (1 + math.ceil(math.log(n, 31)))
    again = body(printer.expr_text(tree) + " == 0").operands[0]
    assert again == tree  # printed with the parentheses its grouping needs, it parses back to the same tree


def test_a_short_chain_nests_to_the_left_as_written():
    a, b, c, d = N("p"), N("q"), N("r"), N("s")
    assert body("p - q + r - s == 0").operands[0] == A.Arith("-", A.Arith("+", A.Arith("-", a, b), c), d)
    assert body("p / q * r == 0").operands[0] == A.Arith("*", A.Arith("/", a, b), c)


@pytest.mark.slow
def test_a_sum_of_100000_terms_is_long_not_deep():
    text = SYS + "formula exists a. a.x >= " + " - ".join(["1"] * 100_000) + "\n"
    spec = api.loads(text)
    # 1 - 1 - ... - 1 (100,000 ones) = 2 - 100,000: the atom's row is a.x - (2 - 100000)
    (row,) = spec.body.rows
    assert evaluate(row, lambda v: 0.0) == 99_998.0


def _calls_while_loading(text: str) -> int:
    """Python function calls made by api.loads(text): an operation count, not a time."""
    count = 0

    def profile(frame, event, arg):
        nonlocal count
        if event == "call":
            count += 1

    api.loads(SYS + "formula exists a. a.x >= 0\n")  # warm the parser's caches first
    sys.setprofile(profile)
    try:
        api.loads(text)
    finally:
        sys.setprofile(None)
    return count


@pytest.mark.slow
@pytest.mark.parametrize("op", [" + ", " * ", " - ", " & "])
def test_loading_a_long_chain_takes_work_linear_in_its_length(op):
    def text(n):
        if op == " & ":
            return SYS + "formula exists a. " + op.join(["a.x >= 0"] * n) + "\n"
        return SYS + "formula exists a. a.x >= " + op.join(["a.x"] + ["1"] * (n - 1)) + "\n"

    small, large = _calls_while_loading(text(1000)), _calls_while_loading(text(4000))
    # Four times the terms: linear work is about 4x (n log n about 4.8x); quadratic work was 16x.
    assert large < 5.5 * small, (small, large)


# ---------------------------------------------------------------- deep nesting (issue 15, item 2)


@pytest.mark.parametrize("nested", ["!" * 990 + "a.x >= 0", "G[0,1] " * 990 + "a.x >= 0",
                                    "a.x >= " + "-" * 990 + "1", "a.x >= " + "^".join(["1"] * 990)])
def test_parse_holds_nesting_up_to_the_limit_under_the_default_recursion_limit(nested):
    old = sys.getrecursionlimit()
    sys.setrecursionlimit(1000)  # Python's default: parse() is called outside api.deep_stack here
    try:
        tree = parse(SYS + "formula exists a. " + nested + "\n")
    finally:
        sys.setrecursionlimit(old)
    assert isinstance(tree.items[-1], A.FormulaDecl)


def test_a_stack_overflow_in_the_transformer_is_a_positioned_syntax_error(monkeypatch):
    import hypercheck.lang.parse as P

    # Pretend parse() has no room to give: the transform overflows, bare or wrapped in lark's VisitError.
    monkeypatch.setattr(P, "_stack_depth", lambda: -4000)
    text = SYS + "formula exists a. " + "!" * 900 + "a.x >= 0\n"
    old = sys.getrecursionlimit()
    sys.setrecursionlimit(len(inspect.stack()) + 300)
    try:
        with pytest.raises(SpecSyntaxError) as ei:
            parse(text)
    finally:
        sys.setrecursionlimit(old)
    e = ei.value
    assert e.message == "the spec nests too deeply to be processed"
    assert e.span is not None and e.span.line == 8 and e.span.column > 900
