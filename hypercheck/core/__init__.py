"""The checked, normalised core: what the monitor, the simulator and the encoder see.

The surface language (``lang/syntax.py``) is rich: definitions, expansions, implications,
region unions, chained equalities, named outputs and parameters.  ``lang/check``
reduces all of that, once, to the small core defined here:

* expressions over numbered state/input variables (:class:`Var`), with
  parameters folded to constants and outputs substituted by their definition;
* atoms that are conjunctions of scalar rows ``e_k >= 0`` (robustness
  ``min_k e_k``), tagged with what they came from;
* ``Not``, n-ary ``And``/``Or``, and the bounded temporal operators
  ``Eventually``, ``Always`` and ``Until`` (seed-paper convention).

``Eventually`` and ``Always`` stay primitive rather than being rewritten into
``Until``: every consumer (monitor, MILP encoder) has a direct, cheaper rule for
a sliding max/min than for an until with a constant-true left side.
"""

from .expr import BINARY_OPS, UNARY_OPS, Binary, Const, Expr, Unary, Var
from .formula import Always, And, Atom, AtomKind, BoolConst, Eventually, Formula, Not, Or, Until
from .spec import (EXPECT_VALUES, Expect, InitSet, InputDecl, Objective, ObjectiveTerm, ObjectiveTermKind, Options,
                   Output, Quantifier, QuantifierKind, Region, Spec, StateDecl, System, Word, SOLVERS, WITNESSES,
                   WORD_OPTIONS, NODE_LIMIT_MAX, SEED_MAX)
from .walk import depth, nesting, region_polarity, traces_used

__all__ = [
    "BINARY_OPS", "UNARY_OPS", "Binary", "Const", "Expr", "Unary", "Var",
    "Always", "And", "Atom", "AtomKind", "BoolConst", "Eventually", "Formula", "Not", "Or", "Until",
    "depth", "nesting", "region_polarity", "traces_used",
    "EXPECT_VALUES", "Expect", "Word", "InitSet", "InputDecl", "Objective", "ObjectiveTerm", "ObjectiveTermKind",
    "Options", "Output", "Quantifier", "QuantifierKind", "Region", "Spec", "StateDecl", "System",
    "SOLVERS", "WITNESSES", "WORD_OPTIONS", "NODE_LIMIT_MAX", "SEED_MAX",
]
