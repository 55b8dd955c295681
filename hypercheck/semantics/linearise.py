"""Exact Jacobians of the one-step map (from the expression trees) and of formula rows.

Used by sequential linearisation: around a reference rollout, the one-step map
``x[t+1] = F(x[t], u[t])`` is replaced by ``A_t x + B_t u + c_t`` with
``A_t = dF/dx``, ``B_t = dF/du`` at the reference; for continuous time the
Jacobian is carried through the Euler or RK4 stages by the chain rule.
"""

from __future__ import annotations

import functools

import numpy as np

from ..core import Expr, System, Var
from ..core.expr import derivative, evaluate


@functools.lru_cache(maxsize=64)
def _field_jacobian(system: System) -> tuple[tuple[tuple[Expr, ...], ...], tuple[tuple[Expr, ...], ...]]:
    nx, nu = len(system.states), len(system.inputs)
    jx = tuple(tuple(derivative(f, Var("x", j)) for j in range(nx)) for f in system.update)
    ju = tuple(tuple(derivative(f, Var("u", k)) for k in range(nu)) for f in system.update)
    return jx, ju


def _eval_matrix(rows, x: np.ndarray, u: np.ndarray, ncols: int) -> np.ndarray:
    n = x.shape[0]
    out = np.zeros((n, len(rows), ncols))

    def lookup(v: Var):
        return x[:, v.index] if v.kind == "x" else u[:, v.index]

    with np.errstate(all="ignore"):
        for i, row in enumerate(rows):
            for j, e in enumerate(row):
                out[:, i, j] = evaluate(e, lookup)
    return out


def _field(system: System, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    def lookup(v: Var):
        return x[:, v.index] if v.kind == "x" else u[:, v.index]

    with np.errstate(all="ignore"):
        return np.stack([np.broadcast_to(evaluate(f, lookup), x.shape[:1]) for f in system.update], axis=-1)


def field_and_jacobians(system: System, x: np.ndarray, u: np.ndarray):
    """``(f, df/dx, df/du)`` of the right-hand side at points ``x`` (n, nx), ``u`` (n, nu)."""
    jx, ju = _field_jacobian(system)
    nx, nu = x.shape[1], u.shape[1]
    return _field(system, x, u), _eval_matrix(jx, x, u, nx), _eval_matrix(ju, x, u, nu)


def step_jacobians(system: System, x: np.ndarray, u: np.ndarray):
    """``(F(x,u), dF/dx, dF/du)`` of the one-step map at ``x`` (n, nx), ``u`` (n, nu)."""
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    n, nx = x.shape
    eye = np.broadcast_to(np.eye(nx), (n, nx, nx))
    if system.time == "discrete":
        return field_and_jacobians(system, x, u)
    assert system.step is not None  # continuous time: the checker always gives a step
    h = float(system.step)
    if system.method == "euler":
        f, fx, fu = field_and_jacobians(system, x, u)
        return x + h * f, eye + h * fx, h * fu
    if system.method == "rk4":
        k1, a1, b1 = field_and_jacobians(system, x, u)
        x2 = x + 0.5 * h * k1
        dx2, du2 = eye + 0.5 * h * a1, 0.5 * h * b1
        k2, fx2, fu2 = field_and_jacobians(system, x2, u)
        a2, b2 = fx2 @ dx2, fx2 @ du2 + fu2
        x3 = x + 0.5 * h * k2
        dx3, du3 = eye + 0.5 * h * a2, 0.5 * h * b2
        k3, fx3, fu3 = field_and_jacobians(system, x3, u)
        a3, b3 = fx3 @ dx3, fx3 @ du3 + fu3
        x4 = x + h * k3
        dx4, du4 = eye + h * a3, h * b3
        k4, fx4, fu4 = field_and_jacobians(system, x4, u)
        a4, b4 = fx4 @ dx4, fx4 @ du4 + fu4
        F = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        return F, eye + h / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4), h / 6.0 * (b1 + 2 * b2 + 2 * b3 + b4)
    raise ValueError(f"no Jacobian for method {system.method!r} (zoh needs affine dynamics, which need none)")


def linearise_rollout(system: System, x_ref: np.ndarray, u_ref: np.ndarray):
    """Time-varying affine model ``x[t+1] ~ A[t] x[t] + B[t] u[t] + c[t]`` around a rollout.

    ``x_ref`` (N+1, nx), ``u_ref`` (N, nu); returns ``A`` (N, nx, nx), ``B`` (N, nx, nu), ``c`` (N, nx).
    """
    F, A, B = step_jacobians(system, x_ref[:-1], u_ref)
    c = F - np.einsum("tij,tj->ti", A, x_ref[:-1]) - np.einsum("tij,tj->ti", B, u_ref)
    return A, B, c
