"""Convex cost terms on a MILP by outer approximation: an epigraph variable per step, tangent cuts below it.

A term ``coef * sum_t f(d_t)`` with ``f`` the Euclidean norm (``2``) or its square
(``squared``), ``d_t`` a vector of affine functions of the MILP's columns (an input vector, or
an output's step ``y[t+1] - y[t]``), is minimised through ``s_t >= f(d_t)``: the MILP holds
``s_t`` and linear rows ``s_t >= g(d_t)`` for tangents ``g`` of ``f``. Each tangent of a convex
function lies below it, so every such MILP is a relaxation of the true problem and its bound a
true lower bound; a solution becomes feasible for the true problem, at its true cost, once each
``s_t`` is raised to ``f(d_t)`` (:func:`lift`), and it then satisfies every tangent still.

:func:`cuts` gives the tangents at a solution where ``s_t`` lies below ``f(d_t)``; the loop that
adds them and re-solves is the planner's (``solve/plan.py``, ``Planner.solve``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..milp import MILP

__all__ = ["ConvexTerm", "cuts", "lift", "true_objective", "with_rows"]


@dataclass(frozen=True, eq=False)
class ConvexTerm:
    """``coef * sum_t f(d_t)``: ``epigraph[t]`` is ``s_t``'s column; ``d_t[k] = sum_j vals[t, k, j] * x[cols[t, k, j]]``.

    ``norm`` is ``"2"`` (``f = ||.||_2``) or ``"squared"`` (``f = ||.||_2^2``); ``coef > 0`` (only
    convex terms are minimised). ``label`` names the term in reports.
    """

    norm: str
    coef: float
    epigraph: np.ndarray  # (N,) column indices
    cols: np.ndarray  # (N, m, J) column indices
    vals: np.ndarray  # (N, m, J) coefficients (0 where a component has fewer than J columns)
    label: str = ""

    def vectors(self, x: np.ndarray) -> np.ndarray:
        """``d_t`` for every step, ``(N, m)``."""
        return np.einsum("tkj,tkj->tk", self.vals, x[self.cols])

    def values(self, x: np.ndarray) -> np.ndarray:
        """``f(d_t)`` for every step, ``(N,)``."""
        d = self.vectors(x)
        sq = np.einsum("tk,tk->t", d, d)
        return sq if self.norm == "squared" else np.sqrt(sq)


def tangent(norm: str, p: np.ndarray) -> tuple[np.ndarray, float]:
    """``(g, r)`` with ``f(d) >= g . d + r`` for every ``d``, equal at ``d = p`` (``f`` convex: its tangent at ``p``)."""
    p = np.asarray(p, dtype=float)
    if norm == "squared":
        return 2.0 * p, -float(p @ p)
    n = float(np.sqrt(p @ p))
    return (p / n if n > 0 else np.zeros_like(p)), 0.0


def tangent_rows(term: ConvexTerm, steps: np.ndarray, points: np.ndarray, n_vars: int):
    """Rows ``s_t - grad_f(p) . d_t >= f(p) - grad_f(p) . p`` at ``points (len(steps), m)``: ``(A, lo)``.

    For ``squared``, ``grad = 2p`` and the right side is ``-||p||^2``; for ``2``, ``grad = p / ||p||``
    and the right side is 0 (a point at 0 gives the row ``s_t >= 0``).
    """
    p = np.asarray(points, dtype=float)
    if term.norm == "squared":
        g = 2.0 * p
        rhs = -np.einsum("tk,tk->t", p, p)
    else:
        n = np.sqrt(np.einsum("tk,tk->t", p, p))
        g = np.divide(p, n[:, None], out=np.zeros_like(p), where=n[:, None] > 0)
        rhs = np.zeros(len(p))
    rows, cols, data = [], [], []
    for i, t in enumerate(steps):
        rows.append(i)
        cols.append(int(term.epigraph[t]))
        data.append(1.0)
        for k in range(term.cols.shape[1]):
            if g[i, k] == 0.0:
                continue
            for j in range(term.cols.shape[2]):
                v = term.vals[t, k, j]
                if v != 0.0:
                    rows.append(i)
                    cols.append(int(term.cols[t, k, j]))
                    data.append(-g[i, k] * v)
    A = sp.csr_matrix((data, (rows, cols)), shape=(len(steps), n_vars))
    A.sum_duplicates()
    return A, rhs


def cuts(terms: tuple[ConvexTerm, ...], x: np.ndarray, n_vars: int, tol: float):
    """The tangents at ``x`` of every step whose ``s_t`` lies more than ``tol`` below ``f(d_t)``: ``(A, lo)`` or None."""
    blocks, los = [], []
    for term in terms:
        f = term.values(x)
        below = np.flatnonzero(f - x[term.epigraph] > tol)
        if len(below):
            A, lo = tangent_rows(term, below, term.vectors(x)[below], n_vars)
            blocks.append(A)
            los.append(lo)
    if not blocks:
        return None
    return sp.vstack(blocks, format="csr"), np.concatenate(los)


def lift(terms: tuple[ConvexTerm, ...], x: np.ndarray) -> np.ndarray:
    """``x`` with every ``s_t`` at ``f(d_t)``: the true problem's point, and it satisfies every tangent."""
    y = np.array(x, dtype=float)
    for term in terms:
        y[term.epigraph] = term.values(y)
    return y


def true_objective(milp: MILP, terms: tuple[ConvexTerm, ...], x: np.ndarray) -> float:
    """The objective at ``x`` with each ``s_t`` at ``f(d_t)``: the true cost of the plan ``x`` is."""
    return float(milp.c @ lift(terms, x) + milp.c0)


def with_rows(milp: MILP, A: sp.csr_matrix, lo: np.ndarray) -> MILP:
    """``milp`` with the rows ``A x >= lo`` added."""
    from dataclasses import replace

    return replace(milp, A=sp.vstack([milp.A, A], format="csr"), row_lo=np.concatenate([milp.row_lo, lo]),
                   row_hi=np.concatenate([milp.row_hi, np.full(len(lo), np.inf)]))
