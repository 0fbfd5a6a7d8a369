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
