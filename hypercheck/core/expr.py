"""Core expressions: the nodes (numbered state/input variables, constants, operators) and their algebra.

Evaluation is a tree walk (never ``eval``); ``linear_form``, ``substitute``, ``derivative`` and
``to_text`` analyse and rewrite expressions for the checker, encoder and reports.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Literal, Union

import numpy as np


class CachedHash:
    """A slot for a node's hash: frozen dataclasses recompute ``__hash__`` over the whole subtree on every call.

    A formula's nodes are dictionary keys in the encoder (equal subformulas are encoded once),
    and hashing a deep tree at each lookup cost 15% of a linearised solve.  The hash is the
    dataclass's own (so equality and hashing agree as before), computed once per node.
    """

    __slots__ = ("_hash",)
    # Set by @dataclass on each node class (an annotation only: no class attribute here).
    __dataclass_fields__: ClassVar[dict[str, Any]]

    # A pickle carries the fields only: a hash of strings differs from process to process.
    def __getstate__(self):
        return tuple(getattr(self, f) for f in self.__dataclass_fields__)

    def __setstate__(self, state):
        for f, v in zip(self.__dataclass_fields__, state):
            object.__setattr__(self, f, v)


def cached_hash(cls):
    """``cls`` (a frozen dataclass deriving from :class:`CachedHash`) with its generated hash computed once per node."""
    compute = cls.__hash__

    def __hash__(self):
        try:
            return self._hash
        except AttributeError:
            h = compute(self)
            object.__setattr__(self, "_hash", h)
            return h

    cls.__hash__ = __hash__
    return cls


@dataclass(frozen=True, slots=True)
class Const:
    value: float


@dataclass(frozen=True, slots=True)
class Var:
    """State (``kind='x'``) or input (``kind='u'``) component ``index``.

    ``trace`` is the position of the trace variable in the quantifier prefix
    for expressions inside formulas, and ``None`` inside the system dynamics.
    """

    kind: Literal["x", "u"]
    index: int
    trace: int | None = None


UNARY_OPS = ("neg", "sin", "cos", "tan", "exp", "log", "sqrt", "abs")
BINARY_OPS = ("+", "-", "*", "/", "^")


@cached_hash
@dataclass(frozen=True, slots=True)
class Unary(CachedHash):
    op: str  # one of UNARY_OPS
    arg: "Expr"


@cached_hash
@dataclass(frozen=True, slots=True)
class Binary(CachedHash):
    op: str  # one of BINARY_OPS
    left: "Expr"
    right: "Expr"


Expr = Union[Const, Var, Unary, Binary]


_UNARY: dict[str, Callable[..., Any]] = {
    "neg": np.negative,
    "sin": np.sin,
    "cos": np.cos,
    "tan": np.tan,
    "exp": np.exp,
    "log": np.log,
    "sqrt": np.sqrt,
    "abs": np.abs,
}


def _pow(a, b):
    return np.power(a, b)


_BINARY: dict[str, Callable[..., Any]] = {
    "+": np.add,
    "-": np.subtract,
    "*": np.multiply,
    "/": np.divide,
    "^": _pow,
}


def evaluate(e: Expr, lookup: Callable[[Var], np.ndarray | float]):
    """The value of ``e`` with every variable replaced by ``lookup(var)`` (numpy broadcasting)."""
    match e:
        case Const(v):
            return v
        case Var():
            return lookup(e)
        case Unary(op, a):
            return _UNARY[op](evaluate(a, lookup))
        case Binary(op, a, b):
            return _BINARY[op](evaluate(a, lookup), evaluate(b, lookup))
    raise TypeError(f"not a core expression: {e!r}")


def evaluate_const(e: Expr) -> float:
    """The value of a variable-free expression, as a Python float (may be inf/nan)."""

    def no_vars(v: Var):
        raise ValueError(f"expression is not constant: it uses {v}")

    with np.errstate(all="ignore"):
        return float(evaluate(e, no_vars))


def variables(e: Expr) -> frozenset[Var]:
    """Every variable occurring in ``e``."""
    match e:
        case Const():
            return frozenset()
        case Var():
            return frozenset((e,))
        case Unary(_, a):
            return variables(a)
        case Binary(_, a, b):
            return variables(a) | variables(b)
    raise TypeError(f"not a core expression: {e!r}")


def linear_form(e: Expr) -> tuple[dict[Var, float], float] | None:
    """``(coefficients, constant)`` with ``e == sum(c*v) + constant``, or None if ``e`` is not affine."""
    match e:
        case Const(v):
            return {}, float(v)
        case Var():
            return {e: 1.0}, 0.0
        case Unary("neg", a):
            la = linear_form(a)
            if la is None:
                return None
            return {v: -c for v, c in la[0].items()}, -la[1]
        case Unary():
            return None if variables(e) else ({}, evaluate_const(e))
        case Binary(op, a, b):
            la, lb = linear_form(a), linear_form(b)
            if la is None or lb is None:
                return None if variables(e) else ({}, evaluate_const(e))
            if op in ("+", "-"):
                s = 1.0 if op == "+" else -1.0
                coefs = dict(la[0])
                for w, c in lb[0].items():  # w, not v: v is Const(v)'s float above
                    coefs[w] = coefs.get(w, 0.0) + s * c
                return {v: c for v, c in coefs.items() if c != 0.0}, la[1] + s * lb[1]
            if op == "*":
                if not la[0]:
                    k = la[1]
                    return {v: k * c for v, c in lb[0].items() if k * c != 0.0}, k * lb[1]
                if not lb[0]:
                    k = lb[1]
                    return {v: k * c for v, c in la[0].items() if k * c != 0.0}, k * la[1]
                return None
            if op == "/":
                if lb[0] or lb[1] == 0.0:
                    return None
                k = 1.0 / lb[1]
                return {v: k * c for v, c in la[0].items()}, k * la[1]
            if op == "^":
                if lb[0]:
                    return None
                if not la[0]:
                    return {}, evaluate_const(e)
                if lb[1] == 1.0:
                    return la
                if lb[1] == 0.0:
                    return {}, 1.0
                return None
    raise TypeError(f"not a core expression: {e!r}")


@dataclass(frozen=True)
class Piecewise:
    """``sum(coefs[v] * v) + const + sum(c * |arg| for c, arg in abs_terms)``: an affine
    expression plus constant multiples of absolute values of such expressions (nested to any
    depth). What the encoder states exactly with one auxiliary column per ``abs`` (and a binary
    where its sign is not fixed), instead of linearising it."""

    coefs: dict
    const: float
    abs_terms: tuple = ()  # ((c, Piecewise), ...)


def _pw_scale(p: Piecewise, k: float) -> Piecewise:
    return Piecewise({v: k * c for v, c in p.coefs.items() if k * c != 0.0}, k * p.const,
                     tuple((k * c, a) for c, a in p.abs_terms if k * c != 0.0))


def piecewise_form(e: Expr) -> Piecewise | None:
    """``e`` as a :class:`Piecewise` (affine, or sums, differences, negations and constant
    multiples or quotients of ``abs`` of such), or None when it is anything else. Affine
    expressions give ``abs_terms == ()`` and the coefficients of :func:`linear_form`."""
    lf = linear_form(e)
    if lf is not None:
        return Piecewise(lf[0], lf[1])
    match e:
        case Unary("abs", a):
            pa = piecewise_form(a)
            return None if pa is None else Piecewise({}, 0.0, ((1.0, pa),))
        case Unary("neg", a):
            pa = piecewise_form(a)
            return None if pa is None else _pw_scale(pa, -1.0)
        case Binary("+" | "-" as op, a, b):
            pa, pb = piecewise_form(a), piecewise_form(b)
            if pa is None or pb is None:
                return None
            if op == "-":
                pb = _pw_scale(pb, -1.0)
            coefs = dict(pa.coefs)
            for w, c in pb.coefs.items():
                coefs[w] = coefs.get(w, 0.0) + c
            return Piecewise({v: c for v, c in coefs.items() if c != 0.0}, pa.const + pb.const,
                             pa.abs_terms + pb.abs_terms)
        case Binary("*", a, b):
            for k, other in ((a, b), (b, a)):
                if not variables(k):
                    po = piecewise_form(other)
                    return None if po is None else _pw_scale(po, evaluate_const(k))
            return None
        case Binary("/", a, b):
            if variables(b):
                return None
            d = evaluate_const(b)
            pa = piecewise_form(a)
            return None if pa is None or d == 0.0 or not np.isfinite(1.0 / d) else _pw_scale(pa, 1.0 / d)
    return None


def substitute(e: Expr, f: Callable[[Var], Expr]) -> Expr:
    """``e`` with each variable ``v`` replaced by the expression ``f(v)``."""
    match e:
        case Const():
            return e
        case Var():
            return f(e)
        case Unary(op, a):
            return Unary(op, substitute(a, f))
        case Binary(op, a, b):
            return Binary(op, substitute(a, f), substitute(b, f))
    raise TypeError(f"not a core expression: {e!r}")


def rename_trace_in(e: Expr, old: int, new: int) -> Expr:
    """``e`` with the variables of trace position ``old`` moved to position ``new``."""
    return substitute(e, lambda v: Var(v.kind, v.index, new) if v.trace == old else v)


def to_text(e: Expr, name: Callable[[Var], str]) -> str:
    """A readable rendering of ``e`` (for reports), variables named by ``name``."""
    prec = {"+": 1, "-": 1, "*": 2, "/": 2, "^": 4}

    def go(x: Expr, outer: int) -> str:
        match x:
            case Const(v):
                s = repr(float(v)) if not float(v).is_integer() else str(int(v))
                return f"({s})" if v < 0 and outer > 0 else s
            case Var():
                return name(x)
            case Unary("neg", a):
                s = "-" + go(a, 3)
                return f"({s})" if outer >= 3 else s
            case Unary(op, a):
                return f"{op}({go(a, 0)})"
            case Binary(op, a, b):
                p = prec[op]
                right_p = p if op == "^" else p + 1
                left_p = p + 1 if op == "^" else p
                s = f"{go(a, left_p)} {op} {go(b, right_p)}"
                return f"({s})" if p < outer else s
        raise TypeError(f"not a core expression: {x!r}")

    return go(e, 0)


def _mul(a: Expr, b: Expr) -> Expr:
    if isinstance(a, Const) and a.value == 0.0 or isinstance(b, Const) and b.value == 0.0:
        return Const(0.0)
    if isinstance(a, Const) and a.value == 1.0:
        return b
    if isinstance(b, Const) and b.value == 1.0:
        return a
    return Binary("*", a, b)


def _add(a: Expr, b: Expr) -> Expr:
    if isinstance(a, Const) and a.value == 0.0:
        return b
    if isinstance(b, Const) and b.value == 0.0:
        return a
    return Binary("+", a, b)


def _sub(a: Expr, b: Expr) -> Expr:
    if isinstance(b, Const) and b.value == 0.0:
        return a
    if isinstance(a, Const) and a.value == 0.0:
        return Unary("neg", b)
    return Binary("-", a, b)


def derivative(e: Expr, v: Var) -> Expr:
    """The exact partial derivative of ``e`` with respect to ``v`` (symbolic, lightly simplified)."""
    match e:
        case Const():
            return Const(0.0)
        case Var():
            return Const(1.0 if e == v else 0.0)
        case Unary(op, a):
            da = derivative(a, v)
            if isinstance(da, Const) and da.value == 0.0:
                return Const(0.0)
            # A typed table: a dict literal's value type would be the join of its nodes, `object`.
            outers: dict[str, Expr] = {
                "neg": Const(-1.0),
                "sin": Unary("cos", a),
                "cos": Unary("neg", Unary("sin", a)),
                "tan": Binary("+", Const(1.0), Binary("^", Unary("tan", a), Const(2.0))),
                "exp": Unary("exp", a),
                "log": Binary("/", Const(1.0), a),
                "sqrt": Binary("/", Const(0.5), Unary("sqrt", a)),
                # d|a| = sign(a) da; at a = 0 this gives 0, a valid subgradient.
                "abs": _sign(a),
            }
            return _mul(outers[op], da)
        case Binary(op, a, b):
            da, db = derivative(a, v), derivative(b, v)
            if op == "+":
                return _add(da, db)
            if op == "-":
                return _sub(da, db)
            if op == "*":
                return _add(_mul(da, b), _mul(a, db))
            if op == "/":
                # (da b - a db) / b^2
                return Binary("/", _sub(_mul(da, b), _mul(a, db)), Binary("^", b, Const(2.0)))
            if op == "^":
                if not variables(b):
                    k = evaluate_const(b)
                    return _mul(_mul(Const(k), Binary("^", a, Const(k - 1.0))), da)
                # a^b = exp(b log a)
                return _mul(e, _add(_mul(db, Unary("log", a)), _mul(b, Binary("/", da, a))))
    raise TypeError(f"not a core expression: {e!r}")


def _sign(a: Expr) -> Expr:
    """sign(a) in the core's operators: a / (|a| + tiny), which is 0 at a = 0 and +-1 elsewhere."""
    return Binary("/", a, Binary("+", Unary("abs", a), Const(1e-300)))
