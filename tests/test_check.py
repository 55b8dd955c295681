"""Checker: what each construct becomes in the core, and the errors it must report."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hypercheck import core as C
from hypercheck.api import loads
from hypercheck.errors import HypercheckError, SpecErrors
from hypercheck.core.expr import evaluate

ROOT = Path(__file__).resolve().parent.parent

SYSTEM = """
system s
  state px in [0, 10], py in [0, 10]
  input vx in [-1, 1], vy in [-1, 1]
  next px = px + vx
  next py = py + vy
  init px = 1, py = 2
  output pos = (px, py)
end
horizon 10
tolerance 0.25
region A = box(pos: [0, 2] x [8, 10])
region B = box(pos: [5, 6] x [5, 6])
region P = polytope(pos: [1, 1] <= 3)
region AB = union(A, B)
"""


def spec(formula: str, extra: str = "") -> C.Spec:
    return loads(SYSTEM + extra + "\nformula " + formula)


def rows_at(atom: C.Atom, *points) -> list[float]:
    """Row values of ``atom`` with trace q at state ``points[q]``."""
    return [float(evaluate(r, lambda v: points[v.trace][v.index])) for r in atom.rows]


def atom_robustness(atom, *points) -> float:
    return min(rows_at(atom, *points))


# ---------------------------------------------------------------- predicates


def test_box_membership_is_one_atom_with_a_row_per_face():
    f = spec("exists a. a.pos in A").body
    assert isinstance(f, C.Atom) and f.kind is C.AtomKind.REGION and len(f.rows) == 4
    assert rows_at(f, (1.5, 9.0)) == [1.5, 0.5, 1.0, 1.0]
    assert f.label == "a.pos in A"


def test_polytope_rows_are_normalised_to_distances():
    f = spec("exists a. a.pos in P").body
    # (3 - px - py) / sqrt(2): the Euclidean distance to the face.
    assert atom_robustness(f, (1.0, 1.0)) == pytest.approx(1 / math.sqrt(2))


@pytest.mark.parametrize("scale", [1e300, 1e-300, 1e200, 2.0 ** 1000, 1e-310])
def test_polytope_rows_of_extreme_coefficients_are_the_same_region(scale):
    """A row scaled by any factor is the same half-plane: the squares of 1e300 overflowed the norm to inf,
    which made the row all zeros (a wrong region in check, a crash in verify)."""
    f = spec("exists a. a.pos in Q", f"region Q = polytope(pos: [{scale!r}, {scale!r}] <= {3 * scale!r})").body
    for point in [(1.0, 1.0), (2.0, 2.0), (0.0, 3.0), (10.0, 0.0)]:
        # Reference: the distance to the line px + py = 3, from the point itself.
        assert atom_robustness(f, point) == pytest.approx((3 - sum(point)) / math.sqrt(2), rel=1e-12, abs=1e-12)


def test_polytope_row_of_mixed_magnitudes_keeps_its_direction():
    f = spec("exists a. a.pos in Q", "region Q = polytope(pos: [1e300, 1e-300] <= 2e300)").body
    assert rows_at(f, (1.0, 5.0)) == [pytest.approx(1.0)]  # px <= 2: the py coefficient is negligible


def test_polytope_bound_that_overflows_the_unit_row_is_refused():
    with pytest.raises(SpecErrors) as e:
        spec("exists a. a.pos in Q", "region Q = polytope(pos: [1e-300, 0] <= 1e300)")
    assert "has a bound too large for its coefficients" in str(e.value.errors[0])


def test_union_is_a_disjunction_and_not_in_a_negation():
    f = spec("exists a. a.pos in AB").body
    assert isinstance(f, C.Or) and [a.label for a in f.args] == ["a.pos in A", "a.pos in B"]
    g = spec("exists a. a.pos not in A").body
    assert isinstance(g, C.Not) and g.arg.label == "a.pos in A"


def test_inline_regions():
    f = spec("exists a. a.px in box([2, 3])").body
    assert rows_at(f, (2.5, 0.0)) == [0.5, 0.5]


def test_equality_is_tolerance_minus_max_norm():
    f = spec("exists a. exists b. a.pos == b.pos").body
    assert f.kind is C.AtomKind.EQUAL
    assert atom_robustness(f, (1.0, 2.0), (1.1, 1.8)) == pytest.approx(0.25 - 0.2)
    g = spec("exists a. exists b. a.pos != b.pos").body
    assert isinstance(g, C.Not) and g.arg.kind is C.AtomKind.EQUAL
    scalar = spec("exists a. a.px == 3").body
    assert atom_robustness(scalar, (3.1, 0.0)) == pytest.approx(0.15)


def test_chained_equality_is_each_adjacent_pair():
    f = spec("exists a, b, c. a.pos == b.pos == c.pos").body
    assert isinstance(f, C.And) and len(f.args) == 2
    assert [sorted(C.traces_used(g)) for g in f.args] == [[0, 1], [1, 2]]


def test_comparisons_affine_nonlinear_and_strict():
    f = spec("exists a. exists b. a.px - b.px <= 0.5").body
    assert f.kind is C.AtomKind.COMPARE and not f.strict
    assert rows_at(f, (3.0, 0.0), (2.0, 0.0)) == [-0.5]
    g = spec("exists a. (a.px - 5)^2 + (a.py - 5)^2 > 1").body
    assert g.strict and rows_at(g, (5.0, 7.0)) == [3.0]
    h = spec("exists a. a.pos[1] >= 2").body
    assert rows_at(h, (0.0, 5.0)) == [3.0]
    t = spec("exists a. (a.px, a.py) == (1, 2)").body
    assert atom_robustness(t, (1.0, 2.0)) == 0.25


def test_constant_comparisons_fold():
    assert spec("exists a. 1 <= 2").body == C.BoolConst(True)
    assert spec("exists a. 1 > 2").body == C.BoolConst(False)


# ---------------------------------------------------------------- logic and time


def test_implication_and_iff_desugar():
    f = spec("exists a. a.px >= 1 -> a.py >= 1").body
    assert isinstance(f, C.Or) and isinstance(f.args[0], C.Not)
    g = spec("exists a. a.px >= 1 <-> a.py >= 1").body
    p, q = g.args[0].args
    assert g == C.Or((C.And((p, q)), C.And((C.Not(p), C.Not(q)))))


def test_temporal_operators_and_parameters_in_intervals():
    f = spec("exists a. F[DT, 2 * DT] a.px >= 1 U[0, DT] G[1, 1] a.py >= 1", "param DT = 2\n").body
    assert isinstance(f, C.Until) and (f.lo, f.hi) == (0, 2)
    assert isinstance(f.left, C.Eventually) and (f.left.lo, f.left.hi) == (2, 4)
    assert C.depth(f) == 2 + 4


def test_definitions_bind_traces_regions_and_numbers():
    extra = "define reach(r, R, k) = F[0, k] (r.pos in R)\n"
    f = spec("exists a. exists b. reach(a, A, 3) & reach(b, B, 4)", extra).body
    ra, rb = f.args
    assert (ra.hi, rb.hi) == (3, 4)
    assert ra.arg.label == "a.pos in A" and rb.arg.label == "b.pos in B"
    assert C.traces_used(ra) == {0} and C.traces_used(rb) == {1}


def test_definitions_nest():
    extra = "define near(r) = r.pos in A\ndefine soon(r) = F[0, 2] near(r)\n"
    f = spec("exists a. soon(a)", extra).body
    assert isinstance(f, C.Eventually) and f.arg.label == "a.pos in A"


def test_expansions():
    f = spec("exists a. any R in [A, B, P]: a.pos in R").body
    assert [g.label for g in f.args] == ["a.pos in A", "a.pos in B", "a.pos in P"]
    g = spec("exists a, b. all (t, R) in zip([a, b], [A, B]): t.pos in R").body
    assert [h.label for h in g.args] == ["a.pos in A", "b.pos in B"]
    h = spec("exists a, b. any (R, S) in combinations([A, B, P], 2): a.pos in R & b.pos in S").body
    assert len(h.args) == 3
    k = spec("exists a, b. any (R, S) in permutations([A, B, P], 2): a.pos in R & b.pos in S").body
    assert len(k.args) == 6
    assert spec("exists a. any R in []: a.pos in R").body == C.BoolConst(False)
    assert spec("exists a. all R in []: a.pos in R").body == C.BoolConst(True)


def test_anonymity_spec_expands_to_24_permutations():
    s = loads((ROOT / "specs/paper/anonymity3.hstl").read_text())
    # task(a) & G[0,37](premise -> (equalities & OR over 24 assignments))
    implication = s.body.args[1].arg
    consequent = implication.args[1]
    assert len(consequent.args[-1].args) == 24
    assert [q.name for q in s.prefix] == ["a", "b", "c"]
    assert C.depth(s.body) == 41


def test_paper_specs_check():
    for name in ("pre_opacity", "anonymity3", "distinguishability"):
        s = loads((ROOT / f"specs/paper/{name}.hstl").read_text())
        assert C.depth(s.body) <= s.horizon == 41
    s = loads((ROOT / "specs/paper/distinguishability.hstl").read_text())
    assert [q.kind for q in s.prefix] == [C.QuantifierKind.EXISTS, C.QuantifierKind.FORALL]


# ---------------------------------------------------------------- system


def test_system_core():
    s = spec("exists a. a.px >= 0").system
    assert s.state_names == ("px", "py") and s.input_names == ("vx", "vy")
    assert s.update[0] == C.Binary("+", C.Var("x", 0), C.Var("u", 0))
    assert s.init.is_point and s.init.lo == (1.0, 2.0)
    assert s.outputs[0].exprs == (C.Var("x", 0), C.Var("x", 1))


def test_params_fold_into_dynamics():
    text = """
    param k = 2
    system s
      state x in [0, 1]
      input u in [0, 1]
      param dt = k / 4
      next x = x + dt * u * cos(pi)
      init x = 0
    end
    horizon 1
    """
    s = loads(text).system
    # dt * u * cos(pi): dt and cos(pi) are folded, u stays symbolic.
    lookup = {("x", 0): 0.25, ("u", 0): 1.0}
    assert evaluate(s.update[0], lambda v: lookup[(v.kind, v.index)]) == pytest.approx(0.25 - 0.5)


def test_input_domains():
    text = """
    system s
      state x in [-5, 5]
      input a in [0, 1], n in int [-1.5, 2.5], w in {1, -1, 0, 1}
      next x = x + a + n + w
      init x = 0
    end
    horizon 1
    """
    a, n, w = loads(text).system.inputs
    assert (a.domain, a.lo, a.hi) == ("real", 0, 1)
    assert (n.domain, n.lo, n.hi) == ("int", -1, 2)
    assert (w.domain, w.values, w.lo, w.hi) == ("set", (-1, 0, 1), -1, 1)


def test_continuous_time_and_init_sets():
    text = """
    system cart
      state p in [0, 10], v in [-2, 2]
      input a in [-1, 1]
      der p = v
      der v = a
      step 0.5
      init p in [0, 1], v in [-1, 1], p + v <= 1.5
    end
    horizon 4
    """
    s = loads(text).system
    assert (s.time, s.step, s.method) == ("continuous", 0.5, "rk4")
    assert s.init.lo == (0, -1) and s.init.hi == (1, 1)
    assert s.init.A == ((1.0, 1.0),) and s.init.b == (1.5,)
    assert not s.init.is_point


def test_objective_is_linear_in_its_terms():
    text = SYSTEM + "formula exists a. F[0, 10] a.pos in A\nmaximize 2 * robustness - (pathlength(a.pos) + effort(a.vx, inf)) / 4\n"
    obj = loads(text).objective
    K = C.ObjectiveTermKind
    assert obj.sense_was_max
    # stored as a minimisation
    assert [(t.kind, t.coef, t.norm) for t in obj.terms] == [
        (K.ROBUSTNESS, -2.0, "1"), (K.PATHLENGTH, 0.25, "1"), (K.EFFORT, 0.25, "inf")]
    assert obj.terms[2].inputs == (0,)
    assert obj.terms[1].exprs == (C.Var("x", 0, 0), C.Var("x", 1, 0))


def test_options_and_expect():
    text = SYSTEM + "formula exists a. a.px >= 0\noption time_limit = 5\noption max_iterations = 7\nexpect holds\n"
    s = loads(text)
    assert s.options.time_limit == 5 and s.options.max_iterations == 7 and s.expect == "holds"
    assert s.options.mip_gap == C.Options().mip_gap


def test_spec_without_formula_is_a_system_description():
    s = loads(SYSTEM)
    assert s.body is None and s.prefix == ()


# ---------------------------------------------------------------- errors


def errors_of(text: str) -> list[tuple[int, int, str]]:
    with pytest.raises(SpecErrors) as ei:
        loads(text)
    return [(e.span.line if e.span else 0, e.span.column if e.span else 0, e.message) for e in ei.value.errors]


def line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


def test_several_errors_in_one_run():
    text = SYSTEM + "formula exists a. a.pos in Q & b.px >= 0 & F[3, 1] a.px >= 0\n"
    errs = errors_of(text)
    ln = line_of(text, "formula")
    msgs = [m for _, _, m in errs]
    assert len(errs) == 3, errs
    assert "unknown region 'Q'" in msgs[0]
    assert "trace variable 'b' is not quantified" in msgs[1]
    assert "interval [3, 1] is empty" in msgs[2]
    assert all(line == ln for line, _, _ in errs)
    assert [c for _, c, _ in errs] == sorted(c for _, c, _ in errs)


def test_depth_beyond_horizon_says_by_how_much():
    errs = errors_of(SYSTEM + "formula exists a. G[0, 8] F[0, 5] a.px >= 0\n")
    assert "looks 13 steps ahead but the horizon is 10 (it exceeds the horizon by 3)" in errs[0][2]


def test_recursive_definitions_are_reported():
    errs = errors_of(SYSTEM + "define p(r) = q(r)\ndefine q(r) = F[0,1] p(r)\nformula exists a. p(a)\n")
    assert "recursive definition: p -> q -> p" in errs[0][2]


def test_definition_sees_only_its_parameters():
    errs = errors_of(SYSTEM + "define f(r) = r.px >= b.px\nformula exists a, b. f(a)\n")
    assert "trace variable 'b' is not quantified" in errs[0][2]


def test_unknown_names_suggest_close_ones():
    with pytest.raises(SpecErrors) as ei:
        loads(SYSTEM + "formula exists a. a.pos in AA\n")
    (e,) = ei.value.errors
    assert e.message == "unknown region 'AA'" and e.hint in ("did you mean 'A'?", "did you mean 'AB'?")


def test_dimension_mismatch():
    errs = errors_of(SYSTEM + "formula exists a. a.px in A\n")
    assert "'a.px' has 1 dimension(s) but region A has 2" in errs[0][2]
    errs = errors_of(SYSTEM + "region Z = box(pos: [0, 1])\n")
    assert "region Z has 1 dimension(s) but output 'pos' has 2" in errs[0][2]


def test_init_must_be_non_empty():
    text = SYSTEM.replace("init px = 1, py = 2", "init px in [0, 1], py in [0, 1], px + py >= 3")
    errs = errors_of(text)
    assert "the initial set is empty" in errs[0][2]


def test_zoh_needs_affine_dynamics():
    text = """
    system s
      state x in [0, 1]
      der x = x * x
      step 0.1 method zoh
      init x = 0
    end
    horizon 1
    """
    errs = errors_of(text)
    assert "needs affine dynamics" in errs[0][2]


def test_non_finite_constants():
    errs = errors_of(SYSTEM.replace("init px = 1", "init px = log(0) + 1"))
    assert "not a finite number" in errs[0][2]
    errs = errors_of(SYSTEM.replace("horizon 10", "horizon 1e999"))
    assert "not finite" in errs[0][2]


def test_monitor_traces_see_robustness_of_core(tmp_path):
    # A smoke test that the checked core is directly usable by the monitor.
    from hypercheck.semantics.monitor import robustness

    s = spec("exists a. F[0, 2] a.pos in B")
    sig = np.array([[[0, 0], [5.5, 5.5], [9, 9]]], dtype=float)
    assert robustness(s.body, [sig])[..., 0] == pytest.approx(0.5)


def test_unused_definition_is_a_warning_not_silence():
    text = SYSTEM + "define lost(r) = F[0, 5] (r.pos in Nowhere)\nformula exists a. a.px >= 0\n"
    s = loads(text)
    (w,) = s.warnings
    assert w.message == "definition 'lost' is never used, so its body was not checked"
    assert w.span.line == line_of(text, "define lost")
    assert w.render("t.hstl", text).startswith(f"t.hstl:{w.span.line}:8: warning: ")


def test_cli_prints_warnings_on_stderr(tmp_path, capsys):
    from hypercheck.cli import main

    p = tmp_path / "w.hstl"
    p.write_text(SYSTEM + "define lost(r) = r.px >= 0\nformula exists a. a.px >= 0\n")
    assert main(["check", str(p)]) == 0
    err = capsys.readouterr().err
    assert ": warning: definition 'lost' is never used" in err


def test_emptiness_is_asked_of_the_caller():
    # The checker decides nothing about sets itself: whatever the caller's test says is what it reports.
    from hypercheck.lang.check import check
    from hypercheck.lang.parse import parse

    asked = []

    def everything_empty(A, b, lo, hi):
        asked.append((A.shape, len(lo)))
        return True

    text = SYSTEM.replace("init px = 1, py = 2", "init px in [0, 1], py in [0, 1], px + py >= 1")
    with pytest.raises(SpecErrors) as ei:
        check(parse(text), is_empty=everything_empty)
    msgs = [e.message for e in ei.value.errors]
    assert msgs[0].startswith("the initial set is empty") and msgs[1].startswith("polytope P is empty")
    assert asked == [((1, 2), 2), ((1, 2), 2)]
    assert check(parse(text), is_empty=lambda *_: False).system.init.A == ((-1.0, -1.0),)


def test_the_language_layer_imports_no_solver():
    import ast

    for path in (ROOT / "hypercheck" / "lang").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                names = [("." * node.level) + (node.module or "")]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            for name in names:
                assert "solve" not in name.split(".") and not name.startswith("scipy.optimize"), (path, name)


# ---------------------------------------------------------------- definition arguments (issue 15, item 1)

ARG_SYSTEM = """system s
  state x in [0, 10], y in [0, 10]
  input u in [-1, 1]
  next x = x + u
  next y = y
  init x = 0, y = 0
  output pos = (x, y)
end
horizon 4
tolerance 0.1
param k = 2
region A = box(pos: [0, 2] x [0, 2])
region B = box(x: [0, 1])
define t1(z) = z.x >= 0
define n1(z) = F[0, z] true
"""


@pytest.mark.parametrize("arg", ["1", "pi", "k", "1+1", "n"])
def test_a_number_where_a_trace_is_used_is_an_error_at_the_argument(arg):
    text = ARG_SYSTEM + "define p(r) = r.x >= 0\nformula exists a. any n in [1, 2]: p(" + arg + ")"
    with pytest.raises(SpecErrors) as ei:
        loads(text)
    (e,) = ei.value.errors
    line = text.split("\n")[-1]
    assert e.span.line == text.count("\n") + 1 and e.span.column == line.index("p(") + 3
    assert e.message == ("'p' uses its parameter 'r' as a trace variable (at line 16, column 15),"
                         " but this argument is a number")


@pytest.mark.parametrize("body, arg, used_as, is_", [
    ("t1(r)", "1", "a trace variable", "a number"),       # passed on to another definition
    ("n1(r)", "a", "a number", "a trace variable"),
    ("a0.pos in r", "k", "a region", "a number"),
    ("a0.pos in union(A, r)", "a", "a region", "a trace variable"),
    ("G[0, r] a0.x >= 0", "A", "a number", "a region"),
    ("a0.x >= r * 2", "A", "a number", "a region"),
])
def test_each_kind_of_use_is_checked_against_the_argument(body, arg, used_as, is_):
    text = ARG_SYSTEM + f"define p(r, a0) = {body}\nformula exists a. p({arg}, a)"
    with pytest.raises(SpecErrors) as ei:
        loads(text)
    (e,) = ei.value.errors
    assert e.message.startswith(f"'p' uses its parameter 'r' as {used_as} (at line 16, column ")
    assert e.message.endswith(f"but this argument is {is_}")
    assert (e.span.line, e.span.column) == (17, len("formula exists a. p(") + 1)


def test_a_name_an_expansion_binds_again_is_not_the_parameter():
    # 'r' inside the expansion is the region bound there, not the (number) parameter.
    text = ARG_SYSTEM + "define p(r, a0) = F[0, r] (any r in [A]: a0.pos in r)\nformula exists a. p(2, a)"
    assert loads(text).body is not None


# Kinds a definition's parameter can be used as, and kinds of argument (with how their names get bound).
_USES = ["r.x >= 0", "r.pos[0] >= 0", "r.pos in A", "true & 1 >= r", "1 + r * 2 >= 0", "F[0, r] true",
         "G[r, 3] true", "q.pos in r", "q.x not in r", "q.x in box([0, r])", "q.x in polytope([r] <= 1)",
         "q.pos[r] >= 0", "any z in [r]: z.x >= 0", "any z in [r, A]: q.pos in z",
         "all t in combinations([q, q], r): true", "t1(r)", "n1(r)", "r", "r(q)", "r == q.x", "r == q.pos",
         "true", "sin(r) >= 0", "-r <= 0", "(r, 1) == q.pos"]
_ARGS = ["a", "1", "pi", "k", "1+1", "-1", "sin(0)", "A", "B", "box(x: [0, 1])", "box([0,1])", "a.x", "a.pos",
         "a.pos[0]", "true", "a.x >= 0", "(1, 2)", "(a, a)", "t1(a)", "t1", "x", "u", "pos", "nope", "1e999",
         "1/0", "n", "R", "pr", "zz", "v", "w"]
_CONTEXTS = ["exists a. exists q. {call}",
             "exists a. exists q. any n in [1, 2]: {call}",
             "exists a. exists q. any R in [A, B]: {call}",
             "exists a. exists q. any (pr, zz) in zip([a, q], [A, B]): {call}",
             "exists a. exists q. all (v, w) in combinations([a, q], 2): {call}"]


def _argument_sweep(contexts):
    loaded = failed = 0
    for use in _USES:
        for arg in _ARGS:
            for ctx in contexts:
                text = ARG_SYSTEM + f"define p(r, q) = {use}\nformula " + ctx.format(call=f"p({arg}, q)")
                try:
                    loads(text)
                    loaded += 1
                except HypercheckError as e:  # anything else is an internal error: the test fails with it
                    assert e.span is not None, (text, e.message)
                    failed += 1
    return loaded, failed


@pytest.mark.slow
def test_definition_argument_sweep_loads_or_raises_positioned_errors():
    loaded, failed = _argument_sweep(_CONTEXTS[1:2])
    assert loaded > 50 and failed > 400  # both outcomes are exercised


@pytest.mark.slow
def test_definition_argument_sweep_in_every_binding_context():
    loaded, failed = _argument_sweep(_CONTEXTS)
    assert loaded + failed == len(_USES) * len(_ARGS) * len(_CONTEXTS)
