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
    assert [r["case"] for r in table] == ["vscm_beta7.0_goal0.25_0.0_mujoco_paper",
                                          "vscm_beta7.0_goal0.2_0.05_mujoco_paper"]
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

    from drake_cito import __version__
    from drake_cito.result import write_text
    from drake_cito.sweep import case_name, done_before
    from drake_cito.task import TASK_VERSION
    from drake_cito.yaml_io import dump_yaml

    task, settings = Task(), Settings(workers=1)
    write_text(tmp_path / "task.yaml", dump_yaml(task))
    write_text(tmp_path / "settings.yaml", dump_yaml(settings))
    info = {"engine": "mujoco", "method": "paper", "task_version": TASK_VERSION,
            "drake_cito_version": __version__, "status": "not_met"}
    write_text(tmp_path / "result.json", json.dumps(info))
    assert done_before(tmp_path, task, settings, "mujoco", "paper") == info
    # Only a finished case of this drake_cito counts: an interrupted one, one whose stage
    # raised, one of another version (or none recorded) is solved again.
    for changed in ({"status": "interrupted"}, {"status": "stage_failed"},
                    {"status": None}, {"drake_cito_version": "0.0.1"},
                    {"drake_cito_version": None}):
        write_text(tmp_path / "result.json", json.dumps({**info, **changed}))
        assert done_before(tmp_path, task, settings, "mujoco", "paper") is None, changed
    write_text(tmp_path / "result.json", json.dumps({**info, "status": "met"}))
    assert done_before(tmp_path, task, settings, "mujoco", "paper")["status"] == "met"
    write_text(tmp_path / "result.json", json.dumps(info))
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
    assert row["case"] == "lcp_beta7.0_goal0.25_0.0_mujoco_paper"


def test_case_names_tell_apart_cases_that_rounding_merged():
    """Beta was written with :g (six digits) and the offsets to the millimetre, so these
    pairs of cases shared a directory (and the sweep refused them as one case twice)."""
    from drake_cito.sweep import case_name

    def name(**kw):
        return case_name(Task(**kw), engine="mujoco", method="paper")

    pairs = [({"beta": 7.0}, {"beta": 7.0000001}),
             ({"beta": 5.5}, {"beta": 5.5 + 1e-12}),
             ({"goal_offset_m": [0.25, 0.0]}, {"goal_offset_m": [0.2504, 0.0]}),
             ({"goal_offset_m": [0.25, 0.0]}, {"goal_offset_m": [0.25, 0.0004]}),
             ({"goal_offset_m": [0.25, 0.0]}, {"goal_offset_m": [0.25, -0.0004]})]
    for a, b in pairs:
        assert name(**a) != name(**b), (a, b)
    # The numbers are exact and read back; equal values (an int, -0.0) name one case.
    assert name(beta=7.0000001, goal_offset_m=[0.2504, -0.0004]) == \
        "vscm_beta7.0000001_goal0.2504_-0.0004_mujoco_paper"
    assert name(goal_offset_m=[0.25, -0.0]) == name(goal_offset_m=[0.25, 0])
    parts = name(beta=5.5 + 1e-12).split("_")
    assert float(parts[1].removeprefix("beta")) == 5.5 + 1e-12


def test_the_sweep_command_exits_1_when_every_case_failed(tmp_path, monkeypatch, capsys):
    """Every case failed (it exited 0): sweep.csv and sweep.png are written, then one line
    naming the count and the first case's error, and exit 1. (A sweep some of whose cases
    failed is no error: test_a_killed_worker_is_a_row_not_the_end.)"""
    import drake_cito.sweep as sweep_module
    from drake_cito.cli import main

    def no_engine(task, settings, engine, method, output):  # solve_case, on the workers
        from drake_cito.sweep import _row

        return _row(task, engine, method, "failed", None, "RuntimeError: no engine")

    monkeypatch.setattr(sweep_module, "solve_case", no_engine)
    out = tmp_path / "sweep"
    assert main(["sweep", "--goal-offsets", "0.25,0", "0.2,0.05", "--method", "paper",
                 "--workers", "1", "--output", str(out)]) == 1
    ours = [e for e in capsys.readouterr().err.splitlines() if e.startswith("drake-cito:")]
    assert ours == ["drake-cito: every case failed (2 of 2; the first, "
                    "vscm_beta7.0_goal0.25_0.0_mujoco_paper: RuntimeError: no engine) "
                    f"-> {out / 'sweep.csv'}"]
    assert [r["status"] for r in _read(out / "sweep.csv")] == ["failed", "failed"]
    assert (out / "sweep.png").is_file()


def test_a_bug_in_a_case_leaves_its_traceback_in_the_case_directory(tmp_path, monkeypatch):
    """A case whose solve raises a KeyError (a bug) is a failed row naming the error and
    error.log, and the case's error.log holds the traceback (it was lost)."""
    import drake_cito.run
    from drake_cito.sweep import solve_case

    def run_with_a_bug(**kwargs):
        return {}["no such key"] + 1

    monkeypatch.setattr(drake_cito.run, "run", run_with_a_bug)
    row = solve_case(Task(), Settings(), "mujoco", "paper", str(tmp_path / "case"))
    log = tmp_path / "case" / "error.log"
    assert row["status"] == "failed"
    assert row["error"] == f"KeyError: 'no such key' (traceback in {log})"
    text = log.read_text()
    assert "sweep case case" in text and "in run_with_a_bug" in text
    # Bad input is a one-line row, without a traceback.
    from drake_cito.errors import InputError

    def refused(**kwargs):
        raise InputError("object_position_W: the cube must rest on the table top")

    monkeypatch.setattr(drake_cito.run, "run", refused)
    bad = solve_case(Task(), Settings(), "mujoco", "paper", str(tmp_path / "bad"))
    assert bad["error"] == "InputError: object_position_W: the cube must rest on the table top"
    assert not (tmp_path / "bad" / "error.log").exists()


def test_a_non_finite_error_keeps_the_colour_scale_and_is_drawn_apart():
    """A case whose execution blew up (error NaN) came first and made the scale's top NaN
    (and its point took the colour map's invisible NaN colour): the scale spans the
    finite errors, and the case is its own red marker, without a value."""
    from drake_cito.plots import sweep_figure

    errors = [float("nan"), 0.004, 0.03, None]
    rows = [{"contact_model": "vscm", "beta": 7.0, "goal_x_m": x, "goal_y_m": 0.0,
             "execution_error_m_mujoco": e} for x, e in zip((0.1, 0.15, 0.2, 0.25), errors)]
    fig = sweep_figure(rows, "mujoco")
    (ax,) = [a for a in fig.axes if a.get_label() != "<colorbar>"]
    scale = [c for c in ax.collections if c.get_array() is not None]
    assert len(scale) == 1
    assert (scale[0].norm.vmin, scale[0].norm.vmax) == (0.0, 0.03)
    assert scale[0].get_offsets().tolist() == [[0.15, 0.0], [0.2, 0.0]]
    by_label = {c.get_label(): c.get_offsets().tolist() for c in ax.collections
                if c.get_array() is None}
    assert by_label == {"not finite": [[0.1, 0.0]], "failed": [[0.25, 0.0]]}
    assert sorted(t.get_text() for t in ax.texts) == ["30.0 mm", "4.0 mm"]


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
