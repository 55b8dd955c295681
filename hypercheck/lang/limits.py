"""The language's size limits: how large and how deep a spec may be (docs/language.md, "Limits").

Each one turns a spec that would exhaust time, memory or the interpreter's
stack into an error with a position, before the work starts.
"""

from __future__ import annotations

# Bytes of spec text that load() reads; a larger file (or one that is not a regular file) is refused unread.
MAX_SPEC_BYTES = 1 << 20  # 1 MiB

# Levels the syntax may nest (operators inside operators: ``!!!p``, ``G[0,1] G[0,1] p``,
# ``p -> q -> r``; the terms of a sum or product are a flat chain, grouped to nest about
# 32 log32(n) levels, lang/parse.py).  Checked without recursion before anything recurses over the tree.
MAX_NESTING = 1000

# Levels the checked formula may nest once definitions are expanded (formula operators, then the
# expressions of its atoms): a chain of definitions can nest deeper than any one of them.
MAX_FORMULA_NESTING = 4000

# Syntax nodes that expanding definitions and any/all expansions may build, counted before each
# expansion is built (combinations and permutations are counted, never enumerated, first).
MAX_EXPANSION_NODES = 100_000
