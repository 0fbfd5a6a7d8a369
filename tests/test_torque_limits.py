"""The arm's torque limits: one definition (the URDF's effort), clipped alike by both
engines' steps, derivatives, Simulator and MuJoCo worlds, and counted in executions."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from drake_cito import resources
from drake_cito.task import TORQUE_LIMITS_NM, Task

#: Twice the limit on joints 0, 1, 3, 4 and 6 (signs mixed), a small torque on 2 and 5: in
#: the settled start state u + C_hat exceeds the limit on the first five (|C_hat| is at
#: most 32 N m there) and not on the other two.
OVER = np.array([2.0, -2.0, 0.01, 2.0, -2.0, 0.01, 2.0]) * TORQUE_LIMITS_NM
CLIPPED = np.array([True, True, False, True, True, False, True])


def _urdf_efforts() -> np.ndarray:
    """The effort of right_j0 ... right_j6, read from the arm's URDF file here."""
    root = ET.parse(resources.resolve(resources.SAWYER_URL)).getroot()
    joints = {j.get("name"): j for j in root.iter("joint")}
    return np.array([float(joints[f"right_j{i}"].find("limit").get("effort"))
                     for i in range(7)])


def test_the_limits_are_the_urdfs_efforts_in_every_scene(engines, settings):
    """TORQUE_LIMITS_NM, the Drake engine's actuators, the Simulator scene's (gravity on
    the arm) and MuJoCo's joint force ranges all hold the URDF's efforts, 80/80/40/40/9/9/9
    N m; Drake's actuators used to have none (infinite)."""
    from pydrake.systems.framework import DiagramBuilder

    from drake_cito.engines.drake_scene import add_scene, effort_limits
    from drake_cito.engines.mujoco_scene import torque_limits

    effort = _urdf_efforts()
    np.testing.assert_array_equal(effort, [80, 80, 40, 40, 9, 9, 9])
    np.testing.assert_array_equal(TORQUE_LIMITS_NM, effort)
    drake, mj = engines["drake"], engines["mujoco"]
    np.testing.assert_array_equal(drake.torque_limits, effort)
    scene = add_scene(DiagramBuilder(), Task(beta=7.0), settings)
    np.testing.assert_array_equal(effort_limits(scene.plant, scene.robot), effort)
    np.testing.assert_array_equal(torque_limits(mj.model), effort)
    assert mj.model.jnt_actfrclimited[:7].all()
    np.testing.assert_array_equal(mj.model.jnt_actfrcrange[:7, 0], -effort)


def test_both_scenes_take_their_limits_from_the_one_definition(monkeypatch, settings):
    """Halve the definition and both scenes follow: MuJoCo's ranges are set from it, not
    left to its own URDF import (which gave the file's values whatever the definition)."""
    from pydrake.systems.framework import DiagramBuilder

    from drake_cito.engines import drake_scene, mujoco_scene

    half = TORQUE_LIMITS_NM / 2
    monkeypatch.setattr(drake_scene, "TORQUE_LIMITS_NM", half)
    monkeypatch.setattr(mujoco_scene, "TORQUE_LIMITS_NM", half)
    scene = drake_scene.add_scene(DiagramBuilder(), Task(beta=7.0), settings)
    np.testing.assert_array_equal(drake_scene.effort_limits(scene.plant, scene.robot), half)
    model = mujoco_scene.build_model(Task(beta=7.0), settings)
    np.testing.assert_array_equal(mujoco_scene.torque_limits(model), half)


def _start(engines) -> np.ndarray:
    """Drake's settled start, canonical (27,): the arm at q0, at rest, in free space."""
    d = engines["drake"]
    return d.to_canonical(d.initial_state())


def _arm_velocity_after_one_step(engine, xc, u, gamma):
    engine.reset()
    r = engine.step(engine.from_canonical(xc), u, lambda _phi: gamma)
    return engine.to_canonical(r.x_next)[14:21]


@pytest.mark.parametrize("gamma", [0.0, 5.0])
def test_one_step_beyond_the_limits_is_the_same_in_both_engines(engines, gamma):
    """From the same state, one 10 ms step of twice the limits: each engine clips (three
    times them, on the same joints, give the same arm velocities), and the two agree on
    them to 1e-12 rad/s (measured: 6e-16; Drake, unclipped, used to differ by up to 0.9
    rad/s on the wrist). gamma = 5 N: the virtual force's reaction -J_E^T lambda_c is in
    the clipped torque of both."""
    xc = _start(engines)
    v = {n: _arm_velocity_after_one_step(e, xc, OVER, gamma) for n, e in engines.items()}
    for name, e in engines.items():
        more = np.where(CLIPPED, 1.5 * OVER, OVER)
        np.testing.assert_allclose(_arm_velocity_after_one_step(e, xc, more, gamma),
                                   v[name], rtol=0, atol=1e-12, err_msg=name)
    np.testing.assert_allclose(v["drake"], v["mujoco"], rtol=0, atol=1e-12)
    # What MuJoCo applied: the limits, with the torque's sign, where it clipped.
    qfrc = engines["mujoco"].data.qfrc_actuator[:7]
    np.testing.assert_array_equal(qfrc[CLIPPED], (np.sign(OVER) * TORQUE_LIMITS_NM)[CLIPPED])
    assert np.all(np.abs(qfrc[~CLIPPED]) < TORQUE_LIMITS_NM[~CLIPPED])


def test_a_clipped_joints_torque_has_no_derivative_in_either_engine(engines):
    """Drake's AutoDiffXd step at twice the limits: dx_next/du is exactly zero in the
    clipped joints' columns, as MuJoCo's finite differences see it, and not in the others'
    (the two engines' columns agree to 1e-8; measured 5e-9). dx_next/dx in the arm's 14
    coordinates is the central difference of the plain step (relative 1e-7; measured
    3e-10): the gravity a clipped joint still feels keeps its derivative, the clipped
    torque's C_hat has none."""
    xc = _start(engines)
    drake, mj = engines["drake"], engines["mujoco"]
    x = drake.from_canonical(xc)
    r = drake.step(x, OVER, lambda _phi: 0.0, derivatives=True)
    mj.reset()
    rm = mj.step(mj.from_canonical(xc), OVER, lambda _phi: 0.0, derivatives=True)
    assert np.all(r.B[:, CLIPPED] == 0.0) and np.all(rm.B[:, CLIPPED] == 0.0)
    assert np.all(np.abs(r.B[:, ~CLIPPED]).max(axis=0) > 1e-3)
    # The arm's rows of B: Drake's v_robot (14:21), MuJoCo's qvel (14:21 of 2 nv) too.
    np.testing.assert_allclose(r.B[14:21], rm.B[13:20], rtol=0, atol=1e-8)
    h = 1e-6
    for i in list(range(7)) + list(range(14, 21)):
        dx = np.zeros(drake.nx)
        dx[i] = h
        fd = (drake.step(x + dx, OVER, lambda _phi: 0.0).x_next
              - drake.step(x - dx, OVER, lambda _phi: 0.0).x_next) / (2 * h)
        scale = max(np.abs(fd).max(), 1.0)
        assert np.abs(r.A[:, i] - fd).max() <= 1e-7 * scale, i


def _saturating_plan(task, settings) -> tuple[np.ndarray, int]:
    """The base joint driven at twice its limit for one control step, then braked at twice
    it for the next; nothing else beyond a limit. Returns u (N, 7) N m and the number of
    simulation steps it clips: the two control steps' (|C_hat| of the base joint stays far
    below its 80 N m)."""
    u = np.zeros((task.num_control_steps, 7))
    u[0, 0], u[1, 0] = 2 * TORQUE_LIMITS_NM[0], -2 * TORQUE_LIMITS_NM[0]
    return u, 2 * settings.steps_per_control(task.control_period_s)


def test_an_execution_counts_its_clipped_steps(settings):
    """execute(): the saturating plan is clipped in exactly its two control steps in both
    engines; a plan within the limits (4 N m on the shoulder and elbow) in none."""
    from drake_cito.execute import execute

    task = Task(beta=7.0)
    u, expected = _saturating_plan(task, settings)
    ex = execute(task=task, settings=settings, u=u)
    assert {n: e["clipped_steps"] for n, e in ex.items()} == {"drake": expected,
                                                              "mujoco": expected}
    assert all(e["finite"] for e in ex.values())
    calm = np.zeros_like(u)
    calm[:10, 1], calm[:10, 3] = 4.0, -4.0
    ex = execute(task=task, settings=settings, u=calm)
    assert {n: e["clipped_steps"] for n, e in ex.items()} == {"drake": 0, "mujoco": 0}


@pytest.mark.parametrize("name", ["drake", "mujoco"])
def test_a_world_execution_counts_its_clipped_steps(name, settings):
    """The perturbed worlds (here the nominal one), open loop: the saturating plan's count
    is its two control steps', in the run and in its summary; zero torque clips nothing."""
    from drake_cito.control.open_loop import OpenLoop
    from drake_cito.control.world import make_world, summarize
    from drake_cito.perturbation import NOMINAL

    task = Task(beta=7.0)
    u, expected = _saturating_plan(task, settings)
    world = make_world(name, task=task, settings=settings, sample=NOMINAL)
    run = world.execute(OpenLoop(), u)
    assert run["clipped_steps"] == expected
    assert summarize(run, task=task)["clipped_steps"] == expected
    assert world.execute(OpenLoop(), np.zeros_like(u))["clipped_steps"] == 0
