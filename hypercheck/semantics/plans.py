"""What a plan is worth on true traces: the monitor's verdict over every copy of the body, the objective
and its robustness terms.

The planner, the engine and the tests all judge plans with these (the planner through
``solve.plan.evaluate_plan``, which rolls its inputs out and hands the copies over); the
encoder's cost rows (``solve/encode/objective.py``) are the MILP's image of the same terms.
"""

from __future__ import annotations

import numpy as np

from collections.abc import Iterable
from dataclasses import dataclass

from .. import core as C
from ..core.expr import evaluate
from .monitor import robustness as monitor_robustness
from .monitor import satisfaction as monitor_satisfaction
from .traces import Trace, are_traces


@dataclass(frozen=True)
class Judgement:
    """The monitor's judgement of a plan: the least robustness over the body's copies, whether it satisfies
    every copy (and is made of traces of the system), and the objective on the true traces."""

    robustness: float
    satisfied: bool
    cost: float | None


def judge(system: C.System, body: C.Formula, objective: C.Objective | None, traces: Iterable[Trace],
          copies: Iterable[list[np.ndarray]], by_position: dict[int, Trace],
          known: dict[int, np.ndarray], unbounded=()) -> Judgement:
    """A plan's true ``traces`` judged on ``body``, once per copy (the states of each prefix position in it).

    The robustness is the least over the copies; the plan satisfies the body only if every
    copy holds and its traces are traces of the system (those of ``unbounded``, runs of it:
    :func:`~.traces.are_traces`). The objective is read on the
    first copy's positions: ``by_position`` (the plan's traces) and ``known`` (fixed states).
    """
    rob, sat = np.inf, True
    for sigs in copies:
        if not sigs:
            continue
        r = float(monitor_robustness(body, [s[None] for s in sigs])[0, 0])
        b = bool(monitor_satisfaction(body, [s[None] for s in sigs])[0, 0])
        rob, sat = min(rob, r), sat and b
    sat = sat and are_traces(system, list(traces), unbounded) and not np.isnan(rob)
    return Judgement(rob, sat, objective_value(objective, by_position, rob, known))


def objective_value(obj: C.Objective | None, traces: dict[int, Trace], robustness: float,
                    known: dict[int, np.ndarray] | None = None) -> float | None:
    """The objective on true traces (prefix position -> trace); its robustness term is ``robustness``.

    ``robustness(phi)`` is the monitor's robustness of ``phi`` at time 0 on these traces, with
    the states of ``known`` positions (fixed traces) where ``phi`` uses them.  A term on
    positions without a trace (fixed ones, in a plan) is a constant and left out, as the
    encoder leaves it out.
    """
    if obj is None:
        return None
    K = C.ObjectiveTermKind
    known = known or {}
    total = obj.constant
    for term in obj.terms:
        if term.kind is K.ROBUSTNESS:
            if term.formula is None:
                total += term.coef * robustness
            else:
                total += term.coef * subformula_robustness(term.formula, traces, known)
            continue
        tr = traces.get(term.trace) if term.trace is not None else None  # no trace: nothing found, as get(None) gives
        if tr is None:
            continue
        if term.kind is K.PATHLENGTH:
            x = tr.states
            ys = np.stack([np.broadcast_to(evaluate(e, lambda v: x[:, v.index]), x.shape[:1]) for e in term.exprs],
                          axis=1)
            steps = np.abs(np.diff(ys, axis=0))
        else:
            steps = np.abs(tr.inputs[:, list(term.inputs)])
        if term.norm == "1":
            per = steps.sum(axis=1)
        elif term.norm == "inf":
            per = steps.max(axis=1, initial=0.0)
        else:
            per = np.einsum("tk,tk->t", steps, steps)
            per = per if term.norm == "squared" else np.sqrt(per)
        total += term.coef * float(per.sum())
    return total


def subformula_robustness(f: C.Formula, traces: dict[int, Trace], known: dict[int, np.ndarray]) -> float:
    """The monitor's robustness of ``f`` at time 0 (prefix position -> trace, or known states); 0 if constant.

    A formula over no position of ``traces`` (only fixed ones, or none) is a constant of the
    problem and counts 0, like a cost term on a fixed trace.
    """
    used = C.traces_used(f)
    if not used & traces.keys():
        return 0.0
    n = max(used) + 1
    ref = next(iter(traces.values())).states
    sigs = [traces[q].states if q in traces else (known[q] if q in known else np.zeros_like(ref))
            for q in range(n)]
    return float(monitor_robustness(f, [s[None] for s in sigs])[0, 0])
