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


def tangent_rows(term: ConvexTerm, steps: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows ``s_t - g . d_t >= r`` of the tangents ``g . d + r`` of ``f`` at ``points (len(steps), m)``.

    For ``squared``, ``g = 2p`` and ``r = -||p||^2``; for ``2``, ``g = p / ||p||`` and ``r = 0`` (a
    point at 0 gives ``s_t >= 0``). Each tangent lies below ``f`` and touches it at its point.
    ``(cols, vals, lo)``: each row's columns (its epigraph column first) and coefficients, in the
    shape ``Builder.add_rows`` takes, and its lower side.
    """
    p = np.asarray(points, dtype=float)
    steps = np.asarray(steps)
    if term.norm == "squared":
        g = 2.0 * p
        lo = -np.einsum("tk,tk->t", p, p)
    else:
        n = np.sqrt(np.einsum("tk,tk->t", p, p))
        g = np.divide(p, n[:, None], out=np.zeros_like(p), where=n[:, None] > 0)
        lo = np.zeros(len(p))
    k = len(steps)
    cols = np.concatenate([term.epigraph[steps][:, None], term.cols[steps].reshape(k, -1)], axis=1)
    vals = np.concatenate([np.ones((k, 1)), -(g[:, :, None] * term.vals[steps]).reshape(k, -1)], axis=1)
    return cols, vals, lo


def cuts(terms: tuple[ConvexTerm, ...], x: np.ndarray, n_vars: int, tol: float):
    """The tangents at ``x`` of every step whose ``s_t`` lies more than ``tol`` below ``f(d_t)``: ``(A, lo)`` or None."""
    blocks, los = [], []
    for term in terms:
        below = np.flatnonzero(term.values(x) - x[term.epigraph] > tol)
        if len(below):
            cols, vals, lo = tangent_rows(term, below, term.vectors(x)[below])
            rows = np.repeat(np.arange(len(below)), cols.shape[1])
            A = sp.csr_matrix((vals.ravel(), (rows, cols.ravel())), shape=(len(below), n_vars))
            A.sum_duplicates()  # padding columns carry coefficient 0; a repeated column's coefficients add
            A.eliminate_zeros()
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
