"""Sweeps on a real Dask LocalCluster (two worker processes)."""

import csv

import pytest

from drake_cito.settings import Settings, SolverSettings
from drake_cito.task import Task

pytest.importorskip("distributed", reason="the [cluster] extra (Dask distributed) is needed")


def _read(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_a_two_case_sweep_on_a_local_cluster(tmp_path):
    from drake_cito.sweep import grid, sweep

    tasks = grid(Task(contact_model="vscm"), betas=[7.0],
                 goal_offsets=[(0.25, 0.0), (0.20, 0.05)])
    settings = Settings(solver=SolverSettings(max_iterations=2))
    rows = sweep(tasks=tasks, settings=settings, engine="mujoco", method="paper",
                 output=tmp_path, scheduler="local", workers=2, progress=False)
    assert [r["status"] for r in rows] == ["solved", "solved"]
    table = _read(tmp_path / "sweep.csv")
    assert len(table) == 2
    for row in table:
        assert float(row["execution_error_m_mujoco"]) >= 0.0
        assert float(row["execution_error_m_drake"]) >= 0.0
        assert (tmp_path / row["case"] / "result.json").is_file()
    assert table[1]["goal_y_m"] == "0.05"
    assert (tmp_path / "sweep.png").stat().st_size > 0
    # Run again: nothing is solved twice.
    again = sweep(tasks=tasks, settings=settings, engine="mujoco", method="paper",
                  output=tmp_path, scheduler="local", workers=2, progress=False)
    assert [r["status"] for r in again] == ["done before", "done before"]
    assert [r["execution_error_m_mujoco"] for r in again] == \
        [r["execution_error_m_mujoco"] for r in rows]


def test_a_failing_case_is_a_row_not_the_end(tmp_path):
    from drake_cito.sweep import sweep

    rows = sweep(tasks=[Task()], settings=Settings(), engine="bullet", method="paper",
                 output=tmp_path, scheduler="local", workers=1, progress=False)
    assert rows[0]["status"] == "failed" and "engine" in rows[0]["error"]
    assert _read(tmp_path / "sweep.csv")[0]["status"] == "failed"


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
