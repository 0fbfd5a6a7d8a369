"""A non-editable install works from outside the source tree (make test-install; .ci/run).

Builds the wheel, installs it with its dependencies into a fresh venv, imports every module
of the source tree from there and runs a two-iteration solve in an empty directory. A package
left out of the wheel (drake_cito.stages was, when pyproject listed the packages by hand), or
model files missing from it, fail here. About three minutes, most of it pip.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.install

ROOT = Path(__file__).resolve().parents[1]


def _modules() -> list[str]:
    """Every module of the source tree, by its dotted name."""
    pkg = ROOT / "drake_cito"
    names = []
    for f in sorted(pkg.rglob("*.py")):
        parts = f.relative_to(ROOT).with_suffix("").parts
        names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


def _run(cmd, cwd, env, timeout=900):
    p = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert p.returncode == 0, f"{cmd[:3]} exited {p.returncode}:\n{p.stdout[-2000:]}\n" \
                              f"{p.stderr[-2000:]}"
    return p.stdout


def test_the_wheel_installs_and_solves_outside_the_tree(tmp_path):
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    wheels = tmp_path / "wheels"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(wheels),
          str(ROOT)], cwd=tmp_path, env=env)
    (wheel,) = wheels.glob("drake_cito-*.whl")
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", str(venv)], cwd=tmp_path, env=env)
    py, cli = venv / "bin" / "python", venv / "bin" / "drake-cito"
    _run([str(py), "-m", "pip", "install", "--quiet", str(wheel)], cwd=tmp_path, env=env)

    work = tmp_path / "elsewhere"
    work.mkdir()
    modules = _modules()
    assert "drake_cito.stages.physical" in modules and "drake_cito.engines.mujoco" in modules
    out = _run([str(py), "-c", "import importlib, json, sys\n"
                f"mods = {modules!r}\n"
                "files = [importlib.import_module(m).__file__ for m in mods]\n"
                "from drake_cito.resources import models_dir\n"
                "print(json.dumps({'files': files, 'models': str(models_dir())}))"],
               cwd=work, env=env)
    found = json.loads(out)
    site = str(venv)
    assert all(f.startswith(site) for f in found["files"]), "imported from the source tree"
    assert found["models"].startswith(site)

    _run([str(cli), "solve", "--contact-model", "vscm", "--beta", "7", "--engine", "mujoco",
          "--method", "paper", "--max-iterations", "2", "--output", "case"], cwd=work, env=env)
    info = json.loads((work / "case" / "result.json").read_text())
    assert info["solver_status"] == "iteration_limit" and info["solver_code"] == 32
    for engine in ("drake", "mujoco"):
        err = info["execution"][engine]["execution_error_m"]
        assert 0.0 < err < 1.0  # a real execution of a two-iteration plan, not a NaN
    # solve's small robustness set ran from the installed package too (8 worlds per engine).
    rob = json.loads((work / "case" / "robustness.json").read_text())
    assert rob["samples"] == 8 and set(rob["summary"]) == {"drake", "mujoco"}
    assert sorted(p.name for p in (work / "case").iterdir()) == [
        "result.json", "robustness.json", "settings.yaml", "solver.log", "task.yaml",
        "trajectory.npz"]
