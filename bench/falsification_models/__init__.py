"""Black-box simulators for bench/falsification_vs_psy.py, written in numpy and batched over traces.

Each module's ``simulate(x0, u)`` takes initial states ``(n, nx)`` and input sequences ``(n, N, nu)``
and returns the state trajectories ``(n, N + 1, nx)``: the calling convention of a hypercheck
``system NAME from "module:function"``. Every call adds the number of traces it rolled out to
``SIMULATIONS`` (one trace rollout = one simulation), so both tools' simulations are counted in the
same place, inside the simulator.
"""

SIMULATIONS = {"count": 0}


def count(n: int) -> None:
    SIMULATIONS["count"] += int(n)
