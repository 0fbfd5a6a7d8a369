"""Result files of a solve, written atomically, and loading them back.

A result directory holds:
    result.json      the outcome and the paper's metrics; plan_id names the plan
    trajectory.npz   states, controls, gamma, phi, k at simulation and control steps
    task.yaml        the resolved task (reloadable with --task)
    settings.yaml    the resolved settings (reloadable with --settings)
    solver.log       the solver's own print file
and what the other commands make of it (``RESULT_DIR_FILES``).
"""

from __future__ import annotations

import hashlib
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


#: Every file the package writes into a result directory, by the command that writes it
#: (glob patterns of names in the directory itself). A solve removes them all before it
#: writes (``clear_result_dir``): what the directory then holds is that solve's, and what
#: the other commands make of it; a file of the user's own, by another name, stays.
RESULT_DIR_FILES = {
    "solve": ("result.json", "trajectory.npz", "task.yaml", "settings.yaml", "solver.log",
              "error.log"),
    "robustness": ("robustness.json", "robustness.md", "robustness.png"),
    "compare-engines": ("comparison.json", "comparison.npz", "comparison.png",
                        "comparison.pdf"),
    "plot": tuple(f"{stem}.{ext}" for stem in ("forces", "cube_pose", "cost",
                                                "fig2_gamma_vs_phi") for ext in ("png", "pdf")),
    "record": ("recording*.html",),
    "report": ("report.html",),
    # atomic_write's temporary files (and the solvers' logs'), left by a killed process
    "unfinished": (".*.tmp",),
}


def result_dir_files(out_dir: Path) -> list[Path]:
    """The files in out_dir that the package writes there (``RESULT_DIR_FILES``), sorted."""
    d = Path(out_dir)
    found = {f for names in RESULT_DIR_FILES.values() for pattern in names
             for f in d.glob(pattern) if f.is_file()}
    return sorted(found)


def clear_result_dir(out_dir: Path) -> None:
    """Removes from out_dir every file the package writes there: an earlier run's result
    and whatever was made of it (figures, recordings, robustness, comparison, report)."""
    for f in result_dir_files(out_dir):
        f.unlink(missing_ok=True)


def plan_id(u, task: Task) -> str:
    """The identity of a plan (16 hex digits): a SHA-256 of its controls u (N, 7) N m as
    little-endian float64 and of the task (its YAML) they were made for. result.json
    records it, and robustness.json the one of the plan it tested. The settings do not
    enter: the same controls of the same task, solved with another solver, are the same
    plan."""
    h = hashlib.sha256(np.ascontiguousarray(u, dtype="<f8").tobytes())
    h.update(dump_yaml(task).encode())
    return h.hexdigest()[:16]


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
    """Writes the files of one result (arrays holding its plan "u" (N, 7) N m); result.json
    last, so it marks a complete result."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "task.yaml", dump_yaml(task))
    write_text(out / "settings.yaml", dump_yaml(settings))
    atomic_write(out / "trajectory.npz", lambda f: np.savez_compressed(f, **arrays))
    info = {"task_version": TASK_VERSION, "drake_cito_version": __version__,
            "engine": engine, "plan_id": plan_id(arrays["u"], task), **summary}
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
