"""What a `hypercheck` process loads: `--help` and `check` import no solver, and `--help` not even numpy.

Each command runs in a fresh interpreter (the test session has imported everything already) and
reports the modules it ended with; no timings are asserted.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

_PROBE = """
import json, os, sys
from hypercheck.cli.commands import main
try:
    code = main(sys.argv[1:])
except SystemExit as e:
    code = e.code
print("\\nMODULES " + json.dumps({"code": code, "modules": sorted(sys.modules)}))
"""

SOLVERS = ("scipy.optimize", "highspy", "pyscipopt")


def _modules(*args: str) -> tuple[int, set[str]]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", _PROBE, *args], cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=120)
    line = [x for x in out.stdout.splitlines() if x.startswith("MODULES ")][-1]
    doc = json.loads(line.removeprefix("MODULES "))
    return doc["code"], set(doc["modules"])


def _loaded(modules: set[str], name: str) -> bool:
    return any(m == name or m.startswith(name + ".") for m in modules)


@pytest.mark.parametrize("args", [["--help"], ["check", "specs/stlpy/reach_avoid.hstl"],
                                  ["check", "specs/stlpy/reach_avoid.hstl", "--json"]])
def test_help_and_check_import_no_solver(args):
    code, modules = _modules(*args)
    assert code == 0
    for name in SOLVERS:
        assert not _loaded(modules, name), f"hypercheck {' '.join(args)} imported {name}"


def test_help_imports_neither_numpy_nor_the_package():
    code, modules = _modules("--help")
    assert code == 0
    for name in ("numpy", "lark", "rich", "hypercheck.api", "hypercheck.core"):
        assert not _loaded(modules, name), f"hypercheck --help imported {name}"


def test_check_loads_neither_monitor_nor_solve_stages_nor_plots():
    code, modules = _modules("check", "specs/stlpy/reach_avoid.hstl")
    assert code == 0
    assert "hypercheck.lang.parse" in modules  # the probe did run the check
    for name in ("hypercheck.semantics.monitor", "hypercheck.semantics.simulate", "hypercheck.solve.encode",
                 "hypercheck.solve.engine", "hypercheck.present.plot", "hypercheck.cli.regress", "matplotlib"):
        assert not _loaded(modules, name), f"hypercheck check imported {name}"


def test_the_package_facade_is_there_on_first_use():
    out = subprocess.run([sys.executable, "-c", "import sys, hypercheck; a = 'hypercheck.api' in sys.modules;"
                          " from hypercheck import monitor, loads; import hypercheck.api as api;"
                          " print(a, monitor is api.monitor, hypercheck.load is api.load, 'synth' in dir(hypercheck))"],
                         cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True, text=True,
                         timeout=120)
    assert out.stdout.split() == ["False", "True", "True", "True"], out.stderr


def test_the_command_line_lets_openblas_workers_sleep_unless_told_otherwise():
    probe = ("import os, sys; from hypercheck.cli.commands import run; sys.argv = ['hypercheck', '--version'];\n"
             "try: run()\nexcept SystemExit: print('TIMEOUT', os.environ.get('OPENBLAS_THREAD_TIMEOUT'))")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_THREAD_TIMEOUT"}
    for given, want in ((None, "4"), ("20", "20")):
        e = {**env, "PYTHONPATH": str(ROOT), **({"OPENBLAS_THREAD_TIMEOUT": given} if given else {})}
        out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, env=e, capture_output=True, text=True,
                             timeout=120)
        assert f"TIMEOUT {want}" in out.stdout, out.stderr
