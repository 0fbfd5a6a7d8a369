"""The perturbed worlds' physics steps within a simulation step (control/world.py)."""

import numpy as np
import pytest

from drake_cito.control.open_loop import OpenLoop
from drake_cito.control.world import make_world
from drake_cito.perturbation import NOMINAL

CHECKS = {"mujoco": ("drake_cito.engines.mujoco_scene", "clipped"),
          "drake": ("drake_cito.engines.drake_scene", "torque_clipped")}


@pytest.mark.parametrize("name", ["mujoco", "drake"])
@pytest.mark.parametrize("which", ["first", "last"])
def test_a_step_counts_as_clipped_when_any_of_its_physics_steps_clipped(case, monkeypatch, name,
                                                                        which):
    """The clipping check is asked once per physics step, and a simulation step counts as
    clipped when one of its physics steps clipped: here the check says so at the first,
    or only at the last, physics step of every other simulation step."""
    import importlib

    task, settings = case
    world = make_world(name, task=task, settings=settings, sample=NOMINAL)
    n = world.substeps
    assert n > 1
    module, attr = CHECKS[name]
    calls = []

    def fake(*args):
        j = len(calls)
        calls.append(j)
        step, sub = divmod(j, n)
        return step % 2 == 0 and sub == (0 if which == "first" else n - 1)

    monkeypatch.setattr(importlib.import_module(module), attr, fake)
    run = world.execute(OpenLoop(), np.zeros((task.num_control_steps, 7)))
    assert len(calls) == world.K * n
    assert run["clipped_steps"] == world.K // 2
