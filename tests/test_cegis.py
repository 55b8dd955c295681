"""Quantifier alternation: verify and synth agree with brute force on finite systems, whatever the prefix."""

from __future__ import annotations

import random

import numpy as np
import pytest

from hypercheck import api
from hypercheck.core import QuantifierKind
from hypercheck.solve.falsify import first_counterexample
from hypercheck.solve.verdict import Truth
from hypercheck.semantics.monitor import evaluate_trace_set, robustness, satisfaction

from systems import REAL_STATE_SYSTEMS, SYSTEMS, FormulaGen, all_traces, system_of
import lanes


def _prefixes(rng: random.Random, names: list[str]) -> str:
    return " ".join(f"{rng.choice(['exists', 'forall'])} {t}." for t in names)


def _cases(n_cases: int, seed: int):
    rng = random.Random(seed)
    out = []
    for i in range(n_cases):
        # A forall-exists pair can need a CEGIS round per trace of the system (each counterexample
        # rules out one candidate), so the two-dimensional system gets two traces only over a short
        # horizon (81 traces).
        name = rng.choice(["walk", "fenced", "jumpy", "plane"])
        text, states, dim = SYSTEMS[name]
        n = rng.choice([1, 2, 2, 3]) if dim == 1 else rng.choice([1, 2])
        horizon = 2 if dim == 2 and n == 2 else rng.choice([3, 3, 4])
        traces = ["a", "b", "c"][:n]
        body = FormulaGen(rng, traces, states, dim, horizon).formula(horizon, rng.randint(1, 6))
        spec = text + f"horizon {horizon}\ntolerance 0.5\nformula {_prefixes(rng, traces)} {body}\n"
        out.append(pytest.param(spec, id=f"{i}-{name}-{n}"))
    return out


@pytest.mark.family
@pytest.mark.parametrize("text", lanes.family(_cases(300, 20261213), "test_verify_agrees_with_brute_force"))
def test_verify_agrees_with_brute_force(text, solver):
    spec = api.loads(text)
    truth = evaluate_trace_set(spec.prefix, spec.body, all_traces(spec))
    out = api.verify(spec, solver=solver)
    # Integer systems with dyadic constants: a boundary case (best robustness exactly 0, an integer
    # constant against integer states) is decided by the Boolean semantics, so nothing is unknown.
    assert out.verdict == ("holds" if truth.satisfied else "violated"), (out.message, out.reasons)
    assert out.certainty in ("proved", "witness")
    starts_exists = spec.prefix[0].kind is QuantifierKind.EXISTS
    if out.traces is not None and (out.verdict == "holds") == starts_exists:
        # The reported trace for the first position is a witness (exists first, holds) or a
        # counterexample (forall first, violated): with it fixed, brute force over the rest of
        # the prefix must agree.
        assert out.names[0] == spec.prefix[0].name
        assert _quantified_with_first_fixed(spec, out.traces[0], all_traces(spec)) == starts_exists


@pytest.mark.family
@pytest.mark.parametrize("text", lanes.family([c for c in _cases(120, 7) if "formula exists" in c.values[0]], "test_synth_agrees_with_brute_force"))
def test_synth_agrees_with_brute_force(text, solver):
    spec = api.loads(text)
    truth = evaluate_trace_set(spec.prefix, spec.body, all_traces(spec))
    out = api.synth(spec, solver=solver)
    assert out.status == ("plan" if truth.satisfied else "infeasible"), out.message
    if out.status == "plan":
        # The plan for the first trace, put back into the formula, must satisfy the rest of it
        # over every trace of the system (brute force over the remaining quantifiers).
        traces = all_traces(spec)
        plan = out.traces[0]
        rest = spec.prefix[1:]
        if rest:
            assert _quantified_with_first_fixed(spec, plan, traces)
        else:
            assert bool(satisfaction(spec.body, [plan[None]])[0, 0])


def _quantified_with_first_fixed(spec, plan, traces) -> bool:
    """Brute-force truth of the prefix's remaining quantifiers with position 0 fixed to ``plan``."""
    import itertools

    rest = spec.prefix[1:]
    k = len(rest)
    n = len(traces)
    grid = list(itertools.product(range(n), repeat=k))
    sat = {}
    for tup in grid:
        sig = [plan[None]] + [traces[i][None] for i in tup]
        sat[tup] = bool(satisfaction(spec.body, sig)[0, 0])

    def value(level: int, chosen: tuple) -> bool:
        if level == k:
            return sat[chosen]
        vals = (value(level + 1, chosen + (i,)) for i in range(n))
        return any(vals) if rest[level].kind is QuantifierKind.EXISTS else all(vals)

    return value(0, ())


WALK = """
system walk
  state x in [-10, 10]
  input u in {-1, 0, 1}
  next x = x + u
  init x = 0
end
horizon 3
"""


@pytest.mark.parametrize("formula, holds", [
    # exists-forall-exists: a plan a such that every b has a c between them at the end.
    ("exists a. forall b. exists c. F[3, 3] (c.x - a.x >= -0.5 & c.x - b.x <= 0.5)", True),
    ("exists a. forall b. exists c. F[3, 3] (c.x - b.x >= 2.5)", False),
    # forall-exists-forall
    ("forall a. exists b. forall c. F[0, 3] (b.x - a.x >= 0.5 | c.x - a.x <= 3.5)", True),
    ("forall a. exists b. forall c. G[1, 3] (b.x - c.x >= 0.5)", False),
])
def test_alternation_depth_two_and_three(formula, holds):
    spec = api.loads(WALK + f"formula {formula}\n")
    truth = evaluate_trace_set(spec.prefix, spec.body, all_traces(spec))
    assert truth.satisfied == holds  # the expected value is itself checked by brute force
    out = api.verify(spec)
    assert out.verdict == ("holds" if holds else "violated") and out.certainty == "proved"
    assert out.rounds  # decided by the CEGIS loop, not by a single solve


def test_the_rounds_keep_their_old_name_with_a_warning_and_their_json_key():
    out = api.verify(api.loads(WALK + "formula forall a. exists b. F[3, 3] (b.x - a.x >= 0.5)\n"))
    assert out.rounds and all(r.level >= 0 and r.round >= 0 for r in out.rounds)
    with pytest.warns(DeprecationWarning, match="'rounds'"):
        assert out.iterations == out.rounds
    assert len(api.to_dict(out)["iterations"]) == len(out.rounds)


@pytest.mark.parametrize("truth, negated", [(Truth.SAT, Truth.UNSAT), (Truth.UNSAT, Truth.SAT),
                                            (Truth.UNKNOWN, Truth.UNKNOWN)])
def test_duality_negates_a_truth_and_leaves_undecided_undecided(truth, negated):
    assert truth.negated is negated and negated.negated is truth


WALK4 = SYSTEMS["walk"][0] + "horizon 4\ntolerance 0.5\n"


def test_a_copy_of_the_universal_trace_answers_forall_exists_without_enumerating():
    # b = a answers every a: the first counterexample the dual loop meets is a copy of its
    # candidate, generalised to the tie 'b is a', and the re-solve with it is infeasible. Without
    # the tie the loop meets the 3^4 traces of a one at a time (about 80 rounds).
    spec = api.loads(WALK4 + "formula forall a. exists b. G[0, 4] (a.x == b.x)\n")
    assert evaluate_trace_set(spec.prefix, spec.body, all_traces(spec)).satisfied  # brute force
    out = api.verify(spec)
    assert out.verdict == "holds" and out.certainty == "proved"
    assert len(out.rounds) <= 2, [it.source for it in out.rounds]


def _tie_prone_cases(n_cases: int, seed: int):
    """forall-exists bodies in which b copying a (a tie) often answers, often not."""
    rng = random.Random(seed)
    text, states, dim = SYSTEMS["walk"]
    out = []
    for i in range(n_cases):
        horizon = rng.choice([3, 4])
        gen = FormulaGen(rng, ["a", "b"], states, dim, horizon)
        lo = rng.randint(0, horizon)
        copy = f"G[{lo}, {horizon}] (a.x == b.x)"
        body = f"({copy}) {rng.choice(['&', '|'])} ({gen.formula(horizon, rng.randint(1, 4))})"
        prefix = rng.choice(["forall a. exists b.", "exists a. forall b.", "forall a. exists b."])
        spec = text + f"horizon {horizon}\ntolerance 0.5\nformula {prefix} {body}\n"
        out.append(pytest.param(spec, id=f"tie-{i}"))
    return out


@pytest.mark.family
@pytest.mark.parametrize("text", lanes.family(_tie_prone_cases(24, 20261224), "test_tied_counterexamples_agree_with_brute_force"))
def test_tied_counterexamples_agree_with_brute_force(text):
    spec = api.loads(text)
    truth = evaluate_trace_set(spec.prefix, spec.body, all_traces(spec))
    out = api.verify(spec)
    assert out.verdict == ("holds" if truth.satisfied else "violated"), (out.message, out.reasons)
    assert out.certainty in ("proved", "witness")


def test_inner_alternation_runs_its_own_loop():
    # exists a. forall b. exists c: checking a candidate a against 'forall b. exists c' is itself a
    # CEGIS loop (on the dual 'exists b. forall c. not ...'), one level down.
    spec = api.loads(WALK + "formula exists a. forall b. exists c. F[3, 3] (c.x - a.x >= -0.5 & c.x - b.x <= 0.5)\n")
    out = api.verify(spec)
    assert out.verdict == "holds" and any(it.level >= 1 for it in out.rounds)


DI = """
system di
  state px in [0, 10], vx in [-1, 1]
  input ux in [-0.5, 0.5]
  next px = px + vx
  next vx = vx + ux
  init px = 1, vx = 0
end
horizon 6
"""


def test_falsification_finds_a_known_counterexample_on_a_linear_system():
    # 'forall a. G[0,6] a.px <= 4' fails: full thrust reaches px = 1 + 0.5*(1+2+2+...) > 4.
    spec = api.loads(DI + "formula forall a. G[0, 6] (a.px <= 4)\n")
    found = first_counterexample(spec, spec.body, {}, [0], seed=0).counterexample
    assert found is not None and found.robustness < 0
    assert found.states[0][:, 0].max() > 4
    out = api.verify(spec)
    assert out.verdict == "violated" and out.certainty == "witness"
    assert out.rounds == () and out.traces[0][:, 0].max() > 4


def test_falsification_finds_a_counterexample_on_the_unicycle():
    text = system_of("specs/paper/pre_opacity.hstl")
    spec = api.loads(text + "\nhorizon 10\nformula forall a. G[0, 10] (a.px <= 2)\n")
    found = first_counterexample(spec, spec.body, {}, [0], seed=1).counterexample
    assert found is not None and found.states[0][:, 0].max() > 2
    out = api.verify(spec)
    assert out.verdict == "violated" and out.certainty == "witness"


def test_a_true_property_of_the_unicycle_is_proved_on_the_relaxation():
    text = system_of("specs/paper/pre_opacity.hstl")
    spec = api.loads(text + "\nhorizon 6\nformula forall a. G[0, 6] (a.px <= 4)\n")
    out = api.verify(spec)
    # It holds (0.5 + 6 * 0.5 < 4): falsification finds nothing, and the sound relaxation proves it.
    assert out.verdict == "holds" and out.certainty == "proved", out.message
    assert "relaxation" in out.message


def test_no_counterexample_without_a_relaxation_is_not_a_proof():
    # tan across its pole cannot be relaxed soundly: only falsification and linearisation look.
    spec = api.loads("system s\n  state x in [-10, 10]\n  input u in [-1.6, 1.6]\n  next x = x + 0.01 * tan(u)\n"
                     "  init x = 0\nend\nhorizon 3\nformula forall a. G[0, 3] (a.x >= -10.5)\n")
    out = api.verify(spec)
    assert out.verdict == "unknown" and out.certainty == "no counterexample found"
    assert any("cannot relax tan" in r for r in out.reasons), out.reasons


def test_vacuity_warning_fires_on_a_plan_that_avoids_the_premise():
    spec = api.loads(DI + "formula exists a. F[0, 6] (a.px >= 2) & G[0, 6] (a.px >= 5 -> a.vx <= 0)\n")
    out = api.synth(spec)
    assert out.status == "plan"
    # The warning fires exactly when the plan never reaches the premise.
    premise_never = out.traces[0][:, 0].max() < 5
    assert premise_never == any("holds vacuously" in w and "a.px >= 5" in w for w in out.warnings)
    forced = api.loads(DI + "formula exists a. F[0, 6] (a.px >= 5.5) & G[0, 6] (a.px >= 5 -> a.vx <= 1)\n")
    assert not api.synth(forced).warnings


def _in_a3(a):
    return (a[:, 0] >= 8) & (a[:, 0] <= 10) & (a[:, 1] >= 8) & (a[:, 1] <= 10)


@pytest.mark.slow
def test_distinguishability_vacuity_warning_matches_the_plan_and_the_reach_variant_is_not_vacuous():
    literal = api.synth(api.load("specs/paper/distinguishability.hstl"))
    assert literal.inputs is not None
    # The premise F[2, 2] (a.pos in A3) under G[0, 39] is true somewhere iff a is in A3 at a step in 2..41.
    premise_never = not _in_a3(literal.traces[0])[2:42].any()
    assert premise_never == any("holds vacuously" in w for w in literal.warnings)
    reach = api.synth(api.load("specs/paper/distinguishability_reach.hstl"))
    # The sound relaxation of the unicycle proves that no counterexample to the plan exists.
    assert reach.status == "plan" and reach.how == "proved" and "sound relaxation" in reach.message, reach.message
    assert _in_a3(reach.traces[0])[40:42].any() and not reach.warnings
    assert reach.robustness_of == "samples" and reach.robustness_floor == 0.0


@pytest.mark.slow
def test_a_distinguishability_plan_that_enters_a3_a_step_early_has_a_real_counterexample():
    # In A3 at step 40 already: the premise holds at step 38, and a companion at a's place then
    # can wait a step and still end in A3 at 41 without entering it by step 40.
    from hypercheck.solve.cegis import Block, Cegis
    from hypercheck.solve.limits import Limits

    path = "specs/paper/distinguishability_reach.hstl"
    spec = api.load(path)
    text = open(path, encoding="utf-8").read()
    head, rest = text.split("formula exists a. forall b.", 1)
    alone = api.loads(head + "formula exists a. task(a) & G[40, 41] (a.pos in A3)\n" + rest[rest.index("minimize"):])
    early = api.synth(alone)
    assert early.status == "plan" and _in_a3(early.traces[0])[40]
    from hypercheck.semantics.traces import Trace
    a = Trace(early.inputs[0], early.traces[0][0], early.traces[0])
    eng = Cegis(spec, Limits.of(spec.options))
    check = eng.forall([Block(QuantifierKind.FORALL, (1,))], {0: a}, spec.body, 1)
    assert check.truth is Truth.UNSAT and check.exact and check.traces
    b = check.traces[1].states
    # The counterexample is real: it does the task, is where a is at a premise time, and does
    # not reach A3 within the two steps after it.
    from hypercheck.semantics.monitor import satisfaction
    assert not satisfaction(spec.body, [a.states[None], b[None]])[0, 0]


POLY = """
system s
  state x in [0, 1], y in [0, 1]
  input u in [-0.01, 0.01]
  next x = x
  next y = y
  init x in [0, 1], y in [0, 1], x + y >= 1.5
  output p = (x, y)
end
"""


def test_counterexamples_start_in_a_polytope_initial_set():
    # Every initial state has x + y >= 1.5: a start at the box's corner (0, 0) is no trace.
    holds = api.loads(POLY + "horizon 2\nformula forall a. G[0, 2] (a.x + a.y >= 1)\n")
    spec_found = first_counterexample(holds, holds.body, {}, [0], seed=0).counterexample
    assert spec_found is None
    assert api.verify(holds).verdict != "violated"
    plan = api.loads(POLY + "horizon 1\nformula exists a. forall b. a.x + a.y <= b.x + b.y + 0.6\n")
    out = api.synth(plan)
    assert out.status != "infeasible"
    if out.status == "plan":
        assert out.traces[0][0].sum() <= 1.5 + 0.6 + 1e-9


def test_bounds_rounding_does_not_cut_off_a_true_trajectory():
    # u = 1, 1, 1 meets the threshold exactly on the true dynamics (robustness 0): the interval
    # bounds must not be a few ulps too tight and turn this into a proof of infeasibility.
    text = """
system s
  state x in [-1e8, 1e8]
  input u in [0, 1]
  next x = 0.7 * x + 0.3 * u
  init x = 3333333.3
  output p = x
end
horizon 3
formula exists a. F[3, 3] (a.x >= 1143333.9788999998)
"""
    out = api.synth(api.loads(text))
    assert out.status != "infeasible"


def test_falsification_counts_its_simulations():
    # Nothing to find (the property holds): the whole budget is spent, one simulation per
    # population member and generation; with a counterexample the search stops early.
    from hypercheck.solve.falsify import GENERATIONS, POPULATION

    holds = api.loads(DI + "formula forall a. G[0, 6] (a.px <= 9.5)\n")
    res = first_counterexample(holds, holds.body, {}, [0], seed=0)
    assert res.counterexample is None and res.evaluations >= POPULATION * GENERATIONS
    fails = api.loads(DI + "formula forall a. G[0, 6] (a.px <= 4)\n")
    res = first_counterexample(fails, fails.body, {}, [0], seed=0)
    assert res.counterexample is not None and 0 < res.evaluations < POPULATION * GENERATIONS


def test_the_objective_reported_is_that_of_the_traces_shown():
    # With a later existential trace, the planner's own cost is over its per-counterexample copies
    # of c; the outcome shows one c, and its objective must be the one of the traces it shows.
    spec = api.loads("""
system s
  state x in [-1, 1]
  input u in [-1, 1]
  next x = x + u
  init x = 0
end
horizon 1
formula exists a. forall b. exists c.
  G[1, 1] (a.x >= b.x - 0.5) & G[1, 1] (c.x >= b.x - 0.1)
minimize effort(a) + effort(c) - 0.1 * robustness
""")
    out = api.synth(spec)
    assert out.status == "plan" and out.names == ("a", "b", "c")
    effort = np.abs(out.inputs[0]).sum() + np.abs(out.inputs[2]).sum()
    rob = float(robustness(spec.body, [t[None] for t in out.traces])[0, 0])
    assert out.robustness == pytest.approx(rob)
    assert out.objective == pytest.approx(effort - 0.1 * rob)


@pytest.mark.slow
def test_verify_agrees_with_brute_force_on_real_valued_states():
    # Every prefix, with and without 'maximize robustness': no wrong verdict, unknown under 1%.
    rng = random.Random(7)
    unknown, n = [], 150
    for _ in range(n):
        text, states, dim = REAL_STATE_SYSTEMS[rng.choice(list(REAL_STATE_SYSTEMS))]
        traces = ["a", "b"][:rng.choice([1, 2])]
        body = FormulaGen(rng, traces, states, dim, 3).formula(3, rng.randint(1, 5))
        prefix = _prefixes(rng, traces)
        obj = rng.choice(["", "maximize robustness\n"]) if prefix.startswith("exists") else ""
        spec = api.loads(text + f"horizon 3\ntolerance 0.5\nformula {prefix} {body}\n{obj}")
        truth = evaluate_trace_set(spec.prefix, spec.body, all_traces(spec))
        out = api.verify(spec)
        if out.verdict == "unknown":
            unknown.append((prefix, body, out.message))
            continue
        assert out.verdict == ("holds" if truth.satisfied else "violated"), (prefix, body, out.message)
    assert len(unknown) < 0.01 * n, unknown


# ------------------------------------------------------------ warm starts of CEGIS re-solves
class _Recording:
    """The highs backend, recording each exact solve with a start (or dropping the starts: ``keep=False``)."""

    def __init__(self, keep: bool = True):
        from hypercheck.solve import backends

        self.inner = backends.get("highs")
        self.name = self.inner.name
        self.keep = keep
        self.solves: list[tuple[object, object, object]] = []  # (MILP, hint, result)

    def solve(self, problem, limits, *, hint=None):
        if hint is not None and hint.start_only and not self.keep:
            hint = None
        res = self.inner.solve(problem, limits, hint=hint)
        self.solves.append((problem, hint, res))
        return res

    def feasible_point(self, A, b, lo, hi):
        return self.inner.feasible_point(A, b, lo, hi)

    def is_empty(self, A, b, lo, hi):
        return self.inner.is_empty(A, b, lo, hi)


JUMPY_TWIN = SYSTEMS["jumpy"][0] + "horizon 3\ntolerance 0.5\nformula forall a. exists b. G[1, 3] (b.p == a.p)\n"


@pytest.mark.slow
def test_a_cegis_re_solve_starts_from_the_last_re_solve(monkeypatch):
    # 'Every trace has a twin': verified on its dual with counterexamples kept as points (a tie
    # would end it in one round), a CEGIS loop of one round per trace (27), each re-solve with the
    # instances of the last one and one more.
    from hypercheck.solve import cegis, engine
    from hypercheck.solve.limits import Limits

    monkeypatch.setattr(cegis, "_generalise", lambda cex, candidate: dict(cex))

    spec = api.loads(JUMPY_TWIN)
    be = _Recording()
    out = engine.model_check(spec, Limits.of(spec.options), be)
    assert out.verdict.value == "holds"
    started = [i for i, (_, hint, _) in enumerate(be.solves) if hint is not None and hint.start_only]
    assert len(started) >= 20  # every re-solve from the second one on
    checked_rows = 0
    for i in started:
        milp, hint, _ = be.solves[i]
        # The previous exact solve with a solution: the last re-solve, with one instance fewer.
        prev, _, prev_res = next(s for s in reversed(be.solves[:i]) if s[2].has_solution)
        assert prev.n_vars < milp.n_vars
        start = hint.start
        assert start.shape == (milp.n_vars,)
        known = np.isfinite(start)
        assert known.any()
        # The candidate (decision trace 0) is not carried: the new counterexample refutes it.
        assert not known[milp.groups["x0"]].any() and not known[milp.groups["u0"]].any()
        # Carried integer values are integers within the new bounds.
        ints = known & (milp.integrality == 1)
        assert ints.any() and np.all(start[ints] == np.round(start[ints]))
        assert np.all((start[known] >= milp.lb[known]) & (start[known] <= milp.ub[known]))
        # Put back into the new MILP with the previous candidate and margin, the carried values are
        # the previous solution: every row they fully determine holds (a misplaced value breaks some).
        x = start.copy()
        for g in ("x0", "u0", "rho"):
            x[milp.groups[g].reshape(-1)] = prev_res.x[prev.groups[g].reshape(-1)]
        A = milp.A.tocsr()
        determined = np.array([np.isfinite(x[A.indices[A.indptr[r]:A.indptr[r + 1]]]).all()
                               for r in range(milp.n_rows)])
        act = A[determined] @ np.nan_to_num(x)
        tol = 1e-6 * (1 + np.abs(act))
        assert np.all(act >= milp.row_lo[determined] - tol) and np.all(act <= milp.row_hi[determined] + tol)
        checked_rows += int(determined.sum())
    assert checked_rows > 100


def _brute_min_effort(spec) -> float | None:
    """The least effort of a plan for position 0 over every trace (walk-like systems: the input is the step)."""
    traces = all_traces(spec)
    costs = [float(np.abs(np.diff(t[:, 0])).sum()) for t in traces if _quantified_with_first_fixed(spec, t, traces)]
    return min(costs) if costs else None


def _robustness_with_first_fixed(spec, plan, traces) -> float:
    """Brute-force robustness of the prefix's remaining quantifiers (max for exists, min for forall)."""
    import itertools

    rest = spec.prefix[1:]
    k, n = len(rest), len(traces)
    rob = {tup: float(robustness(spec.body, [plan[None]] + [traces[i][None] for i in tup])[0, 0])
           for tup in itertools.product(range(n), repeat=k)}

    def value(level: int, chosen: tuple) -> float:
        if level == k:
            return rob[chosen]
        vals = [value(level + 1, chosen + (i,)) for i in range(n)]
        return max(vals) if rest[level].kind is QuantifierKind.EXISTS else min(vals)

    return value(0, ())


def _brute_min_effort_robust(spec) -> float | None:
    """The least effort over the plans that ``optimal`` is a claim about: robustness at least the floor.

    ``optimal`` means that no plan of robustness at least :func:`margin_floor` (1e-6 above
    ``min_robustness``) costs less; a plan that satisfies the formula only on a boundary
    (robustness in [0, floor)) may cost less, and the claim says nothing about it.
    """
    from hypercheck.tolerances import margin_floor

    floor = margin_floor(spec.options.min_robustness)
    traces = all_traces(spec)
    costs = [float(np.abs(np.diff(t[:, 0])).sum()) for t in traces
             if _robustness_with_first_fixed(spec, t, traces) >= floor]
    return min(costs) if costs else None


def _warm_cases(n: int, seed: int):
    rng = random.Random(seed)
    out = []
    while len(out) < n:
        name = rng.choice(["walk", "jumpy", "fenced"])
        text, states, dim = SYSTEMS[name]
        traces = ["a", "b"] if rng.random() < 0.7 else ["a", "b", "c"]
        prefix = "exists a. forall b." + (" exists c." if len(traces) == 3 else "")
        body = FormulaGen(rng, traces, states, dim, 3).formula(3, rng.randint(2, 6))
        out.append(pytest.param(text + f"horizon 3\ntolerance 0.5\nformula {prefix} {body}\nminimize effort(a)\n",
                                id=f"{len(out)}-{name}-{len(traces)}"))
    return out


@pytest.mark.slow
@pytest.mark.family
@pytest.mark.parametrize("text", lanes.family(_warm_cases(40, 20270114), "test_cegis_optima_do_not_depend_on_the_start"))
def test_cegis_optima_do_not_depend_on_the_start(text):
    # The same status and the same least cost with and without the re-solves' starts, both equal
    # to brute force over every trace of the system.
    from hypercheck.solve import engine
    from hypercheck.solve.limits import Limits

    spec = api.loads(text)
    best = _brute_min_effort(spec)
    robust = _brute_min_effort_robust(spec)
    got = {}
    for keep in (True, False):
        out = engine.synthesise(spec, Limits.of(spec.options), _Recording(keep))
        got[keep] = (out.status.value, out.objective if out.status.value == "plan" else None)
        assert out.status.value == ("infeasible" if best is None else "plan"), out.message
        if best is not None:
            # A plan satisfies the formula, so it costs at least the least satisfying plan; an optimal
            # one costs no more than any plan of robustness at least the floor.
            assert out.objective >= best - 1e-6
            if out.optimal and robust is not None:
                assert out.objective <= robust + 1e-6
            if robust is not None and robust == best:
                assert out.optimal and out.objective == pytest.approx(best, abs=1e-6)
    assert got[True] == pytest.approx(got[False])


@pytest.mark.family
@pytest.mark.parametrize("text", lanes.family([c.values[0] for c in _cases(300, 20261213)
                                  if "forall" in c.values[0] and "exists" in c.values[0]][:40], "test_cegis_verdicts_do_not_depend_on_the_start"))
def test_cegis_verdicts_do_not_depend_on_the_start(text):
    from hypercheck.solve import engine
    from hypercheck.solve.limits import Limits

    spec = api.loads(text)
    truth = evaluate_trace_set(spec.prefix, spec.body, all_traces(spec)).satisfied
    for keep in (True, False):
        out = engine.model_check(spec, Limits.of(spec.options), _Recording(keep))
        assert out.verdict.value == ("holds" if truth else "violated")


@pytest.mark.parametrize("path", ["specs/examples/grid_walker.hstl", "specs/unicycle/leader_stays_ahead.hstl"])
def test_shipped_cegis_specs_decide_the_same_with_and_without_starts(path):
    from hypercheck.solve import engine
    from hypercheck.solve.limits import Limits
    from systems import ROOT

    verdicts = set()
    for keep in (True, False):
        spec = api.load(ROOT / path)
        if spec.prefix[0].kind is QuantifierKind.EXISTS:
            verdicts.add(engine.synthesise(spec, Limits.of(spec.options), _Recording(keep)).status.value)
        else:
            verdicts.add(engine.model_check(spec, Limits.of(spec.options), _Recording(keep)).verdict.value)
    assert len(verdicts) == 1


_WALK1 = WALK.replace("horizon 3", "horizon 1")

OPTIMUM_CASES = {
    # scipy's HiGHS failed the model ("Solve error"), and the model with its rows scaled by 2 then
    # called a plan of effort 8 optimal; x = 1, 1, -1, -3, -3 has effort 4 and robustness 2 against every b.
    "retried optimum": SYSTEMS["jumpy"][0] + """horizon 4
tolerance 0.5
formula exists a. forall b. !((F[1, 1] (2 * a.x - a.x > (-1.0))) U[2, 3] ((a.x + a.x < (-1.0)) <-> (a.p != b.p)))
minimize effort(a)
""",
    # Every plan has robustness exactly 0 over all b: staying put (effort 0) satisfies the formula
    # only on a boundary, which 'optimal' (among plans of robustness at least the floor) leaves out.
    "boundary, alternation": _WALK1 + "tolerance 0.5\nformula exists a. forall b. ((b.x >= 0) -> (a.x <= -1.5))"
                             " -> ((b.x <= 0) U[1, 1] (b.x == a.x))\nminimize effort(a)\n",
    "boundary": _WALK1 + "formula exists a. F[1, 1] (a.x >= 0)\nminimize effort(a)\n",
    "boundary, forall": _WALK1 + "formula exists a. forall b. F[1, 1] (a.x >= 0 & b.x <= 1)\nminimize effort(a)\n",
}


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["highs", "scipy"])
@pytest.mark.parametrize("name", list(OPTIMUM_CASES))
def test_a_claimed_optimum_is_never_beaten_by_a_plan_it_is_a_claim_about(name, solver):
    """Brute force over every trace: no plan of robustness at least the floor costs less than an optimum."""
    spec = api.loads(OPTIMUM_CASES[name])
    out = api.synth(spec, solver=solver)
    best, robust = _brute_min_effort(spec), _brute_min_effort_robust(spec)
    assert out.status.value == "plan" and best is not None, out.message
    assert out.cost >= best - 1e-6
    if out.optimal and robust is not None:
        assert out.cost <= robust + 1e-6, f"claimed optimal at {out.cost}, but a plan of robustness >= the floor costs {robust}"
    if out.optimal:  # the report names the set the claim is about
        assert "among plans of robustness >= 1e-06" in " ".join(api.report(out, width=400).split())
