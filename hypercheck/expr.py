"""Numerical evaluation and analysis of core expressions (no ``eval``: a tree walk)."""

from __future__ import annotations

from typing import Callable

import numpy as np

from .core import Binary, Const, Expr, Unary, Var

_UNARY = {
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


_BINARY = {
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
                for v, c in lb[0].items():
                    coefs[v] = coefs.get(v, 0.0) + s * c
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
