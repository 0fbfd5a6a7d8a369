"""Result files of a solve, written atomically, and loading them back.

A result directory holds:
    result.json      the outcome and the paper's metrics
    trajectory.npz   states, controls, gamma, phi, k at simulation and control steps
    task.yaml        the resolved task (reloadable with --task)
    settings.yaml    the resolved settings (reloadable with --settings)
    solver.log       the solver's own print file
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from drake_cito import __version__
from drake_cito.settings import Settings, load_settings
from drake_cito.task import TASK_VERSION, Task, dump_yaml, load_task

RESULT_KEYS = ("contact_model", "beta", "engine", "solver", "solver_status", "success",
               "iterations", "solve_time_s", "phi0", "position_error_m",
               "orientation_error_rad", "physical_inaccuracy_Ns", "cost")


def atomic_write(path: Path, write) -> None:
    """Writes through a temporary file in the same folder, then renames it into place."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text(path: Path, text: str) -> None:
    atomic_write(path, lambda f: f.write(text.encode()))


def check_output_file(path, *, name: str) -> None:
    """A file a command will write: a ValueError naming `name` (its flag) if the path is
    a directory or its folder does not exist, before any work is done."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{name}: {path} is a directory, not a file")
    if not path.resolve().parent.is_dir():
        raise ValueError(f"{name}: no directory {path.parent}")


def write_result(out_dir: Path, *, task: Task, settings: Settings, engine: str,
                 summary: dict, arrays: dict) -> None:
    """Writes the files of one result; result.json last, so it marks a complete result."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "task.yaml", dump_yaml(task))
    write_text(out / "settings.yaml", dump_yaml(settings))
    atomic_write(out / "trajectory.npz", lambda f: np.savez_compressed(f, **arrays))
    info = {"task_version": TASK_VERSION, "drake_cito_version": __version__,
            "engine": engine, **summary}
    missing = [k for k in RESULT_KEYS if k not in info]
    if missing:
        raise RuntimeError(f"result summary lacks {missing}")
    write_text(out / "result.json", json.dumps(info, indent=2) + "\n")


def load_result(result_dir: Path) -> tuple[dict, dict, Task, Settings]:
    """(result.json, trajectory arrays, task, settings) of a result directory.

    Raises ValueError with one line when the directory has no complete result,
    a file is corrupt, or the result comes from another task version.
    """
    d = Path(result_dir)
    f = d / "result.json"
    if not f.is_file():
        raise ValueError(f"{d} holds no result (no result.json)")
    try:
        info = json.loads(f.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{f} is not valid JSON: {e}") from None
    if info.get("task_version") != TASK_VERSION:
        raise ValueError(f"{d} was made with task version {info.get('task_version')}; "
                         f"this drake_cito reads version {TASK_VERSION}")
    try:
        with np.load(d / "trajectory.npz") as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
        raise ValueError(f"{d / 'trajectory.npz'} is missing or corrupt: {e}") from None
    task = load_task(d / "task.yaml")
    settings = load_settings(d / "settings.yaml")
    u = arrays.get("u")
    if u is None or np.shape(u) != (task.num_control_steps, 7):
        raise ValueError(f"{d / 'trajectory.npz'} holds no plan of {task.num_control_steps} "
                         f"control steps x 7 joints ('u': "
                         f"{'missing' if u is None else np.shape(u)})")
    return info, arrays, task, settings


def plan_contact_model(task, info):
    """The contact model a result's plan is played with: the task's, or ``NoForce`` for a
    plan made to run without the virtual force (the physical method's)."""
    from drake_cito.contact import NoForce, make_contact_model

    return make_contact_model(task) if info.get("virtual_force", True) else NoForce()


def decision_parameter(task, arrays, info=None):
    """The per-step contact parameter of a result: k (VSCM), gamma (CCCM) or None
    (also for a plan without the virtual force)."""
    if info is not None and not info.get("virtual_force", True):
        return None
    if task.contact_model == "vscm":
        return arrays["k"]
    if task.contact_model == "cccm":
        return arrays["gamma_decision"]
    return None


#: The name used before it became public (tests import it).
_atomic_write = atomic_write
