"""Whether the arm touches the cube: one definition per engine, read by every caller.

MuJoCo's is ``MujocoEngine.touching`` (a robot geometry penetrating the cube's box in a
contact list), Drake's ``engines.drake.RobotOnCube`` (a contact pair of a robot body and
the cube's body). Callers: the engine at a state (``robot_touches_cube``), the worlds'
executions (``touching``, first_contact_time_s) and the replays (contact_time_s).
"""

import numpy as np
import pytest

from drake_cito.contact import NoForce
from drake_cito.control.open_loop import OpenLoop
from drake_cito.control.world import make_world
from drake_cito.engines import make_engine
from drake_cito.perturbation import NOMINAL
from drake_cito.replay import drake_replay, mujoco_replay

REPLAYS = {"drake": drake_replay, "mujoco": mujoco_replay}


def _runs(task, settings, name, u):
    """The nominal world's open-loop execution of u, the engine's flag at each of its
    states (the state each step starts from) and the replay from the same start."""
    world = make_world(name, task=task, settings=settings, sample=NOMINAL)
    run = world.execute(OpenLoop(), u)
    engine = make_engine(name, task, settings)
    flags = np.array([engine.robot_touches_cube(engine.from_canonical(x))
                      for x in run["x"][:-1]])
    replay = REPLAYS[name](task, settings, u, None, world.x0, contact=NoForce())
    return run, flags, replay


@pytest.mark.parametrize("name", ["mujoco", "drake"])
def test_the_engine_the_world_and_the_replay_see_the_same_touch(plan_step_case, b7_plan, name):
    """The b7 plan strikes the cube (tests/data/README.md). The engine's flag at each state
    of the world's execution (at the plan's step) is the world's record of that step (the
    contact list of the state it starts from), and the replay, stepping the same physics
    from the same start, first touches when the world does."""
    task, settings = plan_step_case
    run, flags, replay = _runs(task, settings, name, b7_plan)
    assert 0 < np.count_nonzero(run["touching"]) < 20  # a strike of a few steps, 1 ms each
    np.testing.assert_array_equal(flags, run["touching"])
    np.testing.assert_array_equal(replay["x"], run["x"])
    h = settings.time_step_s
    assert run["first_contact_time_s"] == pytest.approx(np.argmax(flags) * h, abs=1e-9)
    assert replay["contact_time_s"] == pytest.approx(run["first_contact_time_s"], abs=1e-9)


@pytest.mark.parametrize("name", ["mujoco", "drake"])
def test_every_caller_reads_the_one_definition(case, b7_plan, name, monkeypatch):
    """With the engine's definition replaced by "never", no caller sees a touch: each reads
    it and none holds a copy of its own."""
    task, settings = case
    if name == "mujoco":
        from drake_cito.engines.mujoco import MujocoEngine

        monkeypatch.setattr(MujocoEngine, "touching", lambda self, d=None: False)
    else:
        from drake_cito.engines.drake import RobotOnCube

        monkeypatch.setattr(RobotOnCube, "pair", lambda self, a, b: False)
    run, flags, replay = _runs(task, settings, name, b7_plan)
    assert not run["touching"].any() and not flags.any()
    assert run["first_contact_time_s"] is None and replay["contact_time_s"] is None
