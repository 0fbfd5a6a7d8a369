"""Sweeps on a real Dask LocalCluster (two worker processes)."""

import csv
import json

import numpy as np
import pytest

from drake_cito.settings import Settings, SolverSettings
from drake_cito.task import Task

pytest.importorskip("distributed", reason="the [cluster] extra (Dask distributed) is needed")


def _read(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_a_two_case_sweep_on_a_local_cluster(tmp_path):
    """Each row is what its own case executed (its goal, its execution block), and a second
    run solves nothing again while a run with other settings solves again."""
    from drake_cito.sweep import grid, sweep

    tasks = grid(Task(contact_model="vscm"), betas=[7.0],
                 goal_offsets=[(0.25, 0.0), (0.20, 0.05)])
    settings = Settings(solver=SolverSettings(max_iterations=2))
    rows = sweep(tasks=tasks, settings=settings, engine="mujoco", method="paper",
                 output=tmp_path, scheduler="local", workers=2, progress=False)
    assert [r["status"] for r in rows] == ["solved", "solved"]
    table = _read(tmp_path / "sweep.csv")
    assert [r["case"] for r in table] == ["vscm_beta7_goal+0.250_+0.000_mujoco_paper",
                                          "vscm_beta7_goal+0.200_+0.050_mujoco_paper"]
    for task, row in zip(tasks, table):
        info = json.loads((tmp_path / row["case"] / "result.json").read_text())
        goal = task.goal_position_W()
        assert info["goal_position_W"] == pytest.approx(goal, abs=1e-12)  # its own goal
        for e in ("drake", "mujoco"):
            final = np.array(info["execution"][e]["final_object_position_W"])
            assert float(row[f"execution_error_m_{e}"]) == pytest.approx(
                np.linalg.norm(final - goal), rel=1e-12)
        # the method's outcome and discovery's solve, as the case's result says
        assert row["result_status"] == info["status"]
        assert row["success"] == str(info["success"])
        assert float(row["discovery_solve_time_s"]) == pytest.approx(
            info["discovery"]["solve_time_s"], rel=1e-9)
    from matplotlib.image import imread

    pixels = imread(tmp_path / "sweep.png")[..., :3]  # one panel: 4 x 3.4 in at 120 dpi,
    height, width = pixels.shape[:2]                  # cropped to what is drawn
    assert 0.8 * 408 < height < 1.1 * 408 and 0.8 * 480 < width < 1.1 * 480
    assert len(np.unique(pixels.reshape(-1, 3), axis=0)) > 1 and pixels.std() > 0.02
    # Run again: nothing is solved twice (the result files are not rewritten).
    stamps = [(tmp_path / r["case"] / "result.json").stat().st_mtime_ns for r in table]
    again = sweep(tasks=tasks, settings=settings, engine="mujoco", method="paper",
                  output=tmp_path, scheduler="local", workers=2, progress=False)
    assert [r["status"] for r in again] == ["done before", "done before"]
    assert [(tmp_path / r["case"] / "result.json").stat().st_mtime_ns for r in table] == stamps
    # Other settings: the case is solved again and its files say so.
    more = Settings(solver=SolverSettings(max_iterations=3))
    third = sweep(tasks=tasks[:1], settings=more, engine="mujoco", method="paper",
                  output=tmp_path, scheduler="local", workers=1, progress=False)
    assert third[0]["status"] == "solved"
    assert "max_iterations: 3" in (tmp_path / table[0]["case"] / "settings.yaml").read_text()


def test_done_before_only_for_the_same_engine_method_task_and_settings(tmp_path):
    import dataclasses

    from drake_cito.result import write_text
    from drake_cito.sweep import case_name, done_before
    from drake_cito.task import TASK_VERSION
    from drake_cito.yaml_io import dump_yaml

    task, settings = Task(), Settings(workers=1)
    write_text(tmp_path / "task.yaml", dump_yaml(task))
    write_text(tmp_path / "settings.yaml", dump_yaml(settings))
    info = {"engine": "mujoco", "method": "paper", "task_version": TASK_VERSION}
    write_text(tmp_path / "result.json", json.dumps(info))
    assert done_before(tmp_path, task, settings, "mujoco", "paper") == info
    assert done_before(tmp_path, task, settings, "drake", "paper") is None
    assert done_before(tmp_path, task, settings, "mujoco", "physical") is None
    assert done_before(tmp_path, dataclasses.replace(task, beta=6.0), settings, "mujoco",
                       "paper") is None
    assert done_before(tmp_path, task, dataclasses.replace(settings, time_step_s=0.005),
                       "mujoco", "paper") is None
    write_text(tmp_path / "result.json", json.dumps({**info, "task_version": 0}))
    assert done_before(tmp_path, task, settings, "mujoco", "paper") is None
    write_text(tmp_path / "result.json", "{not json")
    assert done_before(tmp_path, task, settings, "mujoco", "paper") is None
    names = {case_name(task, engine=e, method=m) for e in ("drake", "mujoco")
             for m in ("paper", "physical")}
    assert len(names) == 4  # two sweeps into one directory do not collide


def test_a_killed_worker_is_a_row_not_the_end(tmp_path, monkeypatch):
    """The beta = 6 case kills its worker process (Dask reports KilledWorker); the other
    case, on the other worker, is still solved and sweep.csv has both rows."""
    import importlib
    import os

    import dask

    import drake_cito.sweep as sweep_module

    def crash_or_solve(task, *args):
        if task.beta == 6.0:
            os._exit(3)
        return importlib.import_module("drake_cito.sweep").solve_case(task, *args)

    monkeypatch.setattr(sweep_module, "solve_case", crash_or_solve)
    tasks = [Task(beta=6.0), Task(beta=7.0)]
    settings = Settings(solver=SolverSettings(max_iterations=1))
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):  # no retries
        rows = sweep_module.sweep(tasks=tasks, settings=settings, engine="mujoco",
                                  method="paper", output=tmp_path, scheduler="local",
                                  workers=2, progress=False)
    assert [r["status"] for r in rows] == ["failed", "solved"], rows
    assert "KilledWorker" in rows[0]["error"]
    table = _read(tmp_path / "sweep.csv")
    assert [r["status"] for r in table] == ["failed", "solved"]
    assert float(table[1]["execution_error_m_mujoco"]) > 0


def test_an_error_inside_a_case_is_its_row(tmp_path):
    from drake_cito.sweep import solve_case

    row = solve_case(Task(contact_model="lcp"), Settings(), "mujoco", "paper", str(tmp_path))
    assert row["status"] == "failed" and "contact_model" in row["error"]
    assert row["case"] == "lcp_beta7_goal+0.250_+0.000_mujoco_paper"


def test_sweep_figure_shows_every_case_and_keeps_labels_apart():
    """reproduce's nine cases share one goal: each must have its own point (a panel per
    contact model and beta), a failed case its cross, and no panel's ticks, labels or
    title may reach into another panel or the shared axis labels."""
    import itertools

    from drake_cito.plots import sweep_figure

    cases = list(itertools.product(("cccm", "scm", "vscm"), (5.0, 6.0, 7.0)))
    rows = [{"contact_model": m, "beta": b, "goal_x_m": 0.25, "goal_y_m": 0.0,
             "execution_error_m_mujoco": None if (m, b) == ("scm", 6.0) else 0.01 * (i + 1)}
            for i, (m, b) in enumerate(cases)]
    fig = sweep_figure(rows, "mujoco")
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    panels = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    assert len(panels) == 9
    titles = {}
    for ax in panels:
        points = np.vstack([c.get_offsets() for c in ax.collections])
        assert points.tolist() == [[0.25, 0.0]]  # this case's point, and only it
        titles[ax.get_title()] = [t.get_text() for t in ax.texts]
    assert titles["SCM, beta = 6"] == []  # failed: a cross, no value
    assert titles["VSCM, beta = 7"] == ["90.0 mm"] and titles["CCCM, beta = 5"] == ["10.0 mm"]
    boxes = [ax.get_tightbbox(renderer) for ax in panels]
    for a, b in itertools.combinations(boxes, 2):
        assert not a.overlaps(b)
    for label in (fig.get_supxlabel(), fig.get_supylabel()):
        assert label
    shared = [t.get_window_extent(renderer) for t in fig.texts]
    assert len(shared) == 2 and not any(t.overlaps(b) for t in shared for b in boxes)


def test_sweep_without_dask_says_how_to_install(monkeypatch, tmp_path):
    import builtins

    from drake_cito.cli import main

    real = builtins.__import__

    def no_dask(name, *args, **kwargs):
        if name.startswith("distributed"):
            raise ImportError(name)
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_dask)
    assert main(["sweep", "--output", str(tmp_path), "--betas", "7"]) == 2


def test_pool_workers_leave_when_their_parent_is_killed(tmp_path):
    """A solve killed from outside (SIGKILL: no chance to shut its pool down) must not leave
    its worker processes behind: they exit once orphaned (checked every second)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    script = tmp_path / "parent.py"
    script.write_text(
        "import sys, time\n"
        "import numpy as np\n"
        "from drake_cito.settings import Settings\n"
        "from drake_cito.stages.pool import RolloutPool\n"
        "from drake_cito.task import Task\n"
        "if __name__ == '__main__':\n"
        "    pool = RolloutPool(Task(beta=7.0), Settings(), 2)\n"
        "    pool.execute('mujoco', np.zeros((2, 20, 7)), steps_per_control=5)\n"
        "    print(' '.join(str(p) for p in pool._pool._processes), flush=True)\n"
        "    time.sleep(120)\n")
    child = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    try:
        pids = [int(p) for p in child.stdout.readline().split()]
        assert len(pids) == 2

        def alive(pid):
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                return False
            # a zombie has exited; only its parent (now init) has not reaped it yet
            with open(f"/proc/{pid}/stat") as f:
                return f.read().split(")")[-1].split()[0] != "Z"

        assert all(alive(p) for p in pids)
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
        deadline = time.time() + 15
        while time.time() < deadline and any(alive(p) for p in pids):
            time.sleep(0.2)
        assert not any(alive(p) for p in pids)
    finally:
        if child.poll() is None:
            child.kill()
