"""Encoding once per linearisation loop: cached node hashes, one normal form per body, warm starts.

The caches must not change a single coefficient: every MILP encoded with warm caches is
compared, array by array, with one encoded from a freshly parsed spec and empty caches, and
the pair-deduplication with a reference implementation (the column-wise ``np.unique``).
"""

from __future__ import annotations

import pickle
import random
import sys
from pathlib import Path

import numpy as np
import pytest

from hypercheck import api
from hypercheck import core as C
from hypercheck.semantics.simulate import rollout
from hypercheck.solve import backends
from hypercheck.solve.backends import Hint
from hypercheck.solve.encode import Formulation, Linearised, Margins, Reference, encode
from hypercheck.solve.encode import formula as F
from hypercheck.solve.encode.context import ONE
from hypercheck.solve.limits import Limits
from hypercheck.solve.plan import instances_of
from hypercheck.solve.problem import Problem, Tie
from systems import SYSTEMS, FormulaGen, double_integrator

ROOT = Path(__file__).resolve().parent.parent


def _arrays(m) -> dict[str, np.ndarray]:
    A = m.A.tocsr()
    A.sort_indices()
    return {"c": m.c, "A.data": A.data, "A.indices": A.indices, "A.indptr": A.indptr, "row_lo": m.row_lo,
            "row_hi": m.row_hi, "lb": m.lb, "ub": m.ub, "integrality": m.integrality}


def _assert_same_milp(a, b) -> None:
    x, y = _arrays(a), _arrays(b)
    for k in x:
        assert x[k].shape == y[k].shape, k
        assert np.array_equal(x[k], y[k]), k
    assert a.c0 == b.c0
    assert a.groups.keys() == b.groups.keys()
    assert all(np.array_equal(a.groups[k], b.groups[k]) for k in a.groups)


# ---------------------------------------------------------------- hashes


def test_a_node_is_hashed_once_so_a_deep_formula_hashes_without_recursing_through_it():
    # Each node hashed as it is made (as the encoder's dictionaries do): hashing the next one
    # needs only its children's cached hashes.  Recomputed recursively, the chain would hit
    # the recursion limit far below this depth.
    f: C.Formula = C.Atom(C.AtomKind.COMPARE, (C.Binary("-", C.Var("x", 0, 0), C.Const(1.0)),))
    hash(f)
    for k in range(4 * sys.getrecursionlimit()):
        f = C.Not(f) if k % 2 else C.Always(0, 1, f)
        hash(f)
    assert hash(f) == hash(f)


def test_equal_nodes_hash_equal_and_labels_stay_out_of_both():
    row = C.Binary("*", C.Const(2.0), C.Unary("sin", C.Var("x", 1, 0)))
    a = C.Or((C.Atom(C.AtomKind.COMPARE, (row,), label="one"), C.BoolConst(False)), implication="p")
    b = C.Or((C.Atom(C.AtomKind.COMPARE, (row,), label="two"), C.BoolConst(False)))
    hash(a)  # one of them cached, the other not
    assert a == b and hash(a) == hash(b)
    assert {a: 1}[b] == 1
    c = C.Or((C.Atom(C.AtomKind.COMPARE, (row,), strict=True), C.BoolConst(False)))
    assert c != a


def test_a_pickled_node_carries_its_fields_not_its_hash():
    # A hash of strings differs between processes: a cached one must not travel.
    e = C.Binary("+", C.Var("x", 0, 1), C.Unary("cos", C.Var("u", 0, 1)))
    a = C.Atom(C.AtomKind.REGION, (e,), label="a.pos in R")
    hash(a)
    b = pickle.loads(pickle.dumps(a))
    assert b == a and b.label == "a.pos in R"
    assert not hasattr(b, "_hash") and hash(b) == hash(a)


# ---------------------------------------------------------------- the same MILP with warm caches


def _spec(path: str):
    return api.load(ROOT / path)


def _reference(spec, n_dec: int, seed: int, ties=()) -> Reference:
    """A reference rollout of random inputs, with an input and a state trust region (as a linearised step has)."""
    sysm = spec.system
    rng = np.random.default_rng(seed)
    lo = np.array([u.lo for u in sysm.inputs])
    hi = np.array([u.hi for u in sysm.inputs])
    u = lo + (hi - lo) * rng.random((n_dec, spec.horizon, len(lo)))
    for t in ties:  # a tied trace shares its leader's inputs up to the tie
        u[t.trace, :t.until] = u[t.leader, :t.until]
    x0 = np.array([(a + b) / 2 for a, b in zip(sysm.init.lo, sysm.init.hi)])
    states = np.stack([tr.states for tr in rollout(sysm, np.tile(x0, (n_dec, 1)), u)])
    s_w = np.array([x.hi - x.lo for x in sysm.states])
    return Reference(states, u, 0.25 * (hi - lo), np.where(rng.random(len(s_w)) < 0.5, 0.3 * s_w, np.inf))


NONLINEAR = [("specs/paper/anonymity3.hstl", ()), ("specs/paper/pre_opacity.hstl", (Tie(1, 0, 20),)),
             ("specs/paper/distinguishability.hstl", ())]


@pytest.mark.parametrize("path, ties", NONLINEAR)
def test_every_linearisation_step_encodes_the_milp_a_fresh_encoding_gives(path, ties):
    spec = _spec(path)
    n, inst = instances_of(spec, {})
    problem = Problem(spec, spec.body, n, inst, spec.objective, ties=ties)
    kinds = [dict(margins=Margins("shared")), dict(margins=Margins("split", 0.01, 0.005), phase_one=False)]
    for step in range(3):  # the loop's steps: the same body, a new reference each time
        ref = _reference(spec, n, step, ties)
        for kw in kinds:
            warm = encode(problem, mode=Linearised(ref), **kw).milp
            F._PREPARED.clear()
            F._SHAPES.clear()
            F._LAYOUTS.clear()
            F._DEDUPED.clear()
            fresh_spec = _spec(path)  # new objects: nothing hashed, nothing normalised yet
            fresh = Problem(fresh_spec, fresh_spec.body, n, instances_of(fresh_spec, {})[1], fresh_spec.objective,
                            ties=ties)
            _assert_same_milp(warm, encode(fresh, mode=Linearised(ref), **kw).milp)


def test_the_normal_form_of_a_body_is_computed_once_per_body_object():
    spec = _spec("specs/paper/anonymity3.hstl")
    root, order = F._prepared(spec.body)
    again = F._prepared(spec.body)
    assert again[0] is root and again[1] is order
    # An equal body that is another object is normalised on its own (its atoms keep their labels).
    other = _spec("specs/paper/anonymity3.hstl").body
    assert other == spec.body and F._prepared(other)[0] is not root


def test_the_hull_forms_structure_is_cached_per_pattern_of_sources():
    # The same body over other trace sources (the decision traces swapped, a fixed trace in a
    # position): each encoding, made after the others filled the cache, is the one an empty cache gives.
    from hypercheck.solve.problem import Decision, Fixed, Instance

    spec = api.loads(double_integrator() + "horizon 8\nregion G = box(pos: [7, 8] x [8, 9])\n"
                     "region H = box(pos: [1, 2] x [0, 3])\nformula exists a. exists b."
                     " F[0, 8] (a.pos in G | b.pos in H) & G[0, 8] (b.pos not in G)\n")
    n, (inst,) = instances_of(spec, {})
    fixed = Fixed(np.full((spec.horizon + 1, len(spec.system.states)), 7.5))
    patterns = [inst.sources, inst.sources[::-1], (inst.sources[0], fixed), (fixed, inst.sources[1])]
    assert all(isinstance(s, Decision) for s in inst.sources)

    def milp(sources):
        return encode(Problem(spec, spec.body, n, (Instance(tuple(sources)),), None),
                      margins=Margins("shared", 0.0)).milp

    F._SHAPES.clear()
    F._LAYOUTS.clear()
    warm = [milp(s) for s in patterns]
    assert any(shape is not None for _, shape in F._SHAPES.values())  # the hull form was used
    for sources, m in zip(patterns, warm, strict=True):
        F._SHAPES.clear()
        F._LAYOUTS.clear()
        _assert_same_milp(m, milp(sources))


def test_the_hull_forms_bound_rows_from_the_cached_layout_are_the_rows_built_from_the_bounds():
    # The layout is keyed by the requests that must hold and the columns: each combination, asked
    # after the others filled the cache, with new bounds each time (as a linearisation step has),
    # gives the rows built directly from those bounds.
    spec = api.loads(double_integrator() + "horizon 8\nregion G = box(pos: [7, 8] x [8, 9])\n"
                     "region H = box(pos: [1, 2] x [0, 3])\nformula exists a. F[0, 8] (a.pos in G | a.pos in H)\n")
    n_dec, (inst,) = instances_of(spec, {})
    root, order = F._prepared(spec.body)
    shapes = [s for s in (F._hull_shape(node, Formulation(), inst) for node in order) if s is not None]
    assert shapes
    shape = shapes[0]
    rng = np.random.default_rng(3)
    V, k, C = len(shape.dec), shape.k, len(shape.cp_member)
    F._LAYOUTS.clear()
    cases = []
    for n, x0, lam0, xs0 in [(3, 0, 1000, 2000), (3, 100, 1000, 2000), (3, 0, 3000, 2000), (3, 0, 1000, 4000),
                             (5, 0, 1000, 2000)]:  # each column offset on its own
        x = x0 + np.arange(n * V).reshape(n, V)
        lam = lam0 + np.arange(n * k).reshape(n, k)
        xs = xs0 + np.arange(n * C).reshape(n, C)
        for must in (np.zeros(n, bool), np.ones(n, bool), np.arange(n) % 2 == 0):
            cases.append((must, x, lam, xs))
    for rep in range(2):  # the second pass reads every layout from the cache
        for must, x, lam, xs in cases:
            xlo = rng.uniform(-5, 0, x.shape)
            xhi = xlo + rng.uniform(0, 5, x.shape)
            xlo[0, 0] = -0.0
            lay = F._hull_layout(shape, must, x, lam, xs)
            bounds = np.concatenate([xlo.reshape(-1), xhi.reshape(-1)])
            got = (lay.cols, lay.vals.fill(bounds), lay.lo.fill(bounds), lay.hi.fill(bounds))
            want = F._hull_bound_rows(shape, must, x, lam, xs, xlo, xhi)
            for g, w in zip(got, want, strict=True):
                assert g.shape == w.shape and g.dtype == w.dtype
                assert np.array_equal(g, w) and np.array_equal(np.signbit(g), np.signbit(w))
    assert len(F._LAYOUTS) == len(cases)


def _dedupe_reference(self, t, ind):
    """The pair deduplication as first written (np.unique over the columns of a 2-row array)."""
    pairs = np.unique(np.stack([t, ind]), axis=1)
    t, ind = pairs[0], pairs[1]
    must_t = np.unique(t[ind == ONE])
    rest = ~np.isin(t, must_t)
    t_r, ind_r = t[rest], ind[rest]
    ut, inv, counts = np.unique(t_r, return_inverse=True, return_counts=True)
    out_ind = np.empty(len(ut), dtype=np.int64)
    single = counts == 1
    first = np.zeros(len(ut), dtype=np.int64)
    first[inv[::-1]] = np.arange(len(t_r))[::-1]
    out_ind[single] = ind_r[first[single]]
    multi = ~single
    if multi.any():
        w = self.b.add_vars(int(multi.sum()), 0.0, 1.0)
        wmap = np.full(len(ut), -2, dtype=np.int64)
        wmap[multi] = w
        out_ind[multi] = w
        sel = multi[inv]
        self.b.add_rows(np.stack([wmap[inv[sel]], ind_r[sel]], axis=1), np.array([1.0, -1.0]), 0.0, np.inf)
    return np.concatenate([must_t, ut]), np.concatenate([np.full(len(must_t), ONE), out_ind])


def test_the_encoders_memos_are_bounded_by_entries_and_by_bytes_oldest_out_first():
    memo = F._Memo(3, budget=1600)
    for k in range(5):
        memo.put(k, str(k), 10)
    assert list(memo.values()) == ["2", "3", "4"] and memo.nbytes == 30  # three entries, the newest
    memo.put("big", "b", 101)  # more than a sixteenth of the budget: not kept
    assert memo.get("big") is None and len(memo) == 3
    memo.clear()
    for k in range(3):
        memo.put(k, k, 90)
    memo.put("next", 1, 90)  # 360 bytes would fit, but four entries would not
    assert memo.get(0) is None and memo.get("next") == 1 and memo.nbytes == 270
    memo = F._Memo(100, budget=1600)
    for k in range(20):
        memo.put(k, k, 100)
    assert memo.nbytes <= 1600 and len(memo) == 16 and memo.get(19) == 19 and memo.get(3) is None
    memo.put(19, "again", 50)  # a key put again replaces its entry, and its size
    assert memo.get(19) == "again" and len(memo) == 16 and memo.nbytes == 15 * 100 + 50
    memo.put(18, "too big", 1000)  # replaced by nothing: the old entry goes too
    assert memo.get(18) is None and len(memo) == 15 and memo.nbytes == 14 * 100 + 50


def test_a_cached_deduplication_numbers_its_dominating_indicators_from_where_the_model_is():
    # The same requests deduplicated with the model at other sizes (the cache filled by the first):
    # the dominating indicators are the next variables each time, as the reference adds them.
    from hypercheck.solve.encode.context import Context

    t = np.array([3, 0, 0, 1, 2, 2, 3])
    ind = np.array([4, 5, 6, ONE, 7, 8, 9])  # steps 0, 2 and 3 asked twice: a dominating indicator each
    F._DEDUPED.clear()
    for offset in (10, 25, 10):
        made = []
        for dedupe in (F._FormulaEncoder._dedupe, _dedupe_reference):
            ctx = Context()
            ctx.builder.add_vars(offset, 0.0, 1.0)
            out = dedupe(F._FormulaEncoder(ctx, None, None), t.copy(), ind.copy())
            made.append((out, ctx.builder.build()))
        (got, ours), (want, ref) = made
        assert all(np.array_equal(g, w) for g, w in zip(got, want, strict=True))
        assert ours.n_vars == ref.n_vars == offset + 3
        _assert_same_milp(ours, ref)


def _linear_specs() -> list[str]:
    rng = random.Random(11)
    out = []
    for _ in range(8):
        text, states, dim = SYSTEMS[rng.choice(["walk", "jumpy", "plane"])]
        body = FormulaGen(rng, ["a", "b"], states, dim, 3).formula(3, rng.randint(2, 6))
        out.append(text + f"horizon 4\ntolerance 0.5\nformula exists a. exists b. {body}\nmaximize robustness\n")
    out.append(double_integrator() + "horizon 8\nregion G = box(pos: [7, 8] x [8, 9])\nformula exists a. exists b."
               " F[0, 8] (a.pos in G) & G[0, 8] (b.pos not in G) & F[2, 3] (a.pos == b.pos)\ntolerance 0.1\n"
               "minimize pathlength(a.pos) - 0.1 * robustness\n")
    return out


def test_the_pairs_are_deduplicated_as_the_reference_implementation_does(monkeypatch):
    problems = []
    for text in _linear_specs():
        spec = api.loads(text)
        n, inst = instances_of(spec, {})
        problems.append((Problem(spec, spec.body, n, inst, spec.objective), None))
    spec = _spec("specs/paper/anonymity3.hstl")
    n, inst = instances_of(spec, {})
    problems.append((Problem(spec, spec.body, n, inst, spec.objective), _reference(spec, n, 4)))
    for p, ref in problems:
        F._DEDUPED.clear()
        cold = encode(p, mode=Linearised(ref), margins=Margins("shared", 0.0), cuts=True).milp
        warm = encode(p, mode=Linearised(ref), margins=Margins("shared", 0.0), cuts=True).milp  # from the cache
        with monkeypatch.context() as m:
            m.setattr(F._FormulaEncoder, "_dedupe", _dedupe_reference)
            want = encode(p, mode=Linearised(ref), margins=Margins("shared", 0.0), cuts=True).milp
        _assert_same_milp(cold, want)
        _assert_same_milp(warm, want)


# ---------------------------------------------------------------- warm starts


def test_a_warm_started_exact_solve_reaches_the_cold_optimum():
    # A start changes where the search begins, never the optimum of an exact (linear) MILP:
    # started from another model's solution (feasible or not here) or from all-ones binaries.
    highs = backends.get("highs")
    checked = 0
    for text in _linear_specs():
        spec = api.loads(text)
        n, inst = instances_of(spec, {})
        p = Problem(spec, spec.body, n, inst, spec.objective)
        limits = Limits.of(spec.options, solver="highs")
        milp = encode(p, margins=Margins("shared", 0.0)).milp
        other = encode(p, margins=Margins("split", 0.0, 0.0)).milp
        cold = highs.solve(milp, limits)
        if cold.status.value != "optimal" or other.n_vars != milp.n_vars:
            continue
        starts = [np.ones(milp.n_vars)]
        res_other = highs.solve(other, limits)
        if res_other.has_solution:
            starts.append(res_other.x)
        for s in starts:
            warm = highs.solve(milp, limits, hint=Hint(start=s))
            assert warm.status.value == "optimal"
            tol = 2 * limits.mip_gap * max(1.0, abs(cold.objective)) + 1e-7
            assert abs(warm.objective - cold.objective) <= tol
            checked += 1
    assert checked >= 5
