"""Plans stored from an earlier commit, solved again: the same numbers to the bit.

The task's goal yaw and the object's symmetry came after these plans were stored; with the
default task (no goal yaw) nothing the optimizers see may change (Task.orientation_residual_rpy
is the roll-pitch-yaw itself then)."""

import json
from pathlib import Path

import numpy as np

from drake_cito.run import run
from drake_cito.settings import Settings
from drake_cito.task import Task

DATA = Path(__file__).parent / "data"


def test_the_papers_program_by_ddp_gives_the_stored_plan(tmp_path):
    stored = json.loads((DATA / "vscm_b7_mujoco_ddp_paper_d48b574.json").read_text())
    settings = Settings()
    settings.solver.solver = "ddp"
    run(task=Task(beta=7.0, contact_model="vscm"), settings=settings, engine="mujoco",
        output=tmp_path, method="paper", progress=False)
    z = np.load(tmp_path / "trajectory.npz")
    assert np.array_equal(z["u"], np.array(stored["u"]))
    assert np.array_equal(z["k"], np.array(stored["k"]))
