"""The wheel carries the grammar: build it, install it into a fresh venv, parse a spec from there."""

from __future__ import annotations

import os
import subprocess
import sys
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_wheel_installs_and_parses_outside_the_checkout(tmp_path):
    dist = tmp_path / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(dist), str(ROOT)],
                   check=True, capture_output=True, text=True)
    (wheel,) = dist.glob("hypercheck-*.whl")
    env_dir = tmp_path / "venv"
    # System site-packages provide numpy/scipy/lark/rich without a download; the
    # venv's own site-packages come first, so the wheel's hypercheck is the one imported.
    venv.EnvBuilder(system_site_packages=True, with_pip=True).create(env_dir)
    bindir = env_dir / ("Scripts" if os.name == "nt" else "bin")
    py = bindir / "python"
    subprocess.run([str(py), "-m", "pip", "install", "--no-deps", "-q", str(wheel)], check=True,
                   capture_output=True, text=True)
    spec = tmp_path / "walker.hstl"
    spec.write_text((ROOT / "specs/examples/grid_walker.hstl").read_text())
    work = tmp_path / "elsewhere"
    work.mkdir()
    probe = (
        "import hypercheck, hypercheck.lang.parse as p, hypercheck.api as api;"
        "print(hypercheck.__file__); print(p.grammar_path());"
        f"print(api.load({str(spec)!r}).system.name)"
    )
    out = subprocess.run([str(py), "-c", probe], cwd=work, check=True, capture_output=True, text=True,
                         env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"})
    module_file, grammar, system_name = out.stdout.split()
    assert Path(module_file).resolve().is_relative_to(env_dir.resolve())
    assert Path(grammar).resolve().is_relative_to(env_dir.resolve())
    assert system_name == "walker"
    cli = subprocess.run([str(bindir / "hypercheck"), "check", str(spec), "--json"], cwd=work,
                         capture_output=True, text=True)
    assert cli.returncode == 0, cli.stderr
    assert '"status": "ok"' in cli.stdout
