"""Vacuity: implications that a witness satisfies only because their premise never holds."""

from __future__ import annotations

import numpy as np

from .. import core as C
from ..core.walk import children
from .monitor import satisfaction


def _requests(f: C.Formula, times: frozenset[int], out: list) -> None:
    """Collect (implication node, times at which it is evaluated) along the formula."""
    if not times:
        return
    if isinstance(f, C.Or) and f.implication:
        out.append((f, times))
    if isinstance(f, (C.Eventually, C.Always, C.Until)):
        # A temporal operator evaluates its operands on [t + lo, t + hi].
        times = frozenset(t + k for t in times for k in range(f.lo, f.hi + 1))
    for child in children(f):
        _requests(child, times, out)


def vacuous_implications(body: C.Formula, traces: dict[int, np.ndarray]) -> list[str]:
    """Premises of implications that are false at every step where the implication is evaluated.

    Only implications whose premise mentions known traces (``traces``: prefix
    position -> states) can be judged; the others are skipped.
    """
    found: list = []
    _requests(body, frozenset({0}), found)
    seen = set()
    warnings = []
    for node, times in found:
        premise = node.args[0].arg if isinstance(node.args[0], C.Not) else None
        if premise is None:
            continue
        used = C.traces_used(premise)
        if not used or not used <= set(traces):
            continue
        n = max(traces) + 1
        T = next(iter(traces.values())).shape[0]
        sig = [traces[q][None] if q in traces else np.zeros((1, T, traces[min(traces)].shape[1])) for q in range(n)]
        d = C.depth(premise)
        valid = sorted(t for t in times if t + d < T)
        if not valid:
            continue
        truth = satisfaction(premise, sig)[0]
        if not truth[valid].any() and node.implication not in seen:
            seen.add(node.implication)
            warnings.append(
                f"the implication with premise '{node.implication}' holds vacuously: the premise is false at every"
                " step where it is evaluated"
            )
    return warnings
