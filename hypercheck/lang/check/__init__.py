"""Gives back the checked core of a parsed spec: names resolved, constants evaluated, definitions expanded, desugared.

Every user mistake becomes a :class:`SpecError` carrying the span of the
offending text; independent mistakes are collected and raised together as
:class:`SpecErrors`.  What comes out (``core.Spec``) is the only thing later
stages see: no definitions, expansions, implications, unions, chained
comparisons, outputs or parameters are left in it.

The modules go from the shared state up to the whole spec, each importing only
those before it: ``scope`` (names, errors, values), ``expressions``, then
``system`` and ``regions``, ``formulas``, ``objective`` and ``spec``.
"""

from __future__ import annotations

from ... import core as C
from .. import syntax as A
from .scope import EmptinessTest, Scope
from .spec import check_spec

__all__ = ["EmptinessTest", "check"]


def check(tree: A.SpecFile, path: str = "<spec>", *, is_empty: EmptinessTest) -> C.Spec:
    """The core spec of a parsed one; raises :class:`SpecErrors` listing every problem found.

    ``is_empty(A, b, lo, hi)`` says whether ``{x : A x <= b, lo <= x <= hi}`` is
    empty; the checker asks it about initial sets and polytopes.
    """
    return check_spec(Scope(path, is_empty), tree)
