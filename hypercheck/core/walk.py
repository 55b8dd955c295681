"""One generic traversal of core formulas: children, rebuild, fold, transform, and the analyses built on it.

Passes that only need "visit every node" or "rebuild bottom-up" are written
with these instead of a recursion of their own (pysmt's walkers are the model).
Passes with their own semantics per node (the monitor, the encoder) stay
closed ``match`` statements over the node types.

Results are memoised by node identity within one call, so a subformula shared
by several parents (definitions expanded at several call sites share nothing,
but a negation normal form or an ``Until`` unfolding does) is visited once and
no tree is re-hashed on the way.
"""

from __future__ import annotations

import dataclasses
from typing import Callable, Iterator, TypeVar

from .expr import Binary, Unary, Var, rename_trace_in, variables
from .formula import Always, And, Atom, BoolConst, Eventually, Formula, Not, Or, Until

R = TypeVar("R")


# ---------------------------------------------------------------------------
# Formulas


def children(f: Formula) -> tuple[Formula, ...]:
    """The direct subformulas of ``f`` (atoms and constants have none)."""
    match f:
        case Not(a) | Eventually(_, _, a) | Always(_, _, a):
            return (a,)
        case And(args) | Or(args):
            return args
        case Until(_, _, a, b):
            return (a, b)
        case BoolConst() | Atom():
            return ()
    raise TypeError(f"not a core formula: {f!r}")


def rebuild(f: Formula, kids: tuple[Formula, ...]) -> Formula:
    """``f`` with its subformulas replaced by ``kids`` (same kind, bounds and labels); ``f`` itself if unchanged."""
    old = children(f)
    if len(kids) == len(old) and all(k is o for k, o in zip(kids, old)):
        return f
    match f:
        case Not():
            return Not(kids[0])
        case And():
            return And(tuple(kids))
        case Or():
            return dataclasses.replace(f, args=tuple(kids))  # keeps the implication's premise text
        case Eventually(lo, hi, _):
            return Eventually(lo, hi, kids[0])
        case Always(lo, hi, _):
            return Always(lo, hi, kids[0])
        case Until(lo, hi, _, _):
            return Until(lo, hi, kids[0], kids[1])
    raise TypeError(f"{f!r} has no subformulas to replace")


def fold(f: Formula, combine: Callable[[Formula, tuple], R]) -> R:
    """Bottom-up value of ``f``: ``combine(node, values of its children)``, each node computed once.

    Iterative (a deep formula does not hit Python's recursion limit).
    """
    memo: dict[int, R] = {}
    stack: list[tuple[Formula, bool]] = [(f, False)]
    while stack:
        node, ready = stack.pop()
        if id(node) in memo:
            continue
        kids = children(node)
        if ready:
            memo[id(node)] = combine(node, tuple(memo[id(k)] for k in kids))
            continue
        stack.append((node, True))
        stack.extend((k, False) for k in kids if id(k) not in memo)
    return memo[id(f)]


def transform(f: Formula, rewrite: Callable[[Formula], Formula]) -> Formula:
    """``f`` rebuilt bottom-up: each node's children are rewritten first, then ``rewrite`` sees the node."""
    return fold(f, lambda node, kids: rewrite(rebuild(node, kids)))


def nodes(f: Formula) -> Iterator[Formula]:
    """Every distinct node of ``f`` (by identity), parents before children."""
    seen: set[int] = set()
    stack = [f]
    while stack:
        node = stack.pop()
        if id(node) in seen:
            continue
        seen.add(id(node))
        yield node
        stack.extend(reversed(children(node)))


def atoms(f: Formula) -> Iterator[Atom]:
    """Every distinct atom of ``f``."""
    return (n for n in nodes(f) if isinstance(n, Atom))


def map_atoms(f: Formula, fn: Callable[[Atom], Formula]) -> Formula:
    """``f`` with every atom replaced by ``fn(atom)``."""
    return transform(f, lambda n: fn(n) if isinstance(n, Atom) else n)


def rename_trace(f: Formula, old: int, new: int) -> Formula:
    """``f`` with trace position ``old`` renamed to ``new`` (e.g. a key for equal per-trace parts)."""
    return map_atoms(f, lambda a: dataclasses.replace(a, rows=tuple(rename_trace_in(r, old, new) for r in a.rows)))


# ---------------------------------------------------------------------------
# Analyses every stage needs


def depth(f: Formula) -> int:
    """Number of steps after ``t`` that ``f`` at ``t`` looks at."""

    def combine(node: Formula, kids: tuple[int, ...]) -> int:
        reach = max(kids, default=0)
        if isinstance(node, (Eventually, Always, Until)):
            return node.hi + reach
        return reach

    return fold(f, combine)


def nesting(f: Formula) -> int:
    """How many levels deep ``f`` nests: formula operators and, under each atom, its rows' expressions.

    Iterative, unlike the other analyses: it is how a checker tells a formula too
    deep to recurse over before any recursive pass meets it.
    """
    deepest = 0
    stack: list[tuple[object, int]] = [(f, 1)]
    while stack:
        node, d = stack.pop()
        deepest = max(deepest, d)
        if isinstance(node, Atom):
            stack.extend((r, d + 1) for r in node.rows)
        elif isinstance(node, Unary):
            stack.append((node.arg, d + 1))
        elif isinstance(node, Binary):
            stack.extend(((node.left, d + 1), (node.right, d + 1)))
        elif isinstance(node, (Not, And, Or, Eventually, Always, Until)):
            stack.extend((c, d + 1) for c in children(node))
    return deepest


def region_polarity(f: Formula) -> dict[str, frozenset[bool]]:
    """The declared regions whose membership ``f`` tests, each with the polarities it is tested in.

    ``True``: under an even number of negations (the formula asks for the membership),
    ``False``: under an odd number (it asks for its absence); a union's members are named.
    """

    def combine(node: Formula, kids: tuple[dict[str, frozenset[bool]], ...]) -> dict[str, frozenset[bool]]:
        if isinstance(node, Atom):
            return {node.region: frozenset((True,))} if node.region else {}
        out: dict[str, frozenset[bool]] = {}
        for k in kids:
            for name, ps in k.items():
                out[name] = out.get(name, frozenset()) | ps
        if isinstance(node, Not):
            out = {name: frozenset(not p for p in ps) for name, ps in out.items()}
        return out

    return fold(f, combine)


def formula_variables(f: Formula) -> frozenset[Var]:
    """Every variable occurring in the rows of ``f``'s atoms."""
    return frozenset(v for a in atoms(f) for r in a.rows for v in variables(r))


def traces_used(f: Formula) -> frozenset[int]:
    """Trace-prefix positions that the formula's atoms refer to."""
    return frozenset(v.trace for v in formula_variables(f) if v.trace is not None)
