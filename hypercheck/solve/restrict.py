"""Premise-time fixing: a restriction of a multi-trace body once the leader trace is known.

Hyperproperties in the seed paper's case studies have the shape
``task(a) & ... & G[lo, hi](P -> Q)`` where the premise ``P`` mentions the
planned trace ``a`` only (``F[DT, DT] (a.pos in A4)``) and ``Q`` relates the
other traces to it.  Once a plan for ``a`` is fixed, the steps ``S`` where ``P``
holds are known, and the guard can be replaced by

    ``Q`` at each ``t`` in ``S``  and  ``not P`` at every other ``t`` in ``[lo, hi]``.

That formula implies the guard (at each step either ``Q`` holds or ``P`` does
not), so every plan of the restricted body is a plan of the original one.  It is
only a restriction: a plan whose premise holds at other steps is not a plan of it.
The MILP of the restriction has no disjunction per step between ``not P`` and
``Q``, which removes most of the binaries of such a body.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import core as C
from ..semantics.monitor import satisfaction


@dataclass(frozen=True)
class Guard:
    """A top-level conjunct ``G[lo, hi](premise -> consequent)`` (a top-level implication: ``lo = hi = 0``)."""

    conjunct: int  # its index among the body's top-level conjuncts
    lo: int
    hi: int
    premise: C.Formula
    consequent: C.Formula


def conjuncts(body: C.Formula) -> tuple[C.Formula, ...]:
    """The body's top-level conjuncts (nested conjunctions flattened)."""
    if isinstance(body, C.And):
        return tuple(g for a in body.args for g in conjuncts(a))
    return (body,)


def _implication(f: C.Formula) -> tuple[C.Formula, C.Formula] | None:
    """``(P, Q)`` of ``P -> Q`` (written ``not P or Q``), or None."""
    if isinstance(f, C.Or) and len(f.args) == 2 and isinstance(f.args[0], C.Not):
        return f.args[0].arg, f.args[1]
    return None


def guards(body: C.Formula, leader: int | None = None) -> tuple[Guard, ...]:
    """The body's guards: top-level ``G[lo, hi](P -> Q)`` (a top-level ``P -> Q`` is one on ``[0, 0]``).

    With ``leader``, only those whose premise mentions prefix position ``leader`` alone.
    """
    out = []
    for i, g in enumerate(conjuncts(body)):
        lo, hi, inner = (g.lo, g.hi, g.arg) if isinstance(g, C.Always) else (0, 0, g)
        pq = _implication(inner)
        if pq is not None and (leader is None or C.traces_used(pq[0]) == {leader}):
            out.append(Guard(i, lo, hi, *pq))
    return tuple(out)


def premise_times(guard: Guard, leader: int, states: np.ndarray) -> tuple[int, ...] | None:
    """The steps of ``[lo, hi]`` at which the premise holds on the leader's ``states`` (N+1, nx).

    None when the premise cannot be judged at every step of the window (the horizon is too short).
    """
    sig = [states[None] if q == leader else np.zeros_like(states)[None] for q in range(leader + 1)]
    truth = satisfaction(guard.premise, sig)[0]
    if guard.hi >= len(truth):
        return None
    return tuple(t for t in range(guard.lo, guard.hi + 1) if truth[t])


def _runs(ts: list[int]) -> list[tuple[int, int]]:
    """Maximal runs of consecutive integers, as ``(first, last)``."""
    runs: list[tuple[int, int]] = []
    for t in ts:
        if runs and t == runs[-1][1] + 1:
            runs[-1] = (runs[-1][0], t)
        else:
            runs.append((t, t))
    return runs


def restricted(guard: Guard, times: tuple[int, ...]) -> C.Formula:
    """The guard with its premise fixed to hold exactly at ``times``: ``Q`` there, ``not P`` elsewhere."""
    parts: list[C.Formula] = [C.Always(t, t, guard.consequent) for t in times]
    others = [t for t in range(guard.lo, guard.hi + 1) if t not in set(times)]
    parts += [C.Always(a, b, C.Not(guard.premise)) for a, b in _runs(others)]
    if not parts:
        return C.BoolConst(True)
    return parts[0] if len(parts) == 1 else C.And(tuple(parts))


def restrict(body: C.Formula, fixed: dict[int, tuple[int, ...]]) -> C.Formula:
    """``body`` with the guards at conjunct indices ``fixed`` replaced by their restrictions.

    ``fixed`` maps a conjunct index (of :func:`guards`) to its premise times.
    """
    gs = {g.conjunct: g for g in guards(body)}
    parts = []
    for i, g in enumerate(conjuncts(body)):
        if i in fixed:
            parts.append(restricted(gs[i], fixed[i]))
        else:
            parts.append(g)
    return parts[0] if len(parts) == 1 else C.And(tuple(parts))


def equal_to(consequent: C.Formula, leader: int) -> frozenset[int]:
    """Positions whose equality with ``leader`` the consequent requires at its own step.

    Read off the consequent's top-level conjuncts: equality atoms between two traces,
    closed transitively (``a.p == b.p == c.p`` relates ``c`` to ``a`` too).
    """
    pairs = []
    for g in conjuncts(consequent):
        if isinstance(g, C.Atom) and g.kind is C.AtomKind.EQUAL:
            used = C.traces_used(g)
            if len(used) == 2:
                pairs.append(tuple(used))
    linked = {leader}
    grew = True
    while grew:
        grew = False
        for p, q in pairs:
            if (p in linked) != (q in linked):
                linked |= {p, q}
                grew = True
    return frozenset(linked - {leader})


def nonvacuous(body: C.Formula, positions: frozenset[int], latest: bool = False) -> tuple[C.Formula, int]:
    """``body`` and, for each top-level guard whose premise mentions only ``positions``, ``F[lo, hi] P``.

    The added conjuncts ask the premise of each such implication to hold at least once,
    so that a witness cannot satisfy it vacuously.  With ``latest`` they ask for the
    premise at the guard's last time ``hi`` instead: one disjunct of ``F[lo, hi] P``, so a
    restriction of the non-vacuous body (a plan of it is a plan of that body, never the
    other way round).  Returns the new body and how many premises were added.
    """
    extra = [C.Eventually(g.hi if latest else g.lo, g.hi, g.premise) for g in guards(body)
             if C.traces_used(g.premise) and C.traces_used(g.premise) <= positions]
    if not extra:
        return body, 0
    return C.And(conjuncts(body) + tuple(extra)), len(extra)
