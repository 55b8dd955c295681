"""Stage 1, relaxed: a sound linear over-approximation of nonlinear dynamics (a factorable relaxation).

Global solvers bound a nonlinear function by walking its expression DAG: every
nonlinear node gets an auxiliary variable and linear rows valid over the interval
its arguments range over.  This module does that for the one-step map of the
system, step by step over the horizon:

* the states' intervals are propagated through the map by outward-rounded
  interval arithmetic (:mod:`hypercheck.core.interval`) and intersected with the
  state bounds;
* ``a * b`` (two non-constant factors) gets McCormick's four rows;
* a univariate node ``f(z)`` (``sin``, ``cos``, ``tan``, ``exp``, ``log``,
  ``sqrt``, ``abs``, a constant power, ``1 / z``) gets, over ``[l, h]``: where ``f``
  is convex there, the secant above and tangents at ``l``, the midpoint and ``h``
  below (concave: the other way round); elsewhere (an inflection inside, as for
  ``sin`` over an interval holding 0) the secant shifted both ways by
  ``K (h - l)^2 / 8``, where ``K`` bounds ``|f''|`` on the interval, which is the
  largest distance from a C2 function to its secant.  The node's interval bounds
  its variable too;
* every row is loosened by a relative 1e-9, more than the rounding of the
  simulator and of the coefficients computed here.

So every true trajectory, with its nodes' values, satisfies every row: the MILP's
feasible set contains all of them, and its infeasibility is a proof.  A feasible
solution may be spurious; :func:`refine` then splits the interval of the node
whose rows are loosest at it (a disjunction of pieces with one binary each, each
piece with its own rows), and the caller solves again.

A node over an unbounded interval (``tan`` across a pole, ``log`` at 0, a
division by an interval holding 0) or a variable exponent cannot be relaxed:
:class:`RelaxationError` says which, and the caller falls back to its other answers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ... import core as C
from ... import tolerances
from ...core.expr import substitute
from ...core.interval import binary, interval, power, unary
from .context import Context
from .dynamics import StateVars, _input_vars

ROW_SLACK = tolerances.RELAXATION_ROW_SLACK  # relative loosening of every relaxation row


class RelaxationError(Exception):
    """The dynamics have a node that cannot be relaxed soundly over its interval."""


@dataclass(frozen=True)
class _Lin:
    """An affine form ``vals . x[cols] + const`` with an enclosure ``[lo, hi]`` of its value."""

    cols: np.ndarray
    vals: np.ndarray
    const: float
    lo: float
    hi: float

    @property
    def constant(self) -> bool:
        return len(self.cols) == 0

    def value(self, x: np.ndarray) -> float:
        return float(self.vals @ x[self.cols] + self.const) if len(self.cols) else self.const


def _const(v: float, lo: float | None = None, hi: float | None = None) -> _Lin:
    z = np.zeros(0, dtype=np.int64)
    return _Lin(z, np.zeros(0), float(v), float(v if lo is None else lo), float(v if hi is None else hi))


def _scale(a: _Lin, k: float) -> _Lin:
    lo, hi = binary("*", a.lo, a.hi, k, k)
    return _Lin(a.cols, a.vals * k, a.const * k, float(lo), float(hi))


def _sum(a: _Lin, b: _Lin, sign: float = 1.0) -> _Lin:
    lo, hi = binary("+" if sign > 0 else "-", a.lo, a.hi, b.lo, b.hi)
    return _Lin(np.concatenate([a.cols, b.cols]), np.concatenate([a.vals, sign * b.vals]),
                a.const + sign * b.const, float(lo), float(hi))


@dataclass(frozen=True)
class Node:
    """A relaxed nonlinear node, for refinement: its key, auxiliary column and arguments."""

    key: tuple  # (trace, step, update component, node number)
    op: str  # "*" or a univariate function name ("pow:k" for a constant power, "recip")
    w: int
    args: tuple[_Lin, ...]  # (z,) or (a, b)
    split: int  # which argument the pieces partition
    pieces: tuple[float, ...]  # breakpoints inside the split argument's interval
    lams: tuple[int, ...] = ()  # the pieces' binaries (none for one piece)

    def true_value(self, x: np.ndarray) -> float:
        vals = [a.value(x) for a in self.args]
        if self.op == "*":
            return vals[0] * vals[1]
        with np.errstate(all="ignore"):
            return float(_functions(self.op)[0](np.float64(vals[0])))

    def gap(self, x: np.ndarray) -> float:
        """How far the auxiliary variable is from the node's true value at the solution ``x``."""
        v = self.true_value(x)
        return abs(float(x[self.w]) - v) if np.isfinite(v) else np.inf


# name: (f, f', enclosure of f'' over [l, h])
_FUNCS = {
    "sin": (np.sin, np.cos, lambda l, h: unary("neg", *unary("sin", l, h))),
    "cos": (np.cos, lambda z: -np.sin(z), lambda l, h: unary("neg", *unary("cos", l, h))),
    "tan": (np.tan, lambda z: 1.0 + np.tan(z) ** 2, lambda l, h: _tan2(l, h)),
    "exp": (np.exp, np.exp, lambda l, h: unary("exp", l, h)),
    "log": (np.log, lambda z: 1.0 / z, lambda l, h: (-np.inf, 0.0)),
    "sqrt": (np.sqrt, lambda z: 0.5 / np.sqrt(z), lambda l, h: (-np.inf, 0.0)),
    "abs": (np.abs, np.sign, lambda l, h: (0.0, 0.0)),
    "recip": (lambda z: 1.0 / z, lambda z: -1.0 / z ** 2, lambda l, h: binary("/", 2.0, 2.0, *power(l, h, 3))),
}


def _inflections(op: str, lo: float, hi: float) -> list[float]:
    """Where ``op``'s second derivative changes sign inside ``(lo, hi)``."""
    if op in ("sin", "tan", "cos"):
        shift = np.pi / 2 if op == "cos" else 0.0  # sin, tan: k pi; cos: pi/2 + k pi
        if not (np.isfinite(lo) and np.isfinite(hi)) or hi - lo > 200 * np.pi:
            return []
        k0, k1 = int(np.ceil((lo - shift) / np.pi)), int(np.floor((hi - shift) / np.pi))
        return [shift + k * np.pi for k in range(k0, k1 + 1) if lo < shift + k * np.pi < hi]
    if op.startswith("pow:"):
        k = float(op.split(":", 1)[1])
        if k.is_integer() and int(k) % 2 == 1 and k > 1 and lo < 0 < hi:
            return [0.0]
    return []


def _tan2(l, h):
    # tan'' = 2 tan (1 + tan^2), increasing in tan.
    t_lo, t_hi = unary("tan", l, h)
    g = lambda t: 2 * t * (1 + t * t)  # noqa: E731
    return g(t_lo), g(t_hi)


def _functions(op: str):
    if op in _FUNCS:
        return _FUNCS[op]
    k = float(op.split(":", 1)[1])
    return (lambda z: np.power(z, k), lambda z: k * np.power(z, k - 1),
            lambda l, h: binary("*", k * (k - 1), k * (k - 1), *power(l, h, k - 2)))


def _enclosure(op: str, l: float, h: float) -> tuple[float, float]:
    if op == "recip":
        lo, hi = binary("/", 1.0, 1.0, l, h)
    elif op.startswith("pow:"):
        lo, hi = power(l, h, float(op.split(":", 1)[1]))
    else:
        lo, hi = unary(op, l, h)
    return float(lo), float(hi)


def _lines(op: str, l: float, h: float) -> list[tuple[int, float, float]]:
    """Lines ``(sense, slope, intercept)`` with ``f(z) >= slope z + intercept`` (sense 1) or ``<=`` (-1) on [l, h]."""
    f, df, ddf = _functions(op)
    with np.errstate(all="ignore"):
        fl, fh = float(f(np.float64(l))), float(f(np.float64(h)))
        if not (np.isfinite(fl) and np.isfinite(fh)) or not 1e-12 * (1 + abs(l) + abs(h)) < h - l < 1e12:
            return []  # the node's interval alone bounds it (a point, or too wide for useful lines)
        s = (fh - fl) / (h - l)
        k_lo, k_hi = (float(v) for v in ddf(np.float64(l), np.float64(h)))
        tol = ROW_SLACK * (1 + abs(fl) + abs(fh) + abs(s) * (abs(l) + abs(h)))
        secant = (s, fl - s * l)
        tangents = []
        for p in (l, (l + h) / 2, h):
            d = float(df(np.float64(p)))
            fp = float(f(np.float64(p)))
            if np.isfinite(d) and np.isfinite(fp):
                t_tol = ROW_SLACK * (1 + abs(fp) + abs(d) * (abs(p) + abs(l) + abs(h)))
                tangents.append((d, fp - d * p, t_tol))
    out: list[tuple[int, float, float]] = []
    if k_lo >= 0:  # convex: under the secant, above every tangent
        out.append((-1, secant[0], secant[1] + tol))
        out += [(1, d, c - t) for d, c, t in tangents]
    elif k_hi <= 0:  # concave
        out.append((1, secant[0], secant[1] - tol))
        out += [(-1, d, c + t) for d, c, t in tangents]
    else:
        K = max(abs(k_lo), abs(k_hi))
        if np.isfinite(K):
            e = K * (h - l) ** 2 / 8
            out += [(1, secant[0], secant[1] - e - tol), (-1, secant[0], secant[1] + e + tol)]
    return out


class _Rows:
    """Relaxation rows collected for one batch: ``lo <= sum vals x[cols] <= hi``."""

    def __init__(self):
        self.rows: list[tuple[list[int], list[float], float, float]] = []

    def line(self, w: int, terms: list[tuple[float, _Lin]], const: float, sense: int,
             lam: int | None = None, w_bounds: tuple[float, float] = (0.0, 0.0)) -> None:
        """``w - sum c * lin >= const`` (sense 1) or ``<=`` (sense -1); under binary ``lam`` when given."""
        cols, vals = [w], [1.0]
        shift = 0.0
        lo_full, hi_full = w_bounds
        for c, lin in terms:
            cols += lin.cols.tolist()
            vals += (-c * lin.vals).tolist()
            shift += c * lin.const
            a, b = -c * lin.lo, -c * lin.hi
            lo_full += min(a, b)
            hi_full += max(a, b)
        rhs = const + shift  # sum over the columns only
        if lam is not None:
            # Relaxed by M (1 - lam): M is how far the row's left side can be from the bound over the
            # box. The bound with lam = 0 is the box's own (lo_full, hi_full), written as it is: as
            # const - M it would carry the rounding of M, which with a large M (a far piece) can
            # exceed the slack and cut off true points. M is rounded towards 0, so that with lam = 1
            # the bound is at most as strong as const.
            if sense > 0:
                base = min(lo_full, const)
                M = max(0.0, float(np.nextafter(const - base, 0.0)))
                cols.append(lam)
                vals.append(-M)
            else:
                base = max(hi_full, const)
                M = max(0.0, float(np.nextafter(base - const, 0.0)))
                cols.append(lam)
                vals.append(M)
            rhs = base + shift
        if sense > 0:
            self.rows.append((cols, vals, rhs, np.inf))
        else:
            self.rows.append((cols, vals, -np.inf, rhs))

    def flush(self, ctx: Context) -> None:
        if not self.rows:
            return
        width = max(len(c) for c, _, _, _ in self.rows)
        cols = np.full((len(self.rows), width), -1, dtype=np.int64)
        vals = np.zeros((len(self.rows), width))
        for r, (c, v, _, _) in enumerate(self.rows):
            cols[r, :len(c)] = c
            vals[r, :len(v)] = v
        lo = np.array([r[2] for r in self.rows])
        hi = np.array([r[3] for r in self.rows])
        ctx.builder.add_rows(cols, vals, lo, hi)
        self.rows = []


class _Relaxer:
    def __init__(self, ctx: Context, splits: dict):
        self.ctx = ctx
        self.b = ctx.builder
        self.splits = splits
        self.rows = _Rows()
        self.nodes: list[Node] = []

    def expr(self, e: C.Expr, env, key: tuple, memo: dict) -> _Lin:
        if e in memo:
            return memo[e]
        out = self._expr(e, env, key, memo)
        if not (np.isfinite(out.lo) and np.isfinite(out.hi)):
            raise RelaxationError(f"cannot relax the dynamics: a term is unbounded over the states' intervals"
                                  f" (step {key[1]}); tighten the state bounds")
        memo[e] = out
        return out

    def _expr(self, e, env, key, memo) -> _Lin:
        match e:
            case C.Const(v):
                return _const(v)
            case C.Var():
                return env(e)
            case C.Unary("neg", a):
                return _scale(self.expr(a, env, key, memo), -1.0)
            case C.Unary(op, a):
                return self.univariate(op, self.expr(a, env, key, memo), key + (len(memo),))
            case C.Binary("+", a, b) | C.Binary("-", a, b):
                return _sum(self.expr(a, env, key, memo), self.expr(b, env, key, memo), 1.0 if e.op == "+" else -1.0)
            case C.Binary("*", a, b):
                la, lb = self.expr(a, env, key, memo), self.expr(b, env, key, memo)
                if la.constant:
                    return _scale(lb, la.const)
                if lb.constant:
                    return _scale(la, lb.const)
                return self.product(la, lb, key + (len(memo),))
            case C.Binary("/", a, b):
                la, lb = self.expr(a, env, key, memo), self.expr(b, env, key, memo)
                if lb.constant:
                    if lb.const == 0:
                        raise RelaxationError(f"cannot relax the dynamics: a division by 0 (step {key[1]})")
                    return _scale(la, 1.0 / lb.const)
                if lb.lo <= 0 <= lb.hi:
                    raise RelaxationError(f"cannot relax the dynamics: a divisor's interval holds 0 (step {key[1]})")
                r = self.univariate("recip", lb, key + (len(memo), "r"))
                return _scale(r, la.const) if la.constant else self.product(la, r, key + (len(memo),))
            case C.Binary("^", a, C.Const(k)):
                la = self.expr(a, env, key, memo)
                if k == 1:
                    return la
                if k == 0:
                    return _const(1.0)
                return self.univariate(f"pow:{float(k)!r}", la, key + (len(memo),))
            case C.Binary("^", _, _):
                raise RelaxationError("cannot relax the dynamics: a power with a variable exponent")
        raise TypeError(f"not a core expression: {e!r}")

    def _pieces(self, key, lo: float, hi: float, op: str | None = None) -> tuple[float, ...]:
        """Breakpoints inside ``(lo, hi)``: the refinement's splits, and ``op``'s inflection points."""
        points = set(p for p in self.splits.get(key, ()) if lo < p < hi)
        if op is not None:
            points |= set(_inflections(op, lo, hi))
        # Breakpoints closer than a hair give a piece the solver cannot tell from a point.
        out: list[float] = []
        for p in sorted(points):
            if p - (out[-1] if out else lo) > 1e-9 * (1 + abs(p)) and hi - p > 1e-9 * (1 + abs(p)):
                out.append(p)
        return tuple(out)

    def univariate(self, op: str, z: _Lin, key: tuple) -> _Lin:
        f_lo, f_hi = _enclosure(op, z.lo, z.hi)
        if not (np.isfinite(f_lo) and np.isfinite(f_hi)):
            name = op.split(":")[0]
            raise RelaxationError(f"cannot relax {name} over [{z.lo:.6g}, {z.hi:.6g}]: it is unbounded there")
        if z.constant:
            with np.errstate(all="ignore"):
                v = float(_functions(op)[0](np.float64(z.const)))
            return _const(v, f_lo, f_hi)
        w = int(self.b.add_vars(1, f_lo, f_hi)[0])
        # Split where the curvature changes sign too: each piece is then convex or concave,
        # and its rows are tight at its ends (a secant through them, tangents at them).
        cuts = self._pieces(key, z.lo, z.hi, op)
        bounds = (z.lo,) + cuts + (z.hi,)
        lams: list[int] = []
        if not cuts:
            for sense, slope, c in _lines(op, z.lo, z.hi):
                self.rows.line(w, [(slope, z)], c, sense)
        else:
            lams = self._choice(z, bounds)
            for lam, pl, ph in zip(lams, bounds[:-1], bounds[1:]):
                for sense, slope, c in _lines(op, pl, ph):
                    self.rows.line(w, [(slope, z)], c, sense, lam, (f_lo, f_hi))
                # The piece's own enclosure bounds w there.
                p_lo, p_hi = _enclosure(op, pl, ph)
                self.rows.line(w, [], p_lo, 1, lam, (f_lo, f_hi))
                self.rows.line(w, [], p_hi, -1, lam, (f_lo, f_hi))
        self.nodes.append(Node(key, op, w, (z,), 0, cuts, tuple(lams)))
        return _Lin(np.array([w]), np.array([1.0]), 0.0, f_lo, f_hi)

    def product(self, a: _Lin, b: _Lin, key: tuple) -> _Lin:
        w_lo, w_hi = (float(v) for v in binary("*", a.lo, a.hi, b.lo, b.hi))
        w = int(self.b.add_vars(1, w_lo, w_hi)[0])
        split = 0 if (a.hi - a.lo) >= (b.hi - b.lo) else 1
        s = (a, b)[split]
        cuts = self._pieces(key, s.lo, s.hi)
        bounds = (s.lo,) + cuts + (s.hi,)
        lams = self._choice(s, bounds) if cuts else [None]
        for lam, pl, ph in zip(lams, bounds[:-1], bounds[1:]):
            al, ah, bl, bh = (pl, ph, b.lo, b.hi) if split == 0 else (a.lo, a.hi, pl, ph)
            tol = ROW_SLACK * (1 + abs(al * bl) + abs(ah * bh) + abs(al * bh) + abs(ah * bl))
            # McCormick: w >= al b + bl a - al bl, w >= ah b + bh a - ah bh,
            #            w <= ah b + bl a - ah bl, w <= al b + bh a - al bh.
            for sense, ca, cb, c0 in ((1, bl, al, -al * bl), (1, bh, ah, -ah * bh),
                                      (-1, bl, ah, -ah * bl), (-1, bh, al, -al * bh)):
                self.rows.line(w, [(ca, a), (cb, b)], c0 - sense * tol, sense, lam, (w_lo, w_hi))
        self.nodes.append(Node(key, "*", w, (a, b), split, cuts, tuple(x for x in lams if x is not None)))
        return _Lin(np.array([w]), np.array([1.0]), 0.0, w_lo, w_hi)

    def _choice(self, z: _Lin, bounds: tuple[float, ...]) -> list[int]:
        """One binary per piece ``[bounds[k], bounds[k+1]]``, exactly one on, and ``z`` in the piece that is."""
        n = len(bounds) - 1
        lams = [int(v) for v in self.b.binaries(n)]
        self.b.add_rows(np.array([lams]), 1.0, 1.0, 1.0)
        for lam, pl, ph in zip(lams, bounds[:-1], bounds[1:]):
            self._in_piece(z, lam, pl, ph)  # lam = 1  =>  pl <= z <= ph
        return lams

    def _in_piece(self, z: _Lin, lam: int, pl: float, ph: float) -> None:
        # z - (pl - z.lo) lam >= z.lo   and   z + (z.hi - ph) lam <= z.hi   (over the columns of z)
        cols = z.cols.tolist() + [lam]
        lo_row = (cols, z.vals.tolist() + [-(pl - z.lo)], z.lo - z.const, np.inf)
        hi_row = (cols, z.vals.tolist() + [z.hi - ph], -np.inf, z.hi - z.const)
        self.rows.rows += [lo_row, hi_row]


def step_exprs(system: C.System) -> tuple[C.Expr, ...]:
    """The one-step map ``x[t+1] = F(x[t], u[t])`` as expressions (continuous time: its Euler or RK4 step)."""
    f = system.update
    if system.time == "discrete":
        return tuple(f)
    if system.method not in ("euler", "rk4"):
        raise RelaxationError(f"cannot relax the '{system.method}' discretisation of nonlinear dynamics")
    assert system.step is not None  # continuous time: the checker always gives a step
    h = float(system.step)
    nx = len(system.states)
    x = [C.Var("x", i) for i in range(nx)]

    def field_at(states):
        return [substitute(e, lambda v: states[v.index] if v.kind == "x" else v) for e in f]

    def axpy(a: float, k, y):
        return [C.Binary("+", yi, C.Binary("*", C.Const(a), ki)) for yi, ki in zip(y, k)]

    if system.method == "euler":
        return tuple(axpy(h, field_at(x), x))
    k1 = field_at(x)
    k2 = field_at(axpy(h / 2, k1, x))
    k3 = field_at(axpy(h / 2, k2, x))
    k4 = field_at(axpy(h, k3, x))
    total = [C.Binary("+", C.Binary("+", a, C.Binary("*", C.Const(2.0), b)),
                      C.Binary("+", C.Binary("*", C.Const(2.0), c), d)) for a, b, c, d in zip(k1, k2, k3, k4)]
    return tuple(axpy(h / 6, total, x))


def add_relaxed_dynamics(ctx: Context, system: C.System, horizon: int, n_decision: int,
                         splits: dict) -> tuple[StateVars, tuple[Node, ...]]:
    """Variables and relaxed dynamics rows for ``n_decision`` traces; the relaxed nodes, for refinement."""
    F = step_exprs(system)
    nx, nu, N = len(system.states), len(system.inputs), horizon
    s_lo = np.array([s.lo for s in system.states])
    s_hi = np.array([s.hi for s in system.states])
    u_lo = np.array([u.lo for u in system.inputs]) if nu else np.zeros(0)
    u_hi = np.array([u.hi for u in system.inputs]) if nu else np.zeros(0)
    init = system.init
    rel = _Relaxer(ctx, splits)
    xs, us, los, his = [], [], [], []
    for d in range(n_decision):
        lo = np.zeros((N + 1, nx))
        hi = np.zeros((N + 1, nx))
        lo[0], hi[0] = np.maximum(init.lo, s_lo), np.minimum(init.hi, s_hi)
        for t in range(N):
            def box(v, t=t):
                return (lo[t, v.index], hi[t, v.index]) if v.kind == "x" else (u_lo[v.index], u_hi[v.index])
            for i, e in enumerate(F):
                a, b = interval(e, box)
                lo[t + 1, i] = max(float(a), s_lo[i])
                hi[t + 1, i] = min(float(b), s_hi[i])
            if (lo[t + 1] > hi[t + 1]).any():
                ctx.infeasible_because(f"no trace stays within the state bounds up to step {t + 1}")
                hi[t + 1] = np.maximum(hi[t + 1], lo[t + 1])
        xc = ctx.builder.add_vars((N + 1, nx), lo, hi, name=f"x{d}")
        uc = _input_vars(ctx, system, N, np.broadcast_to(u_lo, (N, nu)), np.broadcast_to(u_hi, (N, nu)),
                         name=f"u{d}")
        for t in range(N):
            def env(v: C.Var, t=t) -> _Lin:
                if v.kind == "x":
                    return _Lin(np.array([xc[t, v.index]]), np.array([1.0]), 0.0, lo[t, v.index], hi[t, v.index])
                return _Lin(np.array([uc[t, v.index]]), np.array([1.0]), 0.0, u_lo[v.index], u_hi[v.index])
            memo: dict = {}
            for i, e in enumerate(F):
                lin = rel.expr(e, env, (d, t, i), memo)
                # x[t+1, i] = lin
                cols = [int(xc[t + 1, i])] + lin.cols.tolist()
                vals = [1.0] + (-lin.vals).tolist()
                rel.rows.rows.append((cols, vals, lin.const, lin.const))
        if init.A:
            Ai = np.array(init.A)
            ctx.builder.add_rows(np.broadcast_to(xc[0], Ai.shape), Ai, -np.inf, np.array(init.b))
        xs.append(xc)
        us.append(uc)
        los.append(lo)
        his.append(hi)
    rel.rows.flush(ctx)
    return StateVars(tuple(xs), tuple(us), tuple(los), tuple(his)), tuple(rel.nodes)


def refine(nodes: tuple[Node, ...], x: np.ndarray, splits: dict, tol: float = 1e-6) -> dict | None:
    """``splits`` with the loosest node at the solution ``x`` split there (None: no node is loose)."""
    if not nodes:
        return None
    gaps = np.array([n.gap(x) for n in nodes])
    order = np.argsort(-gaps)
    for k in order:
        node = nodes[int(k)]
        if not gaps[k] > tol:
            return None
        arg = node.args[node.split]
        v = arg.value(x)
        bounds = (arg.lo,) + node.pieces + (arg.hi,)
        j = int(np.clip(np.searchsorted(bounds, v) - 1, 0, len(bounds) - 2))
        pl, ph = bounds[j], bounds[j + 1]
        width = ph - pl
        if width <= 1e-9 * (1 + abs(pl) + abs(ph)):
            continue  # this piece cannot be split any further
        # At the solution when it is well inside its piece, else in the middle.
        at = v if pl + 0.05 * width < v < ph - 0.05 * width else (pl + ph) / 2
        new = dict(splits)
        new[node.key] = tuple(sorted(set(splits.get(node.key, ())) | {at}))
        return new
    return None
