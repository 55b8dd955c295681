"""Progress events from long runs (CEGIS rounds, linearisation steps, MILP solves).

The engine calls :func:`emit`; whoever wants to show progress (the CLI's live
status line, a notebook) installs a listener with :func:`listening`.  Without a
listener an event costs one context-variable lookup.
"""

from __future__ import annotations

import contextlib
import contextvars
from dataclasses import dataclass
from typing import Callable, Iterator


@dataclass(frozen=True)
class Event:
    kind: str  # "start" (a MILP solve starts), "milp" (a running MILP's progress), "solve" (a MILP
    #            finished), "round" (a CEGIS round finished), "falsify" (a batch of simulations ran)
    phase: str  # what ran, e.g. "linearised 3" or "level 0 round 2" ("" for "milp": the running solve's)
    best: float | None = None  # best true robustness so far, when known
    seconds: float | None = None
    incumbent: float | None = None  # "milp": the objective of the best solution so far (minimised)
    bound: float | None = None  # "milp": the solver's lower bound on the objective
    gap: float | None = None  # "milp": the relative gap between them
    nodes: int | None = None  # "milp": branch-and-bound nodes so far
    simulations: int | None = None  # "falsify": trace rollouts so far (``best``: the lowest robustness reached)
    budget: int | None = None  # "falsify": the budget of rollouts


_listener: contextvars.ContextVar[Callable[[Event], None] | None] = contextvars.ContextVar(
    "hypercheck_progress", default=None)


def emit(event: Event) -> None:
    f = _listener.get()
    if f is not None:
        f(event)


@contextlib.contextmanager
def listening(f: Callable[[Event], None]) -> Iterator[None]:
    token = _listener.set(f)
    try:
        yield
    finally:
        _listener.reset(token)
