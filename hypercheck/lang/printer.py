"""Surface AST back to ``.hstl`` text, parenthesised so that ``parse(to_text(t)) == t``."""

from __future__ import annotations

from . import syntax as A

# Precedence levels of the grammar, lowest first.
EXPANSION, IFF, IMPLIES, DISJ, CONJ, UNTIL, PREFIX, COMPARE, SUM, PRODUCT, NEG, POWER, PRIMARY = range(13)


def _num(v: float) -> str:
    if v != v or v in (float("inf"), float("-inf")):
        # Not writable as a literal; 1e999 parses back to inf (which the checker rejects).
        return "1e999" if v > 0 else "(0 * 1e999)" if v != v else "(-1e999)"
    if float(v).is_integer() and abs(v) < 1e16:
        return str(int(v))
    return repr(float(v))


def _level(n) -> int:
    match n:
        case A.Expansion():
            return EXPANSION
        case A.Iff():
            return IFF
        case A.Implies():
            return IMPLIES
        case A.Or():
            return DISJ
        case A.And():
            return CONJ
        case A.Until():
            return UNTIL
        case A.Not() | A.Eventually() | A.Always():
            return PREFIX
        case A.Compare() | A.Member():
            return COMPARE
        case A.Arith(op="+" | "-"):
            return SUM
        case A.Arith(op="*" | "/"):
            return PRODUCT
        case A.Neg():
            return NEG
        case A.Arith(op="^"):
            return POWER
    return PRIMARY


def expr_text(n, min_level: int = EXPANSION) -> str:
    """The text of an expression node, in parentheses if its level is below ``min_level``."""
    s = _expr(n)
    return f"({s})" if _level(n) < min_level else s


def _expr(n) -> str:
    match n:
        case A.Number(v):
            return _num(v)
        case A.Name(i):
            return i
        case A.BoolLit(v):
            return "true" if v else "false"
        case A.TraceRef(t, f):
            return f"{t.id}.{f.id}"
        case A.Call(f, args):
            return f"{f.id}({', '.join(expr_text(a) for a in args)})"
        case A.Index(b, i):
            return f"{expr_text(b, PRIMARY)}[{expr_text(i)}]"
        case A.Tuple(items):
            return "(" + ", ".join(expr_text(x) for x in items) + ")"
        case A.Neg(a):
            return "-" + expr_text(a, NEG)
        case A.Arith("^", l, r):
            return f"{expr_text(l, PRIMARY)} ^ {expr_text(r, NEG)}"
        case A.Arith(op, l, r):
            lv = _level(n)
            return f"{expr_text(l, lv)} {op} {expr_text(r, lv + 1)}"
        case A.Compare(ops, operands):
            parts = [expr_text(operands[0], SUM)]
            for op, x in zip(ops, operands[1:]):
                parts += [op, expr_text(x, SUM)]
            return " ".join(parts)
        case A.Member(s, r, neg):
            return f"{expr_text(s, SUM)} {'not in' if neg else 'in'} {region_text(r)}"
        # Comparisons under a prefix operator get parentheses only for the reader.
        case A.Not(a):
            return "!" + expr_text(a, SUM)
        case A.Eventually(iv, a):
            return f"F{interval_text(iv)} {expr_text(a, SUM)}"
        case A.Always(iv, a):
            return f"G{interval_text(iv)} {expr_text(a, SUM)}"
        case A.Until(iv, l, r):
            return f"{expr_text(l, PREFIX)} U{interval_text(iv)} {expr_text(r, PREFIX)}"
        case A.And(args):
            return " & ".join(expr_text(a, UNTIL) for a in args)
        case A.Or(args):
            return " | ".join(expr_text(a, CONJ) for a in args)
        case A.Implies(l, r):
            return f"{expr_text(l, DISJ)} -> {expr_text(r, IMPLIES)}"
        case A.Iff(l, r):
            return f"{expr_text(l, IMPLIES)} <-> {expr_text(r, IMPLIES)}"
        case A.Expansion(kind, names, is_tuple, source, body):
            bound = ", ".join(x.id for x in names)  # not b: b is a node in the cases above
            if is_tuple:
                bound = f"({bound})"
            return f"{kind} {bound} in {list_text(source)}: {expr_text(body)}"
    raise TypeError(f"cannot print {n!r}")


def interval_text(iv: A.Interval) -> str:
    return f"[{expr_text(iv.lo)}, {expr_text(iv.hi)}]"


def list_text(src) -> str:
    match src:
        case A.ListLit(items):
            return "[" + ", ".join(expr_text(x) for x in items) + "]"
        case A.ListCall(f, args):
            return f"{f}(" + ", ".join(
                list_text(a) if isinstance(a, (A.ListLit, A.ListCall)) else expr_text(a) for a in args
            ) + ")"
    raise TypeError(f"cannot print {src!r}")


def region_text(r) -> str:
    match r:
        case A.Name(i):
            return i
        case A.Box(out, ivs):
            tag = f"{out.id}: " if out else ""
            return f"box({tag}{' x '.join(interval_text(iv) for iv in ivs)})"
        case A.Polytope(out, rows):
            tag = f"{out.id}: " if out else ""
            rs = ", ".join(
                "[" + ", ".join(expr_text(c) for c in row.coefs) + f"] <= {expr_text(row.bound)}" for row in rows
            )
            return f"polytope({tag}{rs})"
        case A.Union_(names):
            return "union(" + ", ".join(x.id for x in names) + ")"
    raise TypeError(f"cannot print region {r!r}")


def _system_item(it) -> str:
    match it:
        case A.StateDecl(items):
            return "state " + ", ".join(f"{s.name.id} in {interval_text(s.interval)}" for s in items)
        case A.InputDecl(items=items, disturbance=disturbance):
            parts = []
            for u in items:
                if u.domain == "real":
                    assert u.interval is not None  # the parser gives a real input its interval
                    parts.append(f"{u.name.id} in {interval_text(u.interval)}")
                elif u.domain == "int":
                    assert u.interval is not None  # the parser gives an integer input its interval
                    parts.append(f"{u.name.id} in int {interval_text(u.interval)}")
                elif u.domain == "law":
                    assert u.law is not None  # the parser gives a law its name
                    parts.append(f"{u.name.id} ~ {u.law.id}({', '.join(expr_text(v) for v in u.values)})")
                else:
                    parts.append(f"{u.name.id} in {{{', '.join(expr_text(v) for v in u.values)}}}")
            return ("disturbance " if disturbance else "input ") + ", ".join(parts)
        case A.ParamDecl(items):
            return "param " + ", ".join(f"{p.name.id} = {expr_text(p.value)}" for p in items)
        case A.Update(name, value, cont):
            return f"{'der' if cont else 'next'} {name.id} = {expr_text(value)}"
        case A.StepDecl(value, method):
            return f"step {expr_text(value)}" + (f" method {method.id}" if method else "")
        case A.InitDecl(items):
            parts = []
            for x in items:
                match x:
                    case A.InitPoint(name, value):
                        parts.append(f"{name.id} = {expr_text(value)}")
                    case A.InitBox(name, iv):
                        parts.append(f"{name.id} in {interval_text(iv)}")
                    case A.InitConstraint(l, op, r):
                        parts.append(f"{expr_text(l, SUM)} {op} {expr_text(r, SUM)}")
            return "init " + ", ".join(parts)
        case A.OutputDecl(name, value):
            return f"output {name.id} = {expr_text(value)}"
    raise TypeError(f"cannot print {it!r}")


def item_text(it) -> str:
    """The text of one top-level item (a system spans several lines)."""
    match it:
        case A.SystemDecl(name, items, simulator):
            body = "".join(f"  {_system_item(x)}\n" for x in items)
            source = f' from "{simulator.reference}"' if simulator is not None else ""
            return f"system {name.id}{source}\n{body}end"
        case A.HorizonDecl(v):
            return f"horizon {expr_text(v)}"
        case A.ToleranceDecl(v):
            return f"tolerance {expr_text(v)}"
        case A.ParamDecl():
            return _system_item(it)
        case A.OptionDecl(name, v):
            return f"option {name.id} = {expr_text(v)}"
        case A.ExpectDecl(v):
            return f"expect {v.id}"
        case A.RegionDecl(name, r):
            return f"region {name.id} = {region_text(r)}"
        case A.DefineDecl(name, params, body):
            return f"define {name.id}({', '.join(p.id for p in params)}) = {expr_text(body)}"
        case A.FormulaDecl(prefix, body):
            qs = "".join(f"{q.kind} {', '.join(n.id for n in q.names)}. " for q in prefix)
            return f"formula {qs}{expr_text(body)}"
        case A.ObjectiveDecl(sense, v):
            return f"{sense} {expr_text(v)}"
    raise TypeError(f"cannot print {it!r}")


def to_text(spec: A.SpecFile) -> str:
    """The whole spec as text, one item per line."""
    return "".join(item_text(it) + "\n" for it in spec.items)
