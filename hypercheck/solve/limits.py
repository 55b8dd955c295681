"""The budget of one run: the one object that carries every solver and loop limit.

It also carries the run's clock. ``time_limit`` is the budget of the whole run:
:meth:`Limits.started` fixes its deadline, every MILP solve gets what is left of
it (and at most ``solve_time_limit``), and the loops stop once it has run out.
A stop can also be requested from outside (the command line's SIGINT and SIGTERM
handlers, :func:`request_stop`): the running solve is cut short and the loops
end with the best candidate so far, as when the budget runs out.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from dataclasses import dataclass

from .. import options as O
from ..core import Options
from ..errors import UsageError
from ..options import OPTIONS, Place


@dataclass(frozen=True)
class Limits:
    """The spec's options with the command line's overrides applied.

    ``time_limit`` is the whole run's budget in seconds, ``solve_time_limit`` that of one
    MILP solve; ``mip_gap`` goes to every MILP solve; ``lin_iterations`` bounds a
    sequential linearisation, ``max_iterations`` a CEGIS loop; ``seed`` makes
    falsification reproducible; ``solver`` names the MILP backend; ``witness`` says
    what kind of witness synth looks for.
    """

    time_limit: float | None  # seconds of the whole run; None: no limit
    mip_gap: float
    lin_iterations: int
    max_iterations: int
    seed: int
    solver: str = O.SOLVER.default  # the backend's name (``solve.backends``)
    witness: str = O.WITNESS.default  # "nonvacuous": synth asks every top-level premise (exists traces) to hold once
    min_robustness: float = O.MIN_ROBUSTNESS.default  # synth: the least robustness of a plan (0: any plan that holds)
    confirm: str = O.CONFIRM.default  # "scip": solver-decided infeasibilities and claimed optima confirmed by SCIP
    solve_time_limit: float | None = O.SOLVE_TIME_LIMIT.default  # seconds per MILP solve; None: only the run's
    node_limit: int | None = O.NODE_LIMIT.default  # branch-and-bound nodes per MILP solve (deterministic)
    max_size: int = O.MAX_SIZE.default  # variables plus rows a MILP may have, estimated before it is built (size.py)
    deadline: float | None = None  # time.monotonic() at which the run's budget ends (set by started())

    @classmethod
    def of(cls, options: Options, **overrides) -> "Limits":
        """The options' values, each replaced by an override that is not None."""
        values = {f.name: getattr(options, f.name) for f in dataclasses.fields(options)}
        unknown = set(overrides) - set(values)
        if unknown:
            raise TypeError(f"unknown limit(s): {', '.join(sorted(unknown))}")
        values.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**values)

    def __post_init__(self):
        # Every option's value is judged by the option schema, as the checker judges a spec's and the
        # command line a flag's; here that guards the overrides (the API's keyword arguments included).
        for option in OPTIONS.values():
            value = getattr(self, option.name)
            reason = option.refusal(value)
            if reason is not None:
                raise UsageError(option.message(Place.LIMITS, reason, value))

    # ------------------------------------------------------------ the run's clock
    def started(self) -> "Limits":
        """These limits with the run's deadline fixed from now (unchanged when already started)."""
        if self.time_limit is None or self.deadline is not None:
            return self
        return dataclasses.replace(self, deadline=time.monotonic() + self.time_limit)

    def remaining(self) -> float | None:
        """Seconds left of the run's budget (None: no budget; at most 0 once it has run out)."""
        return None if self.deadline is None else self.deadline - time.monotonic()

    def solve_seconds(self) -> float | None:
        """The time limit of the next MILP solve: what is left of the run, at most ``solve_time_limit``."""
        left = self.remaining() if self.deadline is not None else self.time_limit  # not started: all of it
        limits = [v for v in (self.solve_time_limit, left) if v is not None]
        return max(min(limits), MIN_SOLVE_SECONDS) if limits else None

    def stop_reason(self) -> str | None:
        """Why the run must stop now (a requested stop, or the budget spent); None when it may go on."""
        if _stop.is_set():
            return _stop_reason[0]
        left = self.remaining()
        if left is not None and left <= 0:
            return self.timeout_reason()
        return None

    def timeout_reason(self) -> str:
        """Why the run stops when its time limit runs out, in the words the answer gives."""
        assert self.time_limit is not None  # a deadline is only set by started(), from time_limit
        return f"the time limit of {_seconds(self.time_limit)} for the whole run ran out"


MIN_SOLVE_SECONDS = 1e-3  # a solve is never given less (HiGHS refuses a limit of 0)


def _seconds(s: float) -> str:
    return f"{s:g} s"


# A stop requested from outside the run (a signal): one per process, as signals are.
_stop = threading.Event()
_stop_reason = ["stopped"]


def request_stop(reason: str) -> None:
    """Ask the running synth or verify to stop at the next chance, keeping its best candidate."""
    _stop_reason[0] = reason
    _stop.set()


def clear_stop() -> None:
    _stop.clear()


def stop_requested() -> bool:
    return _stop.is_set()
