"""Systems and reference machinery the tests share (a support module: pytest never collects it).

* ``system_of``: the system block of a shipped spec, so that tests build on the
  systems users run instead of private copies of them;
* ``double_integrator``: stlpy's 2-D double integrator (``specs/stlpy/reach_avoid.hstl``)
  from another start;
* ``SYSTEMS``, ``all_traces`` and ``FormulaGen``: small integer systems whose every
  trace can be enumerated, and random formulas over them, for brute-force
  agreement tests of the planner and of alternation.
* ``REAL_STATE_SYSTEMS``: small systems with real-valued states but finite input
  sets, still enumerable, where the boundary rules' lattice argument does not apply.
"""

from __future__ import annotations

import itertools
import random
from pathlib import Path

import numpy as np

from hypercheck.semantics.simulate import simulate

ROOT = Path(__file__).resolve().parent.parent


def system_of(spec: str) -> str:
    """The text of a shipped spec (path relative to the repository) up to the end of its system."""
    text = (ROOT / spec).read_text(encoding="utf-8")
    end = text.index("\nend\n") + len("\nend\n")
    return text[:end]


def double_integrator(x0=(1, 2)) -> str:
    """stlpy's 2-D double integrator (state px, py, vx, vy; input ux, uy; output pos) starting at rest at ``x0``."""
    text = system_of("specs/stlpy/reach_avoid.hstl")
    start = "init px = 1, py = 2, vx = 0, vy = 0"
    assert start in text, "specs/stlpy/reach_avoid.hstl no longer starts where this helper expects"
    return text.replace(start, f"init px = {x0[0]}, py = {x0[1]}, vx = 0, vy = 0")


SYSTEMS = {
    "walk": ("""
system walk
  state x in [-10, 10]
  input u in {-1, 0, 1}
  next x = x + u
  init x = 0
  output p = x
end
""", ["x"], 1),
    # Tight state bounds: input sequences that leave them are not traces of the system.
    "fenced": ("""
system fenced
  state x in [-1, 2]
  input u in int [-1, 1]
  next x = x + u
  init x = 0
  output p = x
end
""", ["x"], 1),
    # A finite set that is not a run of consecutive integers (one-hot encoding).
    "jumpy": ("""
system jumpy
  state x in [-20, 20]
  input u in {-2, 0, 3}
  next x = x + u
  init x = 1
  output p = x
end
""", ["x"], 1),
    "plane": ("""
system plane
  state x in [-10, 10], y in [-10, 10]
  input ux in {-1, 0, 1}, uy in {-1, 0, 1}
  next x = x + ux
  next y = y + uy - ux
  init x = 0, y = 0
  output p = (x, y)
end
""", ["x", "y"], 2),
}


# Real-valued states on finite input sets: every trace can still be enumerated, so brute force
# decides, but the lattice argument of the boundary rules does not apply (0.5 * x, 0.3, 0.9 * y).
REAL_STATE_SYSTEMS = {
    "leaky": ("""
system leaky
  state x in [-10, 10]
  input u in {-1, 0, 1}
  next x = 0.5 * x + u + 0.3
  init x = 0.3
  output p = x
end
""", ["x"], 1),
    "drift2": ("""
system drift2
  state x in [-10, 10], y in [-10, 10]
  input u in {-0.7, 0.4}
  next x = x + u
  next y = 0.9 * y + 0.25 * x
  init x = 0.1, y = -0.2
  output p = (x, y)
end
""", ["x", "y"], 2),
}


def all_traces(spec) -> np.ndarray:
    """Every trace of the system over the horizon: all input sequences, minus those leaving the state bounds."""
    sysm = spec.system
    choices = []
    for u in sysm.inputs:
        choices.append(list(u.values) if u.domain == "set" else list(range(int(u.lo), int(u.hi) + 1)))
    per_step = list(itertools.product(*choices))
    seqs = np.array(list(itertools.product(per_step, repeat=spec.horizon)), dtype=float)
    traces = simulate(sysm, np.array(sysm.init.lo), seqs)
    lo = np.array([s.lo for s in sysm.states])
    hi = np.array([s.hi for s in sysm.states])
    ok = ((traces >= lo) & (traces <= hi)).all(axis=(1, 2))
    return traces[ok]


class FormulaGen:
    """Random formula text over trace variables with integer-valued states."""

    def __init__(self, rng: random.Random, traces: list[str], states: list[str], dim: int, horizon: int):
        self.r, self.traces, self.states, self.dim, self.N = rng, traces, states, dim, horizon

    def const(self) -> str:
        # Mostly half-integers (robustness never exactly 0), sometimes integers (boundary cases).
        v = self.r.randint(-3, 3) + (0.5 if self.r.random() < 0.8 else 0.0)
        return f"({v})" if v < 0 else str(v)

    def atom(self) -> str:
        r = self.r
        a = r.choice(self.traces)
        s = r.choice(self.states)
        k = r.randrange(6 if len(self.traces) > 1 else 4)
        op = r.choice(["<=", ">=", "<", ">"])
        if k == 0:
            return f"{a}.{s} {op} {self.const()}"
        if k == 1:
            s2 = r.choice(self.states)
            return f"{a}.{s} + {a}.{s2} {op} {self.const()}"
        if k == 2:
            lo = r.randint(-3, 2) - 0.5
            hi = lo + r.randint(1, 3)
            box = " x ".join(f"[{lo}, {hi}]" for _ in range(self.dim))
            return f"{a}.p {'not in' if r.random() < 0.3 else 'in'} box({box})"
        if k == 3:
            return f"2 * {a}.{s} - {a}.{r.choice(self.states)} {op} {self.const()}"
        b = r.choice([t for t in self.traces if t != a])
        if k == 4:
            return f"{a}.{s} - {b}.{s} {op} {self.const()}"
        return f"{a}.p {'==' if r.random() < 0.7 else '!='} {b}.p"

    def formula(self, budget: int, size: int) -> str:
        r = self.r
        if size <= 1 or budget <= 0 and r.random() < 0.5:
            return self.atom()
        k = r.randrange(9)
        if k == 0:
            return f"!({self.formula(budget, size - 1)})"
        if k in (1, 2):
            op = "&" if k == 1 else "|"
            return f"({self.formula(budget, size // 2)}) {op} ({self.formula(budget, size // 2)})"
        if k == 3:
            return f"({self.formula(budget, size // 2)}) -> ({self.formula(budget, size // 2)})"
        if k == 4:
            return f"({self.formula(budget, size // 2)}) <-> ({self.formula(budget, size // 2)})"
        if budget <= 0:
            return self.atom()
        lo = r.randint(0, budget)
        hi = r.randint(lo, budget)
        rest = budget - hi
        if k in (5, 6):
            op = "F" if k == 5 else "G"
            return f"{op}[{lo}, {hi}] ({self.formula(rest, size - 1)})"
        return f"({self.formula(rest, size // 2)}) U[{lo}, {hi}] ({self.formula(rest, size // 2)})"
