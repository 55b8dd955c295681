"""Where a trace tuple violates a formula: the step a picture marks, read off the monitor's truth signals."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..core import Always, And, Formula
from .monitor import satisfaction

__all__ = ["violation_time"]


def violation_time(body: Formula, signals: Sequence[np.ndarray]) -> int | None:
    """The step at which ``body`` fails on the traces ``signals`` (one ``(T, nx)`` per prefix position), or None.

    None when the body holds at step 0.  Otherwise the failure is followed down
    the formula while one step is to blame: an atom fails where it is evaluated,
    a conjunction where its first failing conjunct fails, ``G[a, b] f`` at the
    first step of its window where ``f`` fails.  Any other operator that fails
    (a disjunction, ``F``, ``U``, a negation) has no single such step below it,
    so the step it is evaluated at is the answer.  The truths are the
    monitor's own (:func:`~hypercheck.semantics.monitor.satisfaction`);
    nothing here decides a verdict.
    """
    sigs = [np.asarray(s, dtype=np.float64) for s in signals]

    def holds(f: Formula, t: int) -> bool:
        return bool(satisfaction(f, sigs)[t])

    if holds(body, 0):
        return None
    f, t = body, 0
    while True:
        match f:
            case And(args):
                f = next(g for g in args if not holds(g, t))
            case Always(lo, hi, arg):
                truth = satisfaction(arg, sigs)[t + lo:t + hi + 1]
                t = t + lo + int(np.argmin(truth))  # the first False (the window holds one: the G fails)
                f = arg
            case _:  # an atom, or an operator with no single step to blame below it
                return t
