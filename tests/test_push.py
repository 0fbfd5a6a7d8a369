"""The sustained-push controller (control/push.py): its path, and pushes in MuJoCo.

The goal here is 0.08 m, within the arm's reach (the paper's 0.25 m is not: README,
"Pushes that keep contact"). The executions use the engine's own step with the
virtual force off, tau = u + C_hat, as a world executor does.
"""

import dataclasses

import numpy as np
import pytest

from drake_cito.control.push import (
    CONTACT_SPEED_M_S,
    GRAVITY_M_S2,
    PushController,
    PushPath,
    contact_share,
    release_speed,
)
from drake_cito.engines import make_engine
from drake_cito.engines.base import quat_to_matrix, rpy_from_matrix
from drake_cito.task import Task

SHORT = Task(beta=7.0, goal_offset_m=[0.08, 0.0])


def _execute(task, settings, *, shift_m=(0.0, 0.0), yaw_rad=0.0, world="mujoco"):
    """The controller in a world engine whose cube starts shifted (the goal kept in the
    world) and turned; returns (final error m, orientation error rad, contact share)."""
    goal = task.goal_position_W()
    start = np.array(task.object_position_W) + [*shift_m, 0.0]
    world_task = dataclasses.replace(task, object_position_W=list(start),
                                     goal_offset_m=list(goal[:2] - start[:2]))
    engine = make_engine(world, world_task, settings)
    xc = engine.to_canonical(engine.initial_state())
    w, v = np.cos(yaw_rad / 2), np.array([0.0, 0.0, np.sin(yaw_rad / 2)])
    q = xc[7:11]
    xc[7:11] = [w * q[0] - v @ q[1:], *(w * q[1:] + q[0] * v + np.cross(v, q[1:]))]
    x = engine.from_canonical(xc)
    controller = PushController()
    controller.reset(task=task, settings=settings, plan_u=np.zeros((task.num_control_steps, 7)))
    steps = int(round(task.horizon_s / settings.time_step_s))
    p, touching = [xc[11:14]], []
    for k in range(steps):
        u = controller.control(t=k * settings.time_step_s, x_observed=engine.to_canonical(x))
        assert np.all(np.abs(u) <= np.array([80, 80, 40, 40, 9, 9, 9]) + 1e-9)
        x = engine.step(x, u, lambda _phi: 0.0).x_next
        p.append(engine.to_canonical(x)[11:14])
        touching.append(engine.robot_touches_cube(x))
    xf = engine.to_canonical(x)
    rpy = rpy_from_matrix(quat_to_matrix(xf[7:11]))
    return (float(np.linalg.norm(xf[11:14] - goal)), float(np.linalg.norm(rpy)),
            contact_share(p_WO=np.array(p), touching=np.array(touching)))


def test_release_speed_is_coulomb_slide():
    # v^2 = 2 mu g D: 0.1 m at mu = 0.5 needs 0.990 m/s; behind the goal, none.
    assert release_speed(s_release=1.0, s_goal_face=1.1, mu=0.5) == pytest.approx(
        np.sqrt(2 * 0.5 * GRAVITY_M_S2 * 0.1), rel=1e-12)
    assert release_speed(s_release=1.1, s_goal_face=1.0, mu=0.5) == 0.0


def test_path_for_a_reachable_goal_meets_the_face_slowly_and_stops_at_the_goal():
    d = np.array([1.0, 0.0, 0.0])
    path = PushPath(s0=0.82, cross0=np.zeros(3), d=d, p_O0=np.array([0.979, 0, 0.097]),
                    goal=np.array([1.059, 0, 0.097]), half_edge_m=0.05, mu=0.5)
    h, s_at_contact, a_carry = 0.01, None, []
    for k in range(100):
        s, v, a = path.advance(k * h, h)
        if s_at_contact is None and path.phase == "carry":  # the first step after t_c
            s_at_contact, v_at_contact, late = s, v, k * h - path.t_c
        if path.phase == "carry":
            a_carry.append(a)
        if path.phase == "retreat":
            break
    assert 0 <= late < h
    assert s_at_contact == pytest.approx(0.929 + CONTACT_SPEED_M_S * late, abs=1e-5)
    assert v_at_contact == pytest.approx(CONTACT_SPEED_M_S, abs=2e-3)
    # It decelerates more gently than friction decelerates the cube (mu g = 4.9 m/s^2),
    # so the cube stays against the plate, and stops with the face at the goal.
    assert max(abs(a) for a in a_carry) < 0.5 * GRAVITY_M_S2 / 4
    assert path.s == pytest.approx(1.009, abs=1e-5)
    assert k * h <= 0.85  # at rest by CARRY_END_S, then backing away


def test_contact_share_counts_the_travel_in_contact():
    p = np.array([[0, 0, 0], [0.01, 0, 0], [0.03, 0, 0], [0.04, 0, 0], [0.04, 0, 0]])
    assert contact_share(p_WO=p, touching=np.array([True, True, False, True])) == \
        pytest.approx(0.03 / 0.04)
    assert contact_share(p_WO=np.zeros((3, 3)), touching=np.array([True, True])) == 0.0
    with pytest.raises(ValueError, match="p_WO"):
        contact_share(p_WO=p, touching=np.array([True]))


def test_bad_input_is_a_value_error(settings):
    controller = PushController()
    with pytest.raises(ValueError, match="reset"):
        controller.control(t=0.0, x_observed=np.zeros(27))
    nowhere = dataclasses.replace(SHORT, goal_offset_m=[0.0, 0.0])
    controller.reset(task=nowhere, settings=settings, plan_u=np.zeros((20, 7)))
    engine = make_engine("mujoco", nowhere, settings)
    with pytest.raises(ValueError, match="goal"):
        controller.control(t=0.0, x_observed=engine.to_canonical(engine.initial_state()))
    with pytest.raises(ValueError, match="x_observed"):
        controller.control(t=0.0, x_observed=np.zeros(26))


def test_push_keeps_contact_and_ends_at_the_goal_in_mujoco(settings):
    # Measured: 7.6 mm, 0.0001 rad, contact share 0.38 (the physical method's strike for
    # the 0.25 m goal: 0.10 in MuJoCo, 0.14 in Drake).
    err, ori, share = _execute(SHORT, settings)
    assert err <= SHORT.success_tolerance_m / 2
    assert ori <= SHORT.orientation_tolerance_rad / 2
    assert share >= 0.3


@pytest.mark.parametrize("shift_m, yaw_rad", [((0.005, 0.0), 0.05), ((0.0, 0.0), -0.05)])
def test_push_absorbs_a_misplaced_cube(settings, shift_m, yaw_rad):
    # The cube 5 mm further or nearer along the push and turned by 0.05 rad, the
    # perturbation's bounds: the plate meets it where it is and turns it back.
    # Measured: 9.7 / 6.4 mm, 0.006 / 0.014 rad, contact share 0.39 / 0.39.
    err, ori, share = _execute(SHORT, settings, shift_m=shift_m, yaw_rad=yaw_rad)
    assert err <= SHORT.success_tolerance_m / 2
    assert ori <= SHORT.orientation_tolerance_rad
    assert share >= 0.2


def test_the_same_controller_pushes_in_a_drake_world(settings):
    # Measured: 6.3 mm, 0.008 rad, contact share 0.28 (MuJoCo: 7.6 mm, 0.0001 rad, 0.38).
    err, ori, share = _execute(SHORT, settings, world="drake")
    assert err <= SHORT.success_tolerance_m / 2
    assert ori <= SHORT.orientation_tolerance_rad / 2
    assert share >= 0.25
