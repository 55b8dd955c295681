"""Stage 1: state and input variables of each decision trace, and the (possibly linearised) dynamics rows."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ... import core as C
from ...semantics.linearise import linearise_rollout
from ...semantics.simulate import discrete_affine_model
from ..problem import Pin, Share, Tie
from .context import SLACK, Context, NeedsLinearisation, Reference


@dataclass(frozen=True)
class StateVars:
    """Per decision trace: the column indices of its states ``(N+1, nx)`` and inputs ``(N, nu)``, and state bounds.

    ``lo``/``hi`` are the state bounds intersected with intervals propagated through
    the dynamics: the big-M of every row over these states comes from them.
    """

    x: tuple[np.ndarray, ...]
    u: tuple[np.ndarray, ...]
    lo: tuple[np.ndarray, ...]
    hi: tuple[np.ndarray, ...]


def add_dynamics(ctx: Context, system: C.System, horizon: int, n_decision: int,
                 reference: Reference | None, ties: tuple[Tie, ...] = (), pins: tuple[Pin, ...] = (),
                 shares: tuple[Share, ...] = (), unbounded: tuple[int, ...] = ()) -> StateVars:
    """Variables and dynamics rows for ``n_decision`` traces (linearised around ``reference`` when nonlinear).

    A tied trace takes its leader's columns for the states of steps ``0..until`` and the
    inputs of steps ``0..until-1``, and has variables and dynamics rows of its own after.
    A pinned trace's pinned input columns (and start) have equal lower and upper bounds;
    a sharing trace takes its leader's columns for the shared inputs and the start. The
    states of an ``unbounded`` trace are bounded by the propagated intervals alone.
    """
    tie_of = {t.trace: t for t in ties}
    for given in ties:  # not t: t is a step below
        if not (given.leader < given.trace < n_decision and given.leader not in tie_of
                and 0 <= given.until <= horizon):
            raise ValueError(f"bad tie {given}: the leader must be an earlier, untied trace, within the horizon")
    share_of = {s.trace: s for s in shares}
    pins_of: dict[int, list[Pin]] = {}
    for p in pins:
        pins_of.setdefault(p.trace, []).append(p)
    for s in shares:
        if not (s.leader < s.trace < n_decision and s.leader not in share_of and s.trace not in tie_of):
            raise ValueError(f"bad share {s}: the leader must be an earlier trace that shares nothing itself")
    if any(p.trace in tie_of or not 0 <= p.trace < n_decision for p in pins):
        raise ValueError("a pinned trace must be an untied decision trace")
    nx, nu, N = len(system.states), len(system.inputs), horizon
    model = discrete_affine_model(system)
    if model is None and reference is None:
        raise NeedsLinearisation("the dynamics are nonlinear")
    s_lo = np.array([s.lo for s in system.states])
    s_hi = np.array([s.hi for s in system.states])
    u_lo = np.array([u.lo for u in system.inputs]) if nu else np.zeros(0)
    u_hi = np.array([u.hi for u in system.inputs]) if nu else np.zeros(0)
    xs: list[np.ndarray]
    us: list[np.ndarray]
    los: list[np.ndarray]
    his: list[np.ndarray]
    xs, us, los, his = [], [], [], []
    u_bounds: list[tuple[np.ndarray, np.ndarray]] = []  # each trace's input bounds per step
    init = system.init
    b = ctx.builder
    for d in range(n_decision):
        if model is None:
            assert reference is not None  # nonlinear dynamics without a reference were refused above
            A, B, c = linearise_rollout(system, reference.x[d], reference.u[d])
        else:
            A = np.broadcast_to(model[0], (N, nx, nx))
            B = np.broadcast_to(model[1], (N, nx, nu))
            c = np.broadcast_to(model[2], (N, nx))
        ulo_t = np.broadcast_to(u_lo, (N, nu)).copy()
        uhi_t = np.broadcast_to(u_hi, (N, nu)).copy()
        if reference is not None and reference.radius is not None:
            rad = np.broadcast_to(reference.radius, reference.u.shape)[d]
            ulo_t = np.maximum(ulo_t, reference.u[d] - rad)
            uhi_t = np.minimum(uhi_t, reference.u[d] + rad)
        for pin in pins_of.get(d, ()):  # after the trust region: a pinned value is the value
            pinned = list(pin.columns)
            ulo_t[:, pinned] = uhi_t[:, pinned] = pin.values
        share = share_of.get(d)
        if share is not None:
            shared = list(share.columns)
            ulo_t[:, shared] = u_bounds[share.leader][0][:, shared]
            uhi_t[:, shared] = u_bounds[share.leader][1][:, shared]
        # Interval reachability through the (linearised) dynamics, intersected with the state bounds:
        # tighter bounds for the first steps, and so smaller big-Ms.
        tie = tie_of.get(d)
        T = 0 if tie is None else tie.until  # the first step with dynamics rows of this trace's own
        lo = np.zeros((N + 1, nx))
        hi = np.zeros((N + 1, nx))
        if share is not None:
            lo[0], hi[0] = los[share.leader][0], his[share.leader][0]
        elif tie is None:
            lo[0], hi[0] = np.maximum(init.lo, s_lo), np.minimum(init.hi, s_hi)
        else:
            lo[:T + 1], hi[:T + 1] = los[tie.leader][:T + 1], his[tie.leader][:T + 1]
        for pin in pins_of.get(d, ()):
            if pin.x0 is not None:
                lo[0] = hi[0] = pin.x0
        if reference is not None and reference.state_radius is not None:
            # The linearisation is only trusted near the reference: states that enter the
            # dynamics nonlinearly stay within the trust region (from step 1 on).
            # A reference that leaves the state bounds is pulled back into them first.
            centre = np.clip(reference.x[d], s_lo, s_hi)
            s_lo_t = np.maximum(s_lo, centre - reference.state_radius)
            s_hi_t = np.minimum(s_hi, centre + reference.state_radius)
        elif d in unbounded:
            s_lo_t = np.full((N + 1, nx), -np.inf)
            s_hi_t = np.full((N + 1, nx), np.inf)
        else:
            s_lo_t = np.broadcast_to(s_lo, (N + 1, nx))
            s_hi_t = np.broadcast_to(s_hi, (N + 1, nx))
        # Midpoints and radii as lo/2 + hi/2 and hi/2 - lo/2: legal bounds near the float
        # range (an input in [-9e307, 9e307]) would overflow ``hi - lo``. The inputs' and the
        # absolute values of the matrices are taken for all steps at once; the recursion is per step.
        UM, UR = _centre(ulo_t, uhi_t)
        absA = np.abs(A)
        exact = model is not None
        with np.errstate(over="ignore", invalid="ignore"):
            # The inputs' parts of every step at once; the step's sums keep their order
            # (A m, then B u_mid, then c; |A| r, then |B| u_rad).
            BU = np.matmul(B, UM[:, :, None])[:, :, 0]
            BR = np.matmul(np.abs(B), UR[:, :, None])[:, :, 0]
            for t in range(T, N):
                m, r = _centre(lo[t], hi[t])
                mid = A[t] @ m + BU[t] + c[t]
                rad = absA[t] @ r + BR[t]
                # Widened by a relative hair where the encoding is exact (its 'infeasible' is a
                # proof): the interval arithmetic rounds differently from the simulator, and a
                # bound a few ulps inside a true trajectory would cut it off.  A linearisation
                # proves nothing, so its bounds stay as computed.
                if exact:
                    slack = SLACK * (1.0 + np.abs(mid) + rad)
                    new_lo, new_hi = mid - rad - slack, mid + rad + slack
                else:
                    new_lo, new_hi = mid - rad, mid + rad
                # Where the propagated interval leaves the float range (or is NaN: inf - inf), it
                # bounds nothing: the state bounds alone are kept, which every trace obeys anyway
                # (fmax and fmin take the other operand where one is NaN).
                lo[t + 1] = np.fmax(new_lo, s_lo_t[t + 1])
                hi[t + 1] = np.fmin(new_hi, s_hi_t[t + 1])
        # Halved, so that bounds near the float range do not overflow: lo > hi beyond rounding.
        empty = lo / 2 - hi / 2 > SLACK * (0.5 + np.abs(lo) / 2 + np.abs(hi) / 2)
        if empty.any():
            t_bad = int(np.argmax(empty.any(axis=1)))
            ctx.infeasible_because(f"no trace stays within the state bounds up to step {t_bad}"
                                   + (" (under the linearisation)" if model is None else ""))
            hi = np.maximum(hi, lo)
        with b.section(("trace", d)):  # this trace's own variables (a tied trace's after its tie)
            if share is not None:  # the leader's start and shared input columns, variables of its own for the rest
                own_x = b.add_vars((N, nx), lo[1:], hi[1:])
                xc = np.concatenate([xs[share.leader][:1], own_x])
                uc = _input_vars(ctx, system, N, ulo_t, uhi_t).copy()
                uc[:, list(share.columns)] = us[share.leader][:, list(share.columns)]
                b.groups[f"x{d}"], b.groups[f"u{d}"] = xc, uc
            elif tie is None:
                xc = b.add_vars((N + 1, nx), lo, hi, name=f"x{d}")
                uc = _input_vars(ctx, system, N, ulo_t, uhi_t, name=f"u{d}")
            else:
                own_x = b.add_vars((N - T, nx), lo[T + 1:], hi[T + 1:])
                own_u = _input_vars(ctx, system, N - T, ulo_t[T:], uhi_t[T:])
                xc = np.concatenate([xs[tie.leader][:T + 1], own_x])
                uc = np.concatenate([us[tie.leader][:T], own_u])
                b.groups[f"x{d}"], b.groups[f"u{d}"] = xc, uc
        xs.append(xc)
        us.append(uc)
        los.append(lo)
        his.append(hi)
        # x[t+1] - A x[t] - B u[t] = c, all steps and components in one block.
        # (A tied trace: from step T on.)
        n_own = N - T
        if n_own:
            col_parts = [xc[T + 1:, :, None]]
            val_parts = [np.ones((n_own, nx, 1))]
            col_parts.append(np.broadcast_to(xc[T:-1, None, :], (n_own, nx, nx)))
            val_parts.append(-np.asarray(A)[T:])
            if nu:
                col_parts.append(np.broadcast_to(uc[T:, None, :], (n_own, nx, nu)))
                val_parts.append(-np.asarray(B)[T:])
            cols = np.concatenate(col_parts, axis=2).reshape(n_own * nx, -1)
            vals = np.concatenate(val_parts, axis=2).reshape(n_own * nx, -1)
            rhs = np.asarray(c)[T:].reshape(-1)
            b.add_rows(cols, vals, rhs, rhs)
        u_bounds.append((ulo_t, uhi_t))
        if init.A and tie is None and share is None:
            Ai = np.array(init.A)
            b.add_rows(np.broadcast_to(xc[0], Ai.shape), Ai, -np.inf, np.array(init.b))
    return StateVars(tuple(xs), tuple(us), tuple(los), tuple(his))


def _centre(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The midpoint and radius of ``[lo, hi]``, computed without overflow for any finite bounds."""
    return lo / 2 + hi / 2, hi / 2 - lo / 2


def _input_vars(ctx: Context, system: C.System, N: int, lo_t: np.ndarray, hi_t: np.ndarray,
                name: str | None = None) -> np.ndarray:
    """Input variables ``(N, nu)`` with their domains: bounds, integrality, or a one-hot set choice."""
    b = ctx.builder
    decls = system.inputs
    uc = b.add_vars((N, len(decls)), lo_t, hi_t, name=name)
    for k, decl in enumerate(decls):
        if decl.domain == "int":
            b.set_integer(uc[:, k])
        elif decl.domain == "set":
            vals = np.array(decl.values)
            with np.errstate(over="ignore"):  # a step past the float range is inf: not a run of integers
                steps = np.diff(vals)
            if len(vals) > 1 and np.allclose(steps, 1.0) and float(vals[0]).is_integer():
                b.set_integer(uc[:, k])  # consecutive integers: the variable itself is integer
            elif len(vals) == 1:
                pass  # lo == hi already pins it
            else:
                lam = b.binaries((N, len(vals)))
                # u = sum_j v_j lam_j and sum_j lam_j = 1: one-hot choice of a value.
                b.add_rows(np.concatenate([uc[:, k:k + 1], lam], axis=1),
                           np.concatenate([[-1.0], vals])[None, :].repeat(N, 0), 0.0, 0.0)
                b.add_rows(lam, 1.0, 1.0, 1.0)
    return uc
