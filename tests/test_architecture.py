"""The house rules of docs/architecture.md, checked from the code's own imports and calls.

* Layering: a lower room never imports a higher one (lazy imports inside functions and
  imports for type checking count too).
* Inside solve/, the backends import nothing of solve but the MILP form and the limits, and the
  planning strategies (solve/strategies/) never import the portfolio or what calls it.
* Only cli/ and present/ write to the terminal; only present/report.py imports rich, only
  present/plot.py matplotlib, only solve/backends/ scipy.optimize, only solve/backends/highs.py
  highspy, only solve/backends/scip.py pyscipopt, only cli/distributed.py Dask; nothing calls
  eval or exec.
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PKG = ROOT / "hypercheck"

# Lowest first.  errors.py, traceio.py, csvblocks.py, tolerances.py and options.py are the foundation every room
# may use; api.py is the facade over present/ and solve/; the package's own __init__/__main__
# stand above everything.
LAYERS = ["foundation", "core", "lang", "semantics", "solve", "present", "api", "cli", "package"]
RANK = {name: i for i, name in enumerate(LAYERS)}
FOUNDATION = {"hypercheck.errors", "hypercheck.traceio", "hypercheck.csvblocks", "hypercheck.tolerances",
              "hypercheck.options"}


def layer_of(module: str) -> str | None:
    """The room of a dotted module name inside the package (None outside it)."""
    parts = module.split(".")
    if parts[0] != "hypercheck":
        return None
    if module in ("hypercheck", "hypercheck.__main__"):
        return "package"
    if module in FOUNDATION or module == "hypercheck.__version__":  # a constant of the package face
        return "foundation"
    if module == "hypercheck.api":
        return "api"
    if parts[1] in RANK:
        return parts[1]
    raise AssertionError(f"{module} is in no room of docs/architecture.md")


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imports(source: str | ast.Module, module: str, is_package: bool) -> list[tuple[int, str]]:
    """``(line, imported module)`` for every import in ``source`` (text or its tree), relative ones resolved."""
    package = module.split(".") if is_package else module.split(".")[:-1]
    out = []
    for node in ast.walk(ast.parse(source) if isinstance(source, str) else source):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if node.module:
                out.append((node.lineno, target))
            # 'from . import x' imports the submodule x when there is one, else a name of the package.
            out += [(node.lineno, f"{target}.{a.name}") for a in node.names
                    if node.module is None or _is_module(f"{target}.{a.name}")]
    return out


def _is_module(dotted: str) -> bool:
    rel = Path(*dotted.split("."))
    return (ROOT / rel).with_suffix(".py").is_file() or (ROOT / rel / "__init__.py").is_file()


def layering_violations(source: str | ast.Module, module: str, is_package: bool = False) -> list[str]:
    here = layer_of(module)
    bad = []
    for line, target in imports(source, module, is_package):
        there = layer_of(target)
        if there is None or target == module:
            continue
        if RANK[there] > RANK[here]:
            bad.append(f"{module}:{line}: {here}/ imports {target} ({there}/ stands above it)")
        if module.startswith("hypercheck.solve.backends") and target.startswith("hypercheck.solve") \
                and not target.startswith(("hypercheck.solve.backends", "hypercheck.solve.milp",
                                           "hypercheck.solve.limits", "hypercheck.solve.progress")) \
                and target != "hypercheck.solve":
            bad.append(f"{module}:{line}: a backend imports {target} (backends see only milp, limits and progress)")
        if module.startswith("hypercheck.solve.strategies") and target.startswith(_ABOVE_STRATEGIES):
            bad.append(f"{module}:{line}: a strategy imports {target} (the portfolio chooses strategies; they never"
                       " choose, nor reach CEGIS or the engine)")
    return bad


# What stands above the strategies inside solve/: the portfolio and everything that calls it.
_ABOVE_STRATEGIES = ("hypercheck.solve.portfolio", "hypercheck.solve.cegis", "hypercheck.solve.engine",
                     "hypercheck.solve.falsify", "hypercheck.solve.outcome")


@functools.cache
def _package_files() -> tuple[Path, ...]:
    return tuple(sorted(PKG.rglob("*.py")))


def package_files():
    return list(_package_files())


def test_every_module_is_in_a_room():
    for f in package_files():
        layer_of(module_name(f))


def test_lower_rooms_never_import_higher_ones():
    bad = []
    for f in package_files():
        bad += layering_violations(_parsed(f), module_name(f), f.name == "__init__.py")
    assert not bad, "\n".join(bad)


def test_the_layering_check_catches_an_upward_import():
    # The check itself must be able to fail: a core module importing the planner, lazily.
    src = "def f():\n    from ..solve import plan\n"
    assert layering_violations(src, "hypercheck.core.walk")
    assert layering_violations("from ..plan import Planner\n", "hypercheck.solve.backends.base")
    assert not layering_violations("from ..milp import MILP\n", "hypercheck.solve.backends.base")
    assert not layering_violations("from ..core import Spec\n", "hypercheck.solve.plan")
    assert layering_violations("from ..portfolio import decide\n", "hypercheck.solve.strategies.leader")
    assert not layering_violations("from . import linearisation\n", "hypercheck.solve.strategies.leader")


# Each package file is parsed once, when this module is collected (the checks only read the trees):
# parsing the whole package costs most of a CPU second, which no single check should be charged.
_TREES = {f: ast.parse(f.read_text()) for f in package_files()}


def _parsed(f: Path) -> ast.Module:
    return _TREES[f] if f in _TREES else ast.parse(f.read_text())


@functools.cache
def _calls_and_imports(f: Path):
    tree = _parsed(f)
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and not node.level:
            names.add(node.module or "")
            names |= {f"{node.module}.{a.name}" for a in node.names}
    return tree, names


@pytest.mark.parametrize("library, allowed", [
    ("rich", ("present/report.py",)),
    ("matplotlib", ("present/plot.py",)),
    ("scipy.optimize", ("solve/backends/",)),
    ("highspy", ("solve/backends/highs.py",)),
    ("pyscipopt", ("solve/backends/scip.py",)),
    ("dask", ("cli/distributed.py",)),
    ("distributed", ("cli/distributed.py",)),
])
def test_libraries_are_imported_in_their_room_only(library, allowed):
    offenders = []
    for f in package_files():
        rel = f.relative_to(PKG).as_posix()
        _, names = _calls_and_imports(f)
        if any(n == library or n.startswith(library + ".") for n in names) and not rel.startswith(allowed):
            offenders.append(rel)
    assert not offenders, f"{library} imported outside {allowed}: {offenders}"


def test_only_cli_and_present_write_to_the_terminal():
    offenders = []
    for f in package_files():
        rel = f.relative_to(PKG).as_posix()
        if rel.startswith(("cli/", "present/")):
            continue
        tree, _ = _calls_and_imports(f)
        for node in ast.walk(tree):
            if not isinstance(node, ast.Call):
                continue
            fn = node.func
            if isinstance(fn, ast.Name) and fn.id in ("print", "eval", "exec", "input"):
                offenders.append(f"{rel}:{node.lineno}: {fn.id}()")
            # sys.stdout.write / sys.stderr.write (flushing is allowed: the backend silences HiGHS)
            if isinstance(fn, ast.Attribute) and fn.attr in ("write", "writelines") and \
                    isinstance(fn.value, ast.Attribute) and fn.value.attr in ("stdout", "stderr"):
                offenders.append(f"{rel}:{node.lineno}: {fn.value.attr}.{fn.attr}()")
    assert not offenders, "\n".join(offenders)


def test_nothing_in_the_package_calls_eval_or_exec():
    for f in package_files():
        tree, _ = _calls_and_imports(f)
        calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)]
        assert not [c for c in calls if c.func.id in ("eval", "exec")], f


def test_only_the_black_box_module_imports_code_by_a_name_from_a_spec():
    # import_module / __import__ take a name at run time. The backend registry's names are its own
    # (solve/backends/__init__.py); a name from a spec is imported in semantics/blackbox.py alone,
    # and only when the user allows it (--allow-python).
    allowed = {"semantics/blackbox.py", "solve/backends/__init__.py"}
    offenders = []
    for f in package_files():
        rel = f.relative_to(PKG).as_posix()
        tree, _ = _calls_and_imports(f)
        for node in ast.walk(tree):
            if isinstance(node, ast.Call):
                fn = node.func
                name = fn.attr if isinstance(fn, ast.Attribute) else fn.id if isinstance(fn, ast.Name) else None
                if name in ("import_module", "__import__") and rel not in allowed:
                    offenders.append(f"{rel}:{node.lineno}")
    assert not offenders, offenders
    assert "import_module" in (PKG / "semantics/blackbox.py").read_text()


def test_presentation_reads_outcomes_and_decides_nothing():
    # present/ renders what the outcome holds: of solve/ it reads the outcomes, the verdict
    # vocabulary and progress events; of semantics/ only the monitor's choice roles. Recomputing
    # a violation step or a margin floor there would be presentation deciding.
    allowed = {"hypercheck.solve.outcome", "hypercheck.solve.verdict", "hypercheck.solve.progress",
               "hypercheck.semantics.monitor"}
    offenders = []
    for f in package_files():
        if not f.relative_to(PKG).as_posix().startswith("present/"):
            continue
        for line, target in imports(f.read_text(), module_name(f), f.name == "__init__.py"):
            if target.startswith(("hypercheck.solve", "hypercheck.semantics")) and target not in allowed:
                offenders.append(f"{f.name}:{line}: {target}")
    assert not offenders, offenders
    src = "from ..solve.plan import margin_floor\n"
    assert [t for _, t in imports(src, "hypercheck.present.report", False)] == ["hypercheck.solve.plan"]
