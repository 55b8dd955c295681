"""Core formula and system to a MILP, and a solution vector back to named traces.

The encoding follows Raman et al. (the seed paper's reference [raman2014model])
with the refinements that make it small:

* the formula is put in negation normal form once, so every subformula has
  one polarity and only the "indicator = 1 implies the subformula holds"
  direction is encoded;
* a subformula is requested at a set of (time, indicator) pairs; conjunctions
  and ``G`` pass their indicator on (no variable), disjunctions and ``F`` choose
  with binaries (n - 1 of them for n alternatives, the last indicator can stay
  continuous), and a (subformula, time) requested under several indicators is
  encoded once under a continuous indicator that dominates them all;
* an atom (a box, a polytope, an equality) is a conjunction of rows under one
  indicator: a box in a disjunction costs one indicator, not one per face;
* each row's big-M is its own: the margin's upper bound minus the row's lower
  bound over the variable bounds (state bounds intersected with intervals
  propagated through the dynamics); rows that always hold are dropped, rows
  that can never hold force their indicator to 0;
* rows over fixed traces only (counterexamples, given signals) are constants:
  they need no variables, only a bound on the margin where they must hold.

Robustness is a margin variable ``rho``: every atom row must be ``>= rho``
when its indicator is 1.  In ``shared`` mode one margin serves all rows, so
``max rho`` is exactly the best plan's robustness (for linear dynamics and
affine rows).  In ``split`` mode equality rows get their own margin with a
floor, because an equality's robustness is capped by the tolerance and would
otherwise cap the region margin too.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from .. import core as C
from ..core.normal import nnf, simplify
from ..core.walk import atoms, children
from ..errors import EncodingError
from ..core.expr import derivative, evaluate, linear_form, variables
from ..semantics.linearise import linearise_rollout
from .milp import MILP, Builder
from ..semantics.simulate import discrete_affine_model

ONE = -1  # the indicator of something that must hold
_SLACK = 1e-9  # relative widening of computed bounds (rounding), never a change of meaning
_INF_BOUND = 1e9  # bounds beyond this are treated as absent when computing big-M


class NeedsLinearisation(Exception):
    """The dynamics or a row is nonlinear and no reference trajectory was given."""


@dataclass(frozen=True)
class Instance:
    """One copy of the body: for each prefix position, a decision trace (int) or fixed states (N+1, nx)."""

    sources: tuple


@dataclass(frozen=True)
class Reference:
    """Reference rollouts of the decision traces (for linearisation) and the trust region on inputs."""

    x: np.ndarray  # (n_dec, N+1, nx)
    u: np.ndarray  # (n_dec, N, nu)
    radius: np.ndarray | None = None  # (nu,) absolute trust-region half-width on inputs; None: no limit
    state_radius: np.ndarray | None = None  # (nx,) the same for states (inf: unlimited)


@dataclass(frozen=True)
class Margins:
    mode: Literal["shared", "split"] = "shared"
    region_floor: float | None = None  # lower bound of the (shared or region) margin
    equal_floor: float | None = None  # split mode: lower bound of the equality margin
    cap: float | None = None  # upper bound of the margins: any plan with this margin will do


@dataclass
class Encoding:
    """The MILP and what is needed to read a solution back."""

    milp: MILP
    n_decision: int
    horizon: int
    system: C.System
    infeasible: str | None = None  # set when the bounds alone make the formula false
    linearised: bool = False

    def decode(self, sol: np.ndarray) -> dict:
        """Inputs (rounded to their domains), initial states and margins of a solution vector."""
        g = self.milp.groups
        us, x0s, xs = [], [], []
        for d in range(self.n_decision):
            u = sol[g[f"u{d}"]] if self.system.inputs else np.zeros((self.horizon, 0))
            u = np.array(u, dtype=float).reshape(self.horizon, len(self.system.inputs))
            for k, decl in enumerate(self.system.inputs):
                if decl.domain == "int":
                    u[:, k] = np.round(u[:, k])
                elif decl.domain == "set":
                    vals = np.array(decl.values)
                    u[:, k] = vals[np.argmin(np.abs(u[:, k][:, None] - vals[None, :]), axis=1)]
                else:
                    u[:, k] = np.clip(u[:, k], decl.lo, decl.hi)
            x = np.array(sol[g[f"x{d}"]], dtype=float)
            us.append(u)
            xs.append(x)
            # The solver's start can sit a feasibility tolerance outside the initial box.
            x0s.append(np.clip(x[0], self.system.init.lo, self.system.init.hi))
        out = {"u": np.array(us), "x0": np.array(x0s), "x_model": np.array(xs)}
        out["rho"] = float(sol[g["rho"]][0])
        out["rho_eq"] = float(sol[g["rho_eq"]][0]) if "rho_eq" in g else out["rho"]
        return out


def _topological(root: C.Formula) -> list[C.Formula]:
    """Distinct subformulas (by value), every node before its children."""
    order: list[C.Formula] = []
    state: dict[C.Formula, int] = {}
    stack = [(root, False)]
    while stack:
        node, done = stack.pop()
        if done:
            state[node] = 2
            order.append(node)
            continue
        if node in state:
            continue
        state[node] = 1
        stack.append((node, True))
        for ch in children(node):
            if ch not in state:
                stack.append((ch, False))
    order.reverse()
    return order


# ---------------------------------------------------------------------------
# The encoder


@dataclass
class _RowBlock:
    cols: np.ndarray  # (n, k) variable indices, -1 unused
    vals: np.ndarray  # (n, k)
    const: np.ndarray  # (n,)
    lo: np.ndarray  # (n,) lower bound of the row's value over the variable bounds
    hi: np.ndarray  # (n,)
    ind: np.ndarray  # (n,) indicator, ONE for must-hold
    equal: bool  # an equality row (its own margin in split mode)


class _Encoder:
    def __init__(self, spec: C.Spec, body: C.Formula, n_decision: int, instances, reference: Reference | None,
                 margins: Margins):
        self.spec = spec
        self.sys = spec.system
        self.N = spec.horizon
        self.body = body
        self.n_dec = n_decision
        self.instances = list(instances)
        self.ref = reference
        self.margins = margins
        self.b = Builder()
        self.blocks: list[_RowBlock] = []
        self.infeasible: str | None = None
        self.linearised = False

    # ------------------------------------------------------------ dynamics and variables
    def dynamics(self):
        sysm = self.sys
        nx, nu, N = len(sysm.states), len(sysm.inputs), self.N
        model = discrete_affine_model(sysm)
        if model is None:
            if self.ref is None:
                raise NeedsLinearisation("the dynamics are nonlinear")
            self.linearised = True
        s_lo = np.array([s.lo for s in sysm.states])
        s_hi = np.array([s.hi for s in sysm.states])
        u_lo = np.array([u.lo for u in sysm.inputs]) if nu else np.zeros(0)
        u_hi = np.array([u.hi for u in sysm.inputs]) if nu else np.zeros(0)
        self.x_cols, self.u_cols, self.x_lo, self.x_hi = [], [], [], []
        init = sysm.init
        for d in range(self.n_dec):
            if model is None:
                A, B, c = linearise_rollout(sysm, self.ref.x[d], self.ref.u[d])
            else:
                A = np.broadcast_to(model[0], (N, nx, nx))
                B = np.broadcast_to(model[1], (N, nx, nu))
                c = np.broadcast_to(model[2], (N, nx))
            ulo_t = np.broadcast_to(u_lo, (N, nu)).copy()
            uhi_t = np.broadcast_to(u_hi, (N, nu)).copy()
            if self.ref is not None and self.ref.radius is not None:
                ulo_t = np.maximum(ulo_t, self.ref.u[d] - self.ref.radius)
                uhi_t = np.minimum(uhi_t, self.ref.u[d] + self.ref.radius)
            # Interval reachability through the (linearised) dynamics, intersected with the state bounds:
            # tighter bounds for the first steps, and so smaller big-Ms.
            lo = np.zeros((N + 1, nx))
            hi = np.zeros((N + 1, nx))
            lo[0], hi[0] = np.maximum(init.lo, s_lo), np.minimum(init.hi, s_hi)
            if self.ref is not None and self.ref.state_radius is not None:
                # The linearisation is only trusted near the reference: states that enter the
                # dynamics nonlinearly stay within the trust region (from step 1 on).
                # A reference that leaves the state bounds is pulled back into them first.
                centre = np.clip(self.ref.x[d], s_lo, s_hi)
                s_lo_t = np.maximum(s_lo, centre - self.ref.state_radius)
                s_hi_t = np.minimum(s_hi, centre + self.ref.state_radius)
            else:
                s_lo_t = np.broadcast_to(s_lo, (N + 1, nx))
                s_hi_t = np.broadcast_to(s_hi, (N + 1, nx))
            for t in range(N):
                m, r = (lo[t] + hi[t]) / 2, (hi[t] - lo[t]) / 2
                um, ur = (ulo_t[t] + uhi_t[t]) / 2, (uhi_t[t] - ulo_t[t]) / 2
                mid = A[t] @ m + B[t] @ um + c[t]
                rad = np.abs(A[t]) @ r + np.abs(B[t]) @ ur
                # Widened by a relative hair where the encoding is exact (its 'infeasible' is a
                # proof): the interval arithmetic rounds differently from the simulator, and a
                # bound a few ulps inside a true trajectory would cut it off.  A linearisation
                # proves nothing, so its bounds stay as computed.
                slack = _SLACK * (1.0 + np.abs(mid) + rad) if model is not None else 0.0
                lo[t + 1] = np.maximum(mid - rad - slack, s_lo_t[t + 1])
                hi[t + 1] = np.minimum(mid + rad + slack, s_hi_t[t + 1])
            gap = lo - hi
            if (gap > _SLACK * (1.0 + np.abs(lo) + np.abs(hi))).any():
                t_bad = int(np.argmax((gap > _SLACK * (1.0 + np.abs(lo) + np.abs(hi))).any(axis=1)))
                self.infeasible = (f"no trace stays within the state bounds up to step {t_bad}"
                                   + (" (under the linearisation)" if model is None else ""))
                hi = np.maximum(hi, lo)
            xc = self.b.add_vars((N + 1, nx), lo, hi, name=f"x{d}")
            uc = self._inputs(d, ulo_t, uhi_t)
            self.x_cols.append(xc)
            self.u_cols.append(uc)
            self.x_lo.append(lo)
            self.x_hi.append(hi)
            # x[t+1] - A x[t] - B u[t] = c, all steps and components in one block.
            if N:
                cols = [xc[1:, :, None]]
                vals = [np.ones((N, nx, 1))]
                cols.append(np.broadcast_to(xc[:-1, None, :], (N, nx, nx)))
                vals.append(-np.asarray(A))
                if nu:
                    cols.append(np.broadcast_to(uc[:, None, :], (N, nx, nu)))
                    vals.append(-np.asarray(B))
                cols = np.concatenate(cols, axis=2).reshape(N * nx, -1)
                vals = np.concatenate(vals, axis=2).reshape(N * nx, -1)
                rhs = np.asarray(c).reshape(-1)
                self.b.add_rows(cols, vals, rhs, rhs)
            if init.A:
                Ai = np.array(init.A)
                self.b.add_rows(np.broadcast_to(xc[0], Ai.shape), Ai, -np.inf, np.array(init.b))

    def _inputs(self, d: int, lo_t: np.ndarray, hi_t: np.ndarray) -> np.ndarray:
        N = self.N
        decls = self.sys.inputs
        uc = self.b.add_vars((N, len(decls)), lo_t, hi_t, name=f"u{d}")
        for k, decl in enumerate(decls):
            if decl.domain == "int":
                self.b.set_integer(uc[:, k])
            elif decl.domain == "set":
                vals = np.array(decl.values)
                steps = np.diff(vals)
                if len(vals) > 1 and np.allclose(steps, 1.0) and float(vals[0]).is_integer():
                    self.b.set_integer(uc[:, k])  # consecutive integers: the variable itself is integer
                elif len(vals) == 1:
                    pass  # lo == hi already pins it
                else:
                    lam = self.b.binaries((N, len(vals)))
                    # u = sum_j v_j lam_j and sum_j lam_j = 1: one-hot choice of a value.
                    self.b.add_rows(np.concatenate([uc[:, k:k + 1], lam], axis=1),
                                    np.concatenate([[-1.0], vals])[None, :].repeat(N, 0), 0.0, 0.0)
                    self.b.add_rows(lam, 1.0, 1.0, 1.0)
        return uc

    # ------------------------------------------------------------ formula
    def formula(self):
        for inst in self.instances:
            self._instance(inst)

    def _instance(self, inst: Instance):
        root = simplify(nnf(simplify(self.body)))
        order = _topological(root)
        requests: dict[C.Formula, list[tuple[np.ndarray, np.ndarray]]] = {n: [] for n in order}
        requests[root].append((np.array([0]), np.array([ONE])))
        for node in order:
            reqs = requests.pop(node)
            if not reqs:
                continue
            t = np.concatenate([r[0] for r in reqs])
            ind = np.concatenate([r[1] for r in reqs])
            t, ind = self._dedupe(t, ind)
            self._node(node, t, ind, inst, requests)

    def _dedupe(self, t: np.ndarray, ind: np.ndarray):
        """One indicator per requested time: ONE if any request must hold, else a dominating one."""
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
            # w >= each indicator that asks for this (subformula, time)
            self.b.add_rows(np.stack([wmap[inv[sel]], ind_r[sel]], axis=1), np.array([1.0, -1.0]), 0.0, np.inf)
        t_all = np.concatenate([must_t, ut])
        ind_all = np.concatenate([np.full(len(must_t), ONE), out_ind])
        return t_all, ind_all

    def _choose(self, ind: np.ndarray, k: int) -> np.ndarray:
        """Indicators (len(ind), k) of k alternatives, at least one of which holds when ``ind`` is 1."""
        n = len(ind)
        if k == 1:
            return ind[:, None]
        bins = self.b.binaries((n, k - 1))
        # The last alternative's indicator need not be integer: when every binary
        # is 0 the row below forces it to 1, which is all that soundness needs.
        last = self.b.add_vars((n, 1), 0.0, 1.0)
        choice = np.concatenate([bins, last], axis=1)
        cols = np.concatenate([choice, np.where(ind == ONE, -1, ind)[:, None]], axis=1)
        vals = np.concatenate([np.ones((n, k)), np.full((n, 1), -1.0)], axis=1)
        lo = np.where(ind == ONE, 1.0, 0.0)
        self.b.add_rows(cols, vals, lo, np.inf)
        return choice

    def _node(self, node, t, ind, inst, requests):
        match node:
            case C.BoolConst(True):
                return
            case C.BoolConst(False):
                self._forbid(ind, "the formula simplifies to false")
            case C.Atom():
                self._atom(node, t, ind, inst)
            case C.And(args):
                for a in args:
                    requests[a].append((t, ind))
            case C.Or(args):
                ch = self._choose(ind, len(args))
                for j, a in enumerate(args):
                    requests[a].append((t, ch[:, j]))
            case C.Always(lo, hi, a):
                ks = np.arange(lo, hi + 1)
                requests[a].append(((t[:, None] + ks[None, :]).reshape(-1), np.repeat(ind, len(ks))))
            case C.Eventually(lo, hi, a):
                ks = np.arange(lo, hi + 1)
                ch = self._choose(ind, len(ks))
                requests[a].append(((t[:, None] + ks[None, :]).reshape(-1), ch.reshape(-1)))
            case C.Until(lo, hi, a, b):
                w = hi - lo + 1
                ch = self._choose(ind, w)  # choice k: b at t+lo+k, a on [t+lo, t+lo+k]
                ks = np.arange(w)
                requests[b].append(((t[:, None] + lo + ks[None, :]).reshape(-1), ch.reshape(-1)))
                kk, jj = np.nonzero(ks[None, :] <= ks[:, None])  # pairs j <= k
                ta = (t[:, None] + lo + jj[None, :]).reshape(-1)
                ia = ch[:, kk].reshape(-1)
                requests[a].append((ta, ia))
            case _:
                raise TypeError(f"not an NNF core formula: {node!r}")

    def _forbid(self, ind: np.ndarray, why: str):
        if (ind == ONE).any():
            self.infeasible = self.infeasible or why
        free = ind[ind != ONE]
        if len(free):
            self.b.tighten_ub(free, 0.0)

    # ------------------------------------------------------------ atoms
    def _signal(self, src, v: C.Var, t: np.ndarray) -> np.ndarray:
        """Reference value of variable ``v`` (state of a trace source) at times ``t``."""
        if isinstance(src, (int, np.integer)):
            return self.ref.x[src][t, v.index]
        return src[t, v.index]

    def _atom(self, atom: C.Atom, t: np.ndarray, ind: np.ndarray, inst: Instance):
        equal = atom.kind is C.AtomKind.EQUAL
        for row in atom.rows:
            self.blocks.append(self._row(row, t, ind, inst, equal))

    def _row(self, row: C.Expr, t, ind, inst: Instance, equal: bool):
        lf = linear_form(row)
        free_vars = [v for v in variables(row) if isinstance(inst.sources[v.trace], (int, np.integer))]
        n = len(t)
        if lf is not None:
            coefs, c0 = lf
            const = np.full(n, c0)
            terms = []
            for v, c in coefs.items():
                src = inst.sources[v.trace]
                if isinstance(src, (int, np.integer)):
                    terms.append((src, v.index, np.full(n, c)))
                else:
                    const = const + c * src[t, v.index]
        else:
            if free_vars and self.ref is None:
                raise NeedsLinearisation("a predicate is nonlinear")

            def lookup(v):
                return self._signal(inst.sources[v.trace], v, t)

            with np.errstate(all="ignore"):
                value = np.broadcast_to(np.asarray(evaluate(row, lookup), dtype=float), (n,)).copy()
            const = value
            terms = []
            for v in free_vars:
                with np.errstate(all="ignore"):
                    g = np.broadcast_to(np.asarray(evaluate(derivative(row, v), lookup), dtype=float), (n,))
                src = inst.sources[v.trace]
                const = const - g * self.ref.x[src][t, v.index]
                terms.append((src, v.index, g))
            if free_vars:
                self.linearised = True
            if not np.isfinite(const).all():
                raise EncodingError("a predicate is not finite at the linearisation point (e.g. log or sqrt"
                                    " outside its domain)")
        if not terms:
            # A constant row (all its traces fixed): it still bounds the margin, rho <= const
            # where it must hold, so it is judged exactly like any other row (not by its sign,
            # which would disagree with a margin allowed to be 0).
            z = np.zeros((n, 0))
            return _RowBlock(z.astype(np.int64), z, const, const.copy(), const.copy(), ind.copy(), equal)
        cols = np.stack([self.x_cols[d][t, i] for d, i, _ in terms], axis=1)
        vals = np.stack([c for _, _, c in terms], axis=1)
        lo_v = np.stack([self.x_lo[d][t, i] for d, i, _ in terms], axis=1)
        hi_v = np.stack([self.x_hi[d][t, i] for d, i, _ in terms], axis=1)
        lo = const + np.minimum(vals * lo_v, vals * hi_v).sum(axis=1)
        hi = const + np.maximum(vals * lo_v, vals * hi_v).sum(axis=1)
        return _RowBlock(cols, vals, const, lo, hi, ind.copy(), equal)

    # ------------------------------------------------------------ margins and rows
    def emit_rows(self):
        blocks = self.blocks
        eq_split = self.margins.mode == "split"
        hi_all = [b.hi for b in blocks if not (eq_split and b.equal)]
        hi_eq = [b.hi for b in blocks if eq_split and b.equal]
        lo_all = [b.lo for b in blocks]

        def top(arrs, default):
            vals = np.concatenate(arrs) if arrs else np.zeros(0)
            vals = vals[np.isfinite(vals) & (np.abs(vals) < _INF_BOUND)]
            return float(vals.max()) if len(vals) else default

        rho_hi = max(top(hi_all, 1.0), 1e-6)
        if self.margins.cap is not None:
            rho_hi = min(rho_hi, self.margins.cap)
        rho_lo = min(-top([-x for x in lo_all], -1.0), -1e-6) if lo_all else -1.0
        r_floor = self.margins.region_floor
        rho = self.b.add_vars(1, r_floor if r_floor is not None else rho_lo, rho_hi, name="rho")
        rho_e = rho
        if eq_split and hi_eq:
            e_hi = max(top(hi_eq, 1.0), 1e-6)
            if self.margins.cap is not None:
                e_hi = min(e_hi, self.margins.cap)
            e_floor = self.margins.equal_floor
            rho_e = self.b.add_vars(1, e_floor if e_floor is not None else rho_lo, e_hi, name="rho_eq")
        for blk in blocks:
            m_var = rho_e if (eq_split and blk.equal) else rho
            m_lo, m_hi = self.b.bounds_of(m_var)
            m_lo, m_hi = float(m_lo[0]), float(m_hi[0])
            # Relative tolerance: the row bounds carry the rounding of interval arithmetic.
            impossible = blk.hi < m_lo - _SLACK * (1.0 + np.abs(blk.hi) + np.abs(blk.const))
            if impossible.any():
                self._forbid(blk.ind[impossible], "a predicate cannot reach the required margin within the bounds")
            keep = (blk.lo < m_hi) & ~impossible  # rows that can fail under the margin's range
            if not keep.any():
                continue
            cols, vals, const = blk.cols[keep], blk.vals[keep], blk.const[keep]
            ind, lo = blk.ind[keep], blk.lo[keep]
            must = ind == ONE
            M = np.where(must, 0.0, m_hi - lo)
            self.b.big_ms.append(M[~must])
            # sum c x - rho - M ind >= -const - M
            n = len(ind)
            cols = np.concatenate([cols, np.full((n, 1), m_var[0]), np.where(must, -1, ind)[:, None]], axis=1)
            vals = np.concatenate([vals, np.full((n, 1), -1.0), -M[:, None]], axis=1)
            self.b.add_rows(cols, vals, -const - M, np.inf)

    # ------------------------------------------------------------ objective
    def objective(self, phase_one: bool):
        rho = self.b.groups["rho"]
        if phase_one or self.user_objective is None:
            self.b.add_objective(rho, -1.0)
            return
        obj = self.user_objective
        K = C.ObjectiveTermKind
        for term in obj.terms:
            if term.kind is K.ROBUSTNESS:
                if term.formula is not None:
                    raise EncodingError("robustness(subformula) in the objective is not supported by the"
                                        " encoder yet; use 'robustness' (of the whole formula)")
                self.b.add_objective(rho, term.coef)
                continue
            if term.coef < 0:
                raise EncodingError(f"{term.kind.value} can only be minimised (it is a norm); its coefficient"
                                    " in the minimisation is negative")
            d = self._decision_of(term.trace)
            if d is None:
                continue  # a fixed trace: the term is a constant
            if term.kind is K.PATHLENGTH:
                rows = []
                for e in term.exprs:
                    lf = linear_form(e)
                    if lf is None:
                        raise EncodingError("pathlength(...) needs an output that is affine in the states")
                    rows.append(lf)
                self._norm_term(term, d, rows)
            else:
                self._norm_term(term, d, None)
        self.b.c0 += obj.constant

    def _decision_of(self, trace: int) -> int | None:
        src = self.instances[0].sources[trace]
        return int(src) if isinstance(src, (int, np.integer)) else None  # a fixed trace: a constant

    def _norm_term(self, term, d, rows):
        N = self.N
        if rows is None:  # effort: |u[t, k]|
            sig_cols = self.u_cols[d][:, list(term.inputs)]  # (N, m)
            diffs = [(sig_cols[:, j:j + 1], np.ones((N, 1)), 0.0) for j in range(sig_cols.shape[1])]
        else:  # pathlength: |y[t+1] - y[t]| per output component
            diffs = []
            for coefs, _ in rows:
                cs = [(v.index, c) for v, c in coefs.items()]
                xc = self.x_cols[d]
                cols = np.concatenate([xc[1:, [i for i, _ in cs]], xc[:-1, [i for i, _ in cs]]], axis=1)
                vals = np.concatenate([np.array([c for _, c in cs]), -np.array([c for _, c in cs])])
                diffs.append((cols, np.broadcast_to(vals, cols.shape), 0.0))
        if term.norm == "1":
            for cols, vals, _ in diffs:
                s = self.b.add_vars(N, 0.0, np.inf)
                self._abs_rows(s, cols, vals)
                self.b.add_objective(s, term.coef)
        else:
            s = self.b.add_vars(N, 0.0, np.inf)
            for cols, vals, _ in diffs:
                self._abs_rows(s, cols, vals)
            self.b.add_objective(s, term.coef)

    def _abs_rows(self, s, cols, vals):
        # s >= +e and s >= -e
        n = len(s)
        c = np.concatenate([s[:, None], cols], axis=1)
        self.b.add_rows(c, np.concatenate([np.ones((n, 1)), -vals], axis=1), 0.0, np.inf)
        self.b.add_rows(c, np.concatenate([np.ones((n, 1)), vals], axis=1), 0.0, np.inf)


_SPEC_OBJECTIVE = object()


def encode(spec: C.Spec, n_decision: int, instances, *, body: C.Formula | None = None,
           reference: Reference | None = None, margins: Margins = Margins(), phase_one: bool = True,
           objective=_SPEC_OBJECTIVE) -> Encoding:
    """The MILP asking the decision traces to satisfy every instance of the body.

    Raises :class:`NeedsLinearisation` when the dynamics or a predicate is
    nonlinear and no ``reference`` is given.
    """
    enc = _Encoder(spec, body if body is not None else spec.body, n_decision, instances, reference, margins)
    enc.user_objective = spec.objective if objective is _SPEC_OBJECTIVE else objective
    enc.dynamics()
    enc.formula()
    enc.emit_rows()
    enc.objective(phase_one)
    return Encoding(enc.b.build(), n_decision, spec.horizon, spec.system, enc.infeasible, enc.linearised)


def formula_is_affine(f: C.Formula) -> bool:
    """True when every atom row of ``f`` is affine in the states."""
    return all(linear_form(r) is not None for a in atoms(f) for r in a.rows)
