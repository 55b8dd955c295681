"""Normal forms of core formulas: negation normal form and constant folding with flattening.

The encoder works on ``simplify(nnf(simplify(body)))``: every subformula then
has one polarity, so only the "indicator implies the subformula" direction
needs encoding.
"""

from __future__ import annotations

from .expr import Binary, Const, Unary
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


# -- abs in a comparison, exactly --------------------------------------------------------------------

_MAX_ABS_SPLITS = 3  # convex rows split per atom: 2^3 disjuncts at most


def _has_abs(e) -> bool:
    match e:
        case Unary(op, arg):
            return op == "abs" or _has_abs(arg)
        case Binary(_, left, right):
            return _has_abs(left) or _has_abs(right)
    return False


def _abs_term(t):
    """``t`` as ``(s, y)`` with ``t == s * abs(y)`` exactly (``s`` is +1 or -1), where ``t`` is an ``abs``
    alone, negated, or scaled by a constant on either side (``c * abs(e) == abs(c * e)`` for ``c >= 0``,
    and ``-abs(c * e)`` for ``c < 0``: a product's magnitude does not depend on the signs); else None."""
    match t:
        case Unary("abs", e):
            return 1, e
        case Unary("neg", Unary("abs", e)):
            return -1, e
        case Binary("*", Const(c), Unary("abs", e)) if not _has_abs(e):
            return (1 if c >= 0 else -1), Binary("*", Const(c), e)
        case Binary("*", Unary("abs", e), Const(c)) if not _has_abs(e):
            return (1 if c >= 0 else -1), Binary("*", e, Const(c))
    return None


def _abs_split(row):
    """``row`` as ``(kind, a, b)`` with ``row == min(a, b)`` (kind 'min') or ``max(a, b)`` ('max'), exactly
    as floating-point numbers, where an ``abs`` term of it stands alone with a sign; else None.

    With ``T = s * abs(y)`` and ``X`` free of ``abs``: ``X - abs(y) = min(X - y, X + y)``, ``abs(y) - X =
    max(y - X, -y - X)``, ``abs(y) + X = max(y + X, X - y)``, ``abs(y) = max(y, -y)``, and their negatives
    the other way: the absolute value is the max of its argument and its negation, and on each side
    the one addition or subtraction rounds as the original's does (``x - y`` is ``x + (-y)``).
    """
    t = _abs_term(row)
    if t is not None:
        s, y = t
        return ("max", y, Unary("neg", y)) if s > 0 else ("min", Unary("neg", y), y)
    if not isinstance(row, Binary) or row.op not in "+-":
        return None
    left, right = _abs_term(row.left), _abs_term(row.right)
    if left is not None and not _has_abs(row.right):
        (s, y), x = left, row.right
        if row.op == "+":  # s|y| + x
            a, b = Binary("+", y, x), Binary("-", x, y)
            return ("max", a, b) if s > 0 else ("min", b, a)
        a, b = Binary("-", y, x), Binary("-", Unary("neg", y), x)  # s|y| - x
        return ("max", a, b) if s > 0 else ("min", b, a)
    if right is not None and not _has_abs(row.left):
        x, (s, y) = row.left, right
        sign = s if row.op == "+" else -s  # x + s|y|, or x - s|y|
        a, b = Binary("+", x, y), Binary("-", x, y)
        return ("max", a, b) if sign > 0 else ("min", b, a)
    return None


def _split_atom(a: Atom) -> Formula:
    rows: list = []
    choices: list[tuple] = []  # the convex rows: each is max(a, b), a disjunction over the atom
    work = list(a.rows)
    while work:
        r = work.pop(0)
        s = _abs_split(r) if _has_abs(r) else None
        if s is None:
            rows.append(r)
        elif s[0] == "min":
            work[:0] = [s[1], s[2]]  # a row each; either may hold another abs
        elif len(choices) < _MAX_ABS_SPLITS:
            choices.append((s[1], s[2]))
        else:
            rows.append(r)
    if not choices and len(rows) == len(a.rows) and rows == list(a.rows):
        return a
    if not choices:
        return Atom(a.kind, tuple(rows), a.strict, a.label, a.span)
    options: list[list] = [[]]
    for pair in choices:
        options = [o + [side] for o in options for side in pair]
    parts = tuple(_split_atom(Atom(a.kind, tuple(rows + o), a.strict, a.label, a.span)) for o in options)
    return Or(parts)


def split_abs(f: Formula) -> Formula:
    """``f`` with each comparison in which ``abs`` stands alone with a sign (``abs(e) <= c``,
    ``abs(e) >= c``, ``c - abs(e) >= 0``, ...) written without it: a concave ``abs`` as two rows of
    its atom, a convex one as a disjunction of two atoms. Robustness and truth are exactly the same
    (equal floating-point numbers; a zero may come back as -0.0); what was a nonlinear row is then affine where ``e`` is, so the
    encoder states it exactly instead of linearising it. Other uses of ``abs`` are left as they are."""

    def rewrite(node: Formula) -> Formula:
        return _split_atom(node) if isinstance(node, Atom) and node.kind is AtomKind.COMPARE else node

    return transform(f, rewrite)
