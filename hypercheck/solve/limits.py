"""The budget of one run: the one object that carries every solver and loop limit."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ..core import Options


@dataclass(frozen=True)
class Limits:
    """The spec's options with the command line's overrides applied.

    ``time_limit`` and ``mip_gap`` go to every MILP solve; ``lin_iterations`` bounds a
    sequential linearisation, ``max_iterations`` a CEGIS loop; ``seed`` makes
    falsification reproducible.
    """

    time_limit: float | None  # seconds per MILP solve; None: no limit
    mip_gap: float
    lin_iterations: int
    max_iterations: int
    seed: int

    @classmethod
    def of(cls, options: Options, **overrides) -> "Limits":
        """The options' values, each replaced by an override that is not None."""
        values = {f.name: getattr(options, f.name) for f in dataclasses.fields(options)}
        unknown = set(overrides) - set(values)
        if unknown:
            raise TypeError(f"unknown limit(s): {', '.join(sorted(unknown))}")
        values.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**values)
