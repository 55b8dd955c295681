"""Normal forms of core formulas: negation normal form and constant folding with flattening.

The encoder works on ``simplify(nnf(simplify(body)))``: every subformula then
has one polarity, so only the "indicator implies the subformula" direction
needs encoding.
"""

from __future__ import annotations

from .expr import Unary
from .formula import Always, And, Atom, AtomKind, BoolConst, Eventually, Formula, Not, Or, Until
from .walk import fold, transform


def _negated_atom(a: Atom) -> Formula:
    # not (min_k e_k >= 0) is max_k (-e_k > 0): one strictness-flipped row per disjunct.
    parts = tuple(Atom(AtomKind.COMPARE, (Unary("neg", r),), not a.strict, f"!({a.label})", a.span) for r in a.rows)
    return parts[0] if len(parts) == 1 else Or(parts)


def _both(node: Formula, kids: tuple[tuple[Formula, Formula], ...]) -> tuple[Formula, Formula]:
    """``(nnf(node), nnf(not node))`` from the same pair for each child."""
    match node:
        case BoolConst(v):
            return node, BoolConst(not v)
        case Atom():
            return node, _negated_atom(node)
        case Not():
            pos, neg = kids[0]
            return neg, pos
        case And():
            return And(tuple(p for p, _ in kids)), Or(tuple(n for _, n in kids))
        case Or():
            return Or(tuple(p for p, _ in kids)), And(tuple(n for _, n in kids))
        case Eventually(lo, hi, _):
            return Eventually(lo, hi, kids[0][0]), Always(lo, hi, kids[0][1])
        case Always(lo, hi, _):
            return Always(lo, hi, kids[0][0]), Eventually(lo, hi, kids[0][1])
        case Until(lo, hi, _, _):
            (pa, na), (pb, nb) = kids
            # not(a U[lo,hi] b) at t: for every t' in [t+lo, t+hi], b fails at t' or a fails
            # somewhere in [t+lo, t'].
            neg = And(tuple(
                Or((Eventually(lo + k, lo + k, nb), Eventually(lo, lo + k, na))) for k in range(hi - lo + 1)
            ))
            return Until(lo, hi, pa, pb), neg
    raise TypeError(f"not a core formula: {node!r}")


def nnf(f: Formula, neg: bool = False) -> Formula:
    """``f`` (negated when ``neg``) with negations only inside atom rows."""
    pos, negated = fold(f, _both)
    return negated if neg else pos


def _simplify_node(f: Formula) -> Formula:
    """One node whose children are already simplified: fold constants, flatten, drop duplicates."""
    match f:
        case And(args) | Or(args):
            is_and = isinstance(f, And)
            out: list[Formula] = []
            for s in args:
                if isinstance(s, BoolConst):
                    if s.value != is_and:  # False in And, True in Or
                        return BoolConst(not is_and)
                    continue
                if isinstance(s, type(f)):
                    out.extend(s.args)
                else:
                    out.append(s)
            out = list(dict.fromkeys(out))
            if not out:
                return BoolConst(is_and)
            return out[0] if len(out) == 1 else type(f)(tuple(out))
        case Eventually(_, _, s) | Always(_, _, s):
            return s if isinstance(s, BoolConst) else f
        case Until(lo, hi, sa, sb):
            if isinstance(sb, BoolConst) and not sb.value:
                return sb
            if isinstance(sa, BoolConst) and sa.value:
                return _simplify_node(Eventually(lo, hi, sb))
            return f
        case Not(s):
            return BoolConst(not s.value) if isinstance(s, BoolConst) else f
    return f


def simplify(f: Formula) -> Formula:
    """``f`` with constants folded and nested conjunctions/disjunctions flattened."""
    return transform(f, _simplify_node)
