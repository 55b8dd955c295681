"""The budget of one run: the one object that carries every solver and loop limit."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from ..core import WORD_OPTIONS, Options
from ..errors import UsageError


@dataclass(frozen=True)
class Limits:
    """The spec's options with the command line's overrides applied.

    ``time_limit`` and ``mip_gap`` go to every MILP solve; ``lin_iterations`` bounds a
    sequential linearisation, ``max_iterations`` a CEGIS loop; ``seed`` makes
    falsification reproducible; ``solver`` names the MILP backend; ``witness`` says
    what kind of witness synth looks for.
    """

    time_limit: float | None  # seconds per MILP solve; None: no limit
    mip_gap: float
    lin_iterations: int
    max_iterations: int
    seed: int
    solver: str = "highs"  # the backend's name (``solve.backends``)
    witness: str = "any"  # "nonvacuous": synth asks every top-level premise on the exists traces to hold once
    min_robustness: float = 0.0  # synth: the least robustness of a plan (0: any plan that satisfies the formula)
    confirm: str = "off"  # "scip": every infeasibility that becomes a proof is confirmed by SCIP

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
        # The checker holds a spec's options to the same rules; these guard the overrides.
        if self.time_limit is not None and not (math.isfinite(self.time_limit) and self.time_limit > 0):
            raise UsageError(f"the time limit must be a positive number of seconds, not {self.time_limit!r}")
        if isinstance(self.min_robustness, bool) or not (math.isfinite(self.min_robustness)
                                                         and self.min_robustness >= 0):
            raise UsageError(f"min_robustness must be a number of at least 0, not {self.min_robustness!r}")
        if not (math.isfinite(self.mip_gap) and 0 <= self.mip_gap <= 1):
            raise UsageError(f"the MIP gap must be a relative gap between 0 and 1, not {self.mip_gap!r}")
        for name in ("lin_iterations", "max_iterations"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise UsageError(f"{name} must be a whole number of at least 1, not {value!r}")
        for name, words in WORD_OPTIONS.items():
            if getattr(self, name) not in words:
                raise UsageError(f"{name} must be one of {', '.join(words)}, not {getattr(self, name)!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise UsageError(f"the seed must be a whole number of at least 0, not {self.seed!r}")
