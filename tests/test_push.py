"""The sustained-push controller (control/push.py): its path, and pushes in MuJoCo.

The goal here is 0.08 m, within the arm's reach (the paper's 0.25 m is not: README,
"Pushes that keep contact"). The executions use the engine's own step with the
virtual force off, tau = u + C_hat, as a world executor does.
"""

import dataclasses

import numpy as np
import pytest

from drake_cito.control import make_controller
from drake_cito.control.push import (
    GRAVITY_M_S2,
    PushController,
    PushPath,
    release_speed,
)
from drake_cito.control.push_path import EXIT_LATERAL_M, EXIT_S, RELEASE_REACH_M
from drake_cito.control.world import contact_share, make_world, summarize
from drake_cito.engines import make_engine
from drake_cito.perturbation import Sample
from drake_cito.task import Task

SHORT = Task(beta=7.0, goal_offset_m=[0.08, 0.0])


def _execute(task, settings, *, shift_m=(0.0, 0.0), yaw_rad=0.0, world="mujoco"):
    """The push, by name, in a world executor (``control/world.py``) whose cube starts
    shifted (the goal kept in the world) and turned; returns (final error m, orientation
    error rad, contact share)."""
    sample = Sample(cube_shift_W=list(shift_m), cube_yaw_rad=yaw_rad)
    w = make_world(world, task=task, settings=settings, sample=sample)
    controller = make_controller("push", task=task, settings=settings)
    run = w.execute(controller, np.zeros((task.num_control_steps, 7)))
    s = summarize(run, task=task)
    return s["final_error_m"], s["final_orientation_error_rad"], s["contact_share"]


def test_release_speed_is_coulomb_slide():
    # v^2 = 2 mu g D: 0.1 m at mu = 0.5 needs 0.990 m/s; behind the goal, none.
    assert release_speed(s_release=1.0, s_goal_face=1.1, mu=0.5) == pytest.approx(
        np.sqrt(2 * 0.5 * GRAVITY_M_S2 * 0.1), rel=1e-12)
    assert release_speed(s_release=1.1, s_goal_face=1.0, mu=0.5) == 0.0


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
    # Measured: 7.6 mm, 0.0001 rad, contact share 0.51 (touching counted at each step's
    # start state; 0.38 counted at its end, as the README's table was).
    err, ori, share = _execute(SHORT, settings)
    assert err <= SHORT.success_tolerance_m / 2
    assert ori <= SHORT.orientation_tolerance_rad / 2
    assert share >= 0.3


@pytest.mark.parametrize("shift_m, yaw_rad", [((0.005, 0.0), 0.05), ((0.0, 0.0), -0.05)])
def test_push_absorbs_a_misplaced_cube(settings, shift_m, yaw_rad):
    # The cube 5 mm further or nearer along the push and turned by 0.05 rad, the
    # perturbation's bounds: the plate meets it where it is and turns it back.
    # Measured: 9.7 / 6.4 mm, 0.006 / 0.014 rad, contact share 0.53 / 0.52.
    err, ori, share = _execute(SHORT, settings, shift_m=shift_m, yaw_rad=yaw_rad)
    assert err <= SHORT.success_tolerance_m / 2
    assert ori <= SHORT.orientation_tolerance_rad
    assert share >= 0.2


def test_the_same_controller_pushes_in_a_drake_world(settings):
    # Measured: 6.3 mm, 0.008 rad, contact share 0.41 (MuJoCo: 7.6 mm, 0.0001 rad, 0.51).
    err, ori, share = _execute(SHORT, settings, world="drake")
    assert err <= SHORT.success_tolerance_m / 2
    assert ori <= SHORT.orientation_tolerance_rad / 2
    assert share >= 0.25


PAPER = Task(beta=7.0)   # the paper's 0.25 m push: the goal's face beyond reach


def test_path_beyond_reach_lets_go_at_the_release_point_and_then_leaves_the_line():
    d = np.array([1.0, 0.0, 0.0])
    path = PushPath(s0=0.82, cross0=np.zeros(3), d=d, p_O0=np.array([0.979, 0, 0.097]),
                    goal=np.array([1.229, 0, 0.097]), half_edge_m=0.05, mu=0.5)
    # Launched at sqrt(2 mu g D), D = 1.179 - RELEASE_REACH_M.
    assert path.v_r == pytest.approx(np.sqrt(2 * 0.5 * GRAVITY_M_S2 * (1.179 - RELEASE_REACH_M)))
    h, t = 0.01, 0.0
    while path.t_exit is None:
        assert path.exit_offset(t) == (0.0, 0.0, 0.0)   # on the line while it carries
        s, v, a = path.advance(t, h)
        t += h
        assert t < 1.0
    # Let go (the brake's first step) at the release point, at the launch speed (within
    # the one step of the carry the check comes late by).
    assert s == pytest.approx(RELEASE_REACH_M, abs=0.015) and a < 0
    assert v == pytest.approx(path.v_r, abs=path.a_carry * h + 1e-9)
    # The brake restarts from the plate's measured state, not from the reference.
    s, v, a = path.release(s=1.05, v=0.8, h=h)
    assert (s, v) == (1.05, 0.8) and a < 0
    assert path.exit_offset(path.t_exit + EXIT_S)[0] == 1.0
    assert EXIT_LATERAL_M > 0.035 + 0.05   # the plate's radius plus half the face: clear


@pytest.mark.parametrize("world", ["mujoco", "drake"])
def test_the_launch_for_the_paper_goal_does_not_tumble_the_cube(settings, world):
    # The launch that braked at 1.0 m tumbled the cube (nominal MuJoCo: 0.13 m, 2.3 rad,
    # pitch 1.57; Drake: 0.13 m, 2.2 rad; the worlds then stepped at 10 ms). The carry to
    # 1.06 m and the exit, with both worlds clipping the arm's torques at the URDF's limits,
    # in the worlds at their 2 ms physics step (50 and 51 of the 100 steps clipped; the
    # commit after 51302ae, a 2-core AMD EPYC machine):
    # measured MuJoCo 35.3 mm, yaw 0.045 rad; Drake 35.8 mm, yaw 0.337 rad (at 10 ms:
    # 16.7 mm, 0.208 rad and 27.9 mm, 0.126 rad). Flat on the table, but beyond the
    # tolerances: not a success. The end errors and yaws are regression values of that
    # measurement.
    from drake_cito.engines.base import object_pose_series

    w = make_world(world, task=PAPER, settings=settings, sample=Sample())
    run = w.execute(make_controller("push", task=PAPER, settings=settings),
                    np.zeros((PAPER.num_control_steps, 7)))
    s = summarize(run, task=PAPER)
    roll, pitch, yaw = object_pose_series(run["x"][-1:])["rpy_WO"][0]
    assert s["final_error_m"] == pytest.approx({"mujoco": 0.0353, "drake": 0.0358}[world],
                                               abs=1e-3)
    assert s["clipped_steps"] > 0
    assert abs(roll) <= 0.01 and abs(pitch) <= 0.01
    assert yaw == pytest.approx({"mujoco": 0.045, "drake": 0.337}[world], abs=0.01)
