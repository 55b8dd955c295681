"""The wheel carries the grammar and its tables: build it, install it into a fresh venv, parse a spec from there."""

from __future__ import annotations

import os
import site
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _running_site_dirs() -> list[str]:
    """The site directories of the interpreter running the tests (a venv, a conda env or a bare system
    Python alike), where numpy/scipy/lark/rich already are, so the new venv needs no download."""
    dirs = list(site.getsitepackages())
    if site.ENABLE_USER_SITE:
        dirs.append(site.getusersitepackages())
    dirs += [sysconfig.get_path("purelib"), sysconfig.get_path("platlib")]
    seen: list[str] = []
    for d in dirs:
        if d and os.path.isdir(d) and d not in seen:
            seen.append(d)
    return seen


def _new_site_packages(py: Path) -> Path:
    out = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                         check=True, capture_output=True, text=True)
    return Path(out.stdout.strip())


@pytest.mark.slow
def test_wheel_installs_and_parses_outside_the_checkout(tmp_path):
    dist = tmp_path / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(dist), str(ROOT)],
                   check=True, capture_output=True, text=True)
    (wheel,) = dist.glob("hypercheck-*.whl")
    env_dir = tmp_path / "venv"
    # system_site_packages=True would inherit the *base* interpreter's packages, not those of the
    # venv or conda env running the tests, so numpy would be missing. Instead the running
    # interpreter's site directories are listed in a .pth: they are appended to sys.path after the
    # new venv's own site-packages (so the wheel's hypercheck is the one imported), and as plain
    # paths, so their own .pth files (the editable install of this checkout) are not processed.
    venv.EnvBuilder(system_site_packages=False, with_pip=True).create(env_dir)
    bindir = env_dir / ("Scripts" if os.name == "nt" else "bin")
    py = bindir / "python"
    (_new_site_packages(py) / "_running_env.pth").write_text(
        "".join(d + "\n" for d in _running_site_dirs()), encoding="utf-8")
    subprocess.run([str(py), "-m", "pip", "install", "--no-deps", "-q", str(wheel)], check=True,
                   capture_output=True, text=True)
    spec = tmp_path / "walker.hstl"
    spec.write_text((ROOT / "specs/examples/grid_walker.hstl").read_text())
    work = tmp_path / "elsewhere"
    work.mkdir()
    probe = (
        "import hypercheck, hypercheck.lang.parse as p, hypercheck.lang.tables as t, hypercheck.api as api;"
        "print(hypercheck.__file__); print(p.grammar_path()); print(t.tables_path());"
        f"print(api.load({str(spec)!r}).system.name); print(p._parser().source_path)"
    )
    out = subprocess.run([str(py), "-c", probe], cwd=work, capture_output=True, text=True,
                         env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"})
    assert out.returncode == 0, out.stderr
    module_file, grammar, tables, system_name, source = out.stdout.split()
    assert Path(module_file).resolve().is_relative_to(env_dir.resolve())
    assert Path(grammar).resolve().is_relative_to(env_dir.resolve())
    assert Path(tables).resolve().is_relative_to(env_dir.resolve()) and Path(tables).is_file()
    assert system_name == "walker"
    assert source == "<deserialized>"  # the shipped tables, not an analysis in the process
    cli = subprocess.run([str(bindir / "hypercheck"), "check", str(spec), "--json"], cwd=work,
                         capture_output=True, text=True)
    assert cli.returncode == 0, cli.stderr
    assert '"command": "check"' in cli.stdout and '"verdict": "ok"' in cli.stdout
