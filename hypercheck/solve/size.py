"""How large the MILP of synth or verify will be, known before it is built: a huge horizon is refused, not run out of memory.

The estimate is a lower bound: every decision trace has a variable for each state
at each of the horizon + 1 steps and for each input at each of the horizon's steps,
and the formula at least one variable or row per distinct node.  The traces of the
prefix's first block are always decisions.  A spec over ``Limits.max_size`` (the
option ``max_size``, ``--max-size``) is refused with an error at its horizon.
"""

from __future__ import annotations

from .. import core as C
from ..core.walk import nodes
from ..errors import SpecError
from .limits import Limits


def model_size(spec: C.Spec) -> int:
    """A lower bound of the variables plus rows of the MILP that synth or verify builds for ``spec``."""
    first = spec.prefix[0].kind if spec.prefix else None
    block = next((i for i, q in enumerate(spec.prefix) if q.kind != first), len(spec.prefix))
    per_trace = (spec.horizon + 1) * len(spec.system.states) + spec.horizon * len(spec.system.inputs)
    formula = sum(1 for _ in nodes(spec.body)) if spec.body is not None else 0
    return max(block, 1) * per_trace + formula


def check_model_size(spec: C.Spec, limits: Limits) -> None:
    """Raise a :class:`SpecError` at the horizon if the MILP would be larger than ``limits.max_size``."""
    size = model_size(spec)
    if size > limits.max_size:
        raise SpecError(
            f"with horizon {spec.horizon:,} the MILP would have at least {size:,} variables and rows,"
            f" more than the limit of {limits.max_size:,}", spec.horizon_span,
            "lower the horizon, or raise the limit with --max-size N (option max_size = N in the spec,"
            " max_size=N in the API) if the machine has the memory")
