"""A small mixed-integer linear program form, built from vectorised blocks.

The encoder adds variables and rows in blocks of numpy index arrays (never one
row at a time); :meth:`Builder.build` assembles one sparse matrix.  Variable
groups are named so that a decoder can map a solution vector back to traces
without the encoder's indices leaking out.
"""

from __future__ import annotations

import bisect
import contextlib
import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from .. import tolerances
import scipy.sparse as sp


# The coefficient magnitudes a solver is handed (HiGHS's large_matrix_value and small_matrix_value:
# it refuses a model with a larger coefficient, and silently drops smaller ones; ``solver_form``
# drops those itself, soundly).
LARGEST_COEFFICIENT = 1e15
SMALLEST_COEFFICIENT = tolerances.SMALLEST_COEFFICIENT


@dataclass(frozen=True)
class MILP:
    """``minimise c.x + c0`` s.t. ``row_lo <= A x <= row_hi``, ``lb <= x <= ub``, integrality."""

    c: np.ndarray
    c0: float
    A: sp.csr_matrix
    row_lo: np.ndarray
    row_hi: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    integrality: np.ndarray  # 0 continuous, 1 integer
    groups: dict[str, np.ndarray] = field(default_factory=dict)  # name -> variable indices (any shape)
    big_m: tuple[float, float] = (0.0, 0.0)  # (largest, median) big-M used, for reports

    @property
    def n_vars(self) -> int:
        return len(self.c)

    @property
    def n_rows(self) -> int:
        return self.A.shape[0]

    @property
    def n_integer(self) -> int:
        return int(self.integrality.sum())

    @property
    def n_binary(self) -> int:
        # Integer variables within [0, 1], including those fixed to 0 by the bounds.
        return int(((self.integrality == 1) & (self.lb >= 0) & (self.ub <= 1)).sum())

    def defect(self) -> str | None:
        """What in the data cannot go to a solver (a non-finite number), or None when every number is usable.

        Coefficients (of the rows and the objective) must be finite; a bound may be
        infinite only on its own side (``-inf`` below, ``+inf`` above: no bound).  Every
        big-M the encoder derives is a coefficient or a right-hand side, so it is
        covered here.  This is the one finiteness check before any backend sees the form.
        """
        def bad_side(lo, hi):
            return np.isnan(lo) | np.isnan(hi) | (lo == np.inf) | (hi == -np.inf)

        checks = (
            ("an objective coefficient", ~np.isfinite(self.c)),
            ("the objective constant", ~np.isfinite(np.array([self.c0]))),
            ("a row coefficient (a big-M or a dynamics coefficient)", ~np.isfinite(self.A.data)),
            ("a row's bound (a right-hand side)", bad_side(self.row_lo, self.row_hi)),
            ("a variable's bound", bad_side(self.lb, self.ub)),
        )
        for what, bad in checks:
            if bad.any():
                return (f"{what} is not a finite number ({int(bad.sum())} such value(s)): the spec's magnitudes"
                        " exceed what floating point can hold in the MILP")
        big = np.abs(self.A.data) > LARGEST_COEFFICIENT
        if big.any():
            return (f"a row coefficient is {float(np.abs(self.A.data).max()):.3g}, beyond what the solvers accept"
                    f" ({LARGEST_COEFFICIENT:g}): the spec's magnitudes are too far apart for one MILP")
        return None

    def solver_form(self) -> "MILP":
        """This form as a solver is handed it: a relaxation of it, with no coefficient of at most ``SMALLEST_COEFFICIENT``.

        HiGHS drops such coefficients itself, which would change the problem (a proof of
        'infeasible' would be about another one).  Here each is dropped and its row widened
        by the most it can contribute over its variable's bounds, so every solution of this
        form is one of the solver form: an infeasibility or a bound of the solver form holds
        for this one.  Its solutions are checked against this form (:meth:`check_solution`).
        """
        A = self.A.tocoo()
        # HiGHS drops |a| <= small_matrix_value (1e-9 included): so must this, or a coefficient of
        # exactly 1e-9 would vanish inside the solver with its row unwidened (a wrong 'infeasible').
        tiny = (A.data != 0) & (np.abs(A.data) <= SMALLEST_COEFFICIENT)
        if not tiny.any():
            return self
        with np.errstate(over="ignore", invalid="ignore"):
            reach = np.maximum(np.abs(self.lb), np.abs(self.ub))[A.col[tiny]] * np.abs(A.data[tiny])
            widen: np.ndarray = np.bincount(A.row[tiny], weights=reach, minlength=self.n_rows)
            widen = np.where(np.isnan(widen), np.inf, widen) * (1.0 + 1e-12)
        keep = ~tiny
        A2 = sp.csr_matrix((A.data[keep], (A.row[keep], A.col[keep])), shape=A.shape)
        # Rounded outward: a widening below one ulp of the bound must still widen it.
        wide = widen > 0
        row_lo = np.where(wide, np.nextafter(self.row_lo - widen, -np.inf), self.row_lo)
        row_hi = np.where(wide, np.nextafter(self.row_hi + widen, np.inf), self.row_hi)
        return dataclasses.replace(self, A=A2, row_lo=row_lo, row_hi=row_hi)

    def check_solution(self, x: np.ndarray, objective: float | None, tol: float = tolerances.SOLUTION_ROWS) -> str | None:
        """Why ``x`` (with the claimed ``objective``) is not a solution of this form, or None when it is one.

        Each test is within ``tol`` relative to its own magnitude: a row's violation against
        ``1 + max(|a_k x_k| summed, |bound|)``, a variable's against ``1 + |bound|``, the
        objective against ``1 + sum |c_k x_k| + |c0|``; an integer variable may be off an
        integer by ``tolerances.INTEGRALITY`` (solvers' integrality tolerances are about 1e-6..1e-9).
        """
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n_vars,):
            return f"the solution has {x.size} values for {self.n_vars} variables"
        if not np.isfinite(x).all():
            return "the solution has non-finite values"
        with np.errstate(over="ignore", invalid="ignore"):
            for side, bound, sign in (("lower", self.lb, 1.0), ("upper", self.ub, -1.0)):
                fin = np.isfinite(bound)
                over = sign * (bound - x)
                bad = fin & (over > tol * (1.0 + np.abs(bound)))
                if bad.any():
                    j = int(np.flatnonzero(bad)[0])
                    return f"variable {j} is {x[j]:.17g}, outside its {side} bound {bound[j]:.17g}"
            frac = np.abs(x - np.round(x))
            bad = (self.integrality == 1) & (frac > tolerances.INTEGRALITY)
            if bad.any():
                j = int(np.flatnonzero(bad)[0])
                return f"integer variable {j} is {x[j]:.17g}"
            act = self.A @ x
            mag = abs(self.A) @ np.abs(x)
            for side, bound, sign in (("lower", self.row_lo, 1.0), ("upper", self.row_hi, -1.0)):
                fin = np.isfinite(bound)
                over = sign * (bound - act)
                bad = fin & ~(over <= tol * (1.0 + np.maximum(mag, np.abs(bound))))
                if bad.any():
                    i = int(np.flatnonzero(bad)[0])
                    return f"row {i} is {act[i]:.17g}, outside its {side} bound {bound[i]:.17g}"
            if objective is not None:
                value = float(self.c @ x) + self.c0
                scale = 1.0 + float(np.abs(self.c) @ np.abs(x)) + abs(self.c0)
                if not np.isfinite(objective) or not abs(objective - value) <= tol * scale:
                    return f"the claimed objective {objective:.17g} is not c.x = {value:.17g}"
        return None

    def size(self) -> dict[str, int]:
        return {"variables": self.n_vars, "binaries": self.n_binary, "integers": self.n_integer - self.n_binary,
                "rows": self.n_rows, "nonzeros": int(self.A.nnz)}


def _filled(shape, value) -> np.ndarray:
    """A new float array of ``shape`` holding ``value`` broadcast to it (an error if it does not broadcast)."""
    out = np.empty(shape)
    out[...] = value
    return out


class Builder:
    """Accumulates variables, rows (as COO triplets) and objective coefficients."""

    def __init__(self):
        self._lb: list[np.ndarray] = []
        self._ub: list[np.ndarray] = []
        self._int: list[tuple[int, int]] = []  # (variables, integrality) of each chunk, run-length
        self.n = 0
        self._row_shape: list[tuple[int, int]] = []  # (rows, slots per row) of each block
        self._rows_j: list[np.ndarray] = []
        self._rows_v: list[np.ndarray] = []
        self._row_lo: list[np.ndarray] = []
        self._row_hi: list[np.ndarray] = []
        self.m = 0
        self._obj: dict[int, float] = {}
        self.c0 = 0.0
        self.groups: dict[str, np.ndarray] = {}
        self._big_ms: list[np.ndarray] = []
        self._starts: list[int] = []  # the first variable of each chunk of _lb / _ub
        self._lb_cache: np.ndarray | None = None
        self._ub_cache: np.ndarray | None = None
        self._ub_mods: list[tuple[np.ndarray, float]] = []
        self._int_mods: list[np.ndarray] = []
        self.sections: dict[tuple, np.ndarray] = {}  # key -> the variables added under it (see ``section``)

    # ------------------------------------------------------------ variables
    def add_vars(self, shape, lb, ub, integer: bool = False, name: str | None = None) -> np.ndarray:
        """Indices (of the given shape) of new variables with these bounds."""
        shape = (shape,) if isinstance(shape, (int, np.integer)) else tuple(shape)
        k = int(math.prod(shape))
        idx = np.arange(self.n, self.n + k).reshape(shape)
        self._starts.append(self.n)
        self.n += k
        self._lb.append(_filled(shape, lb).reshape(-1))
        self._ub.append(_filled(shape, ub).reshape(-1))
        self._int.append((k, 1 if integer else 0))
        self._lb_cache = self._ub_cache = None
        if name is not None:
            self.groups[name] = idx
        return idx

    @contextlib.contextmanager
    def section(self, key: tuple):
        """Record the variables added inside the ``with`` block as section ``key`` (one contiguous range).

        Sections name the parts of a model that a related model shares (a decision trace's
        dynamics, an instance's formula), so that a solution of one can start the other.
        """
        first = self.n
        yield
        self.sections[key] = np.arange(first, self.n)

    def binaries(self, shape, name: str | None = None) -> np.ndarray:
        return self.add_vars(shape, 0.0, 1.0, integer=True, name=name)

    def _bounds(self) -> tuple[np.ndarray, np.ndarray]:
        if self._lb_cache is None:
            self._lb_cache = np.concatenate(self._lb) if self._lb else np.zeros(0)
            self._ub_cache = np.concatenate(self._ub) if self._ub else np.zeros(0)
        assert self._ub_cache is not None  # set and cleared together with _lb_cache
        return self._lb_cache, self._ub_cache

    def bounds_of(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The bounds given to variables ``idx`` when they were added (before ``tighten_ub``)."""
        idx = np.asarray(idx)
        if idx.size <= 4:
            # A margin variable, asked for once per row block while variables are still being
            # added: read from its own chunk (concatenating every chunk each time is quadratic).
            flat = idx.reshape(-1)
            lo, hi = np.empty(flat.size), np.empty(flat.size)
            for j, i in enumerate(flat.tolist()):
                if not 0 <= i < self.n:
                    raise IndexError(f"variable {i} is not in the model ({self.n} variables)")
                c = bisect.bisect_right(self._starts, i) - 1
                lo[j], hi[j] = self._lb[c][i - self._starts[c]], self._ub[c][i - self._starts[c]]
            return lo.reshape(idx.shape), hi.reshape(idx.shape)
        lb, ub = self._bounds()
        return lb[idx], ub[idx]

    def tighten_ub(self, idx, ub: float) -> None:
        """Lower the upper bound of variables ``idx`` to ``ub`` (applied when the MILP is built)."""
        self._ub_mods.append((np.asarray(idx).reshape(-1), float(ub)))

    def set_integer(self, idx) -> None:
        """Make variables ``idx`` integer (applied when the MILP is built)."""
        self._int_mods.append(np.asarray(idx).reshape(-1))

    # ------------------------------------------------------------ rows
    def add_rows(self, cols: np.ndarray, vals: np.ndarray | float, lo, hi) -> range:
        """Rows ``lo <= sum_k vals[r,k] x[cols[r,k]] <= hi``; ``cols``/``vals`` are (rows, k) arrays; their indices.

        A column index of -1 marks an unused slot (rows of different lengths in one block).
        """
        # The encoder adds thousands of small blocks per MILP, so a block is only stored here
        # (flattened, row-major); the unused slots and zero coefficients are dropped in ``build``,
        # for all blocks at once, in the same order.
        cols = np.array(cols, dtype=np.int64)  # a copy: the caller may reuse its array
        if cols.ndim != 2:
            cols = np.atleast_2d(cols)
        r, k = cols.shape
        if r == 0:
            return range(self.m, self.m)
        self._rows_j.append(cols.reshape(-1))
        self._rows_v.append(_filled(cols.shape, vals).reshape(-1))
        self._row_shape.append((r, k))
        self._row_lo.append(_filled((r,), lo))
        self._row_hi.append(_filled((r,), hi))
        out = range(self.m, self.m + r)
        self.m += r
        return out

    def note_big_m(self, values: np.ndarray) -> None:
        """Remember the big-M constants of rows just added (the built MILP reports the largest and the median)."""
        self._big_ms.append(np.asarray(values, dtype=float).reshape(-1))

    def add_objective_constant(self, value: float) -> None:
        self.c0 += float(value)

    def add_objective(self, idx, coef) -> None:
        idx = np.asarray(idx).reshape(-1)
        coef = np.broadcast_to(np.asarray(coef, dtype=float), idx.shape)
        for i, c in zip(idx.tolist(), coef.tolist()):
            self._obj[i] = self._obj.get(i, 0.0) + c

    def build(self) -> MILP:
        lb, ub = self._bounds()
        lb, ub = lb.copy(), ub.copy()
        for idx, v in self._ub_mods:
            ub[idx] = np.minimum(ub[idx], v)
            lb[idx] = np.minimum(lb[idx], ub[idx])  # a forced-off indicator: [0, 0]
        counts, flags = zip(*self._int) if self._int else ((), ())
        integrality = np.repeat(np.array(flags, dtype=np.int8), np.array(counts, dtype=np.int64))
        for idx in self._int_mods:
            integrality[idx] = 1
        c = np.zeros(self.n)
        for i, v in self._obj.items():
            c[i] = v
        if self._rows_j:
            J, V = np.concatenate(self._rows_j), np.concatenate(self._rows_v)
            shape = np.array(self._row_shape, dtype=np.int64)
            I = np.repeat(np.arange(self.m), np.repeat(shape[:, 1], shape[:, 0]))
            keep = (J >= 0) & (V != 0.0)
            A = sp.csr_matrix((V[keep], (I[keep], J[keep])), shape=(self.m, self.n))
            row_lo, row_hi = np.concatenate(self._row_lo), np.concatenate(self._row_hi)
        else:
            A = sp.csr_matrix((0, self.n))
            row_lo = row_hi = np.zeros(0)
        ms = np.concatenate(self._big_ms) if self._big_ms else np.zeros(0)
        big = (float(ms.max()), float(np.median(ms))) if len(ms) else (0.0, 0.0)
        return MILP(c, self.c0, A, row_lo, row_hi, lb, ub, integrality, dict(self.groups), big)
