"""The carry of a goal within reach (control/carry.py): its geometry, its reference, and
pushes to a sideways goal in perturbed worlds."""

import dataclasses

import numpy as np
import pytest

from drake_cito.control import make_controller
from drake_cito.control.carry import (
    QUINTIC_PEAK,
    CarryReference,
    Segment,
    carry_duration,
    contact_point,
    rotate_z,
)
from drake_cito.control.push_path import CARRY_END_S, CONTACT_SPEED_M_S, GRAVITY_M_S2
from drake_cito.control.world import make_world, summarize
from drake_cito.task import Task

#: The first sideways goal of the closed loop's goal set: 14 degrees off the face's normal.
SIDEWAYS = Task(beta=7.0, goal_offset_m=[0.10, 0.025])


def test_the_contact_point_lies_on_the_line_through_the_centre_along_the_push():
    """On the rear face (inward normal +x) of a 0.1 m cube, a push 14 degrees off the
    normal meets the face 0.05 tan(14 deg) = 12.5 mm to the side, and the line from
    that point along the push passes through the centre; a wider angle is clipped at the
    lateral limit."""
    d = np.array([0.10, 0.025, 0.0]) / np.hypot(0.10, 0.025)
    n = np.array([1.0, 0.0, 0.0])
    c = contact_point(direction_O=d, normal_O=n, half_edge_m=0.05, height_m=-0.01,
                      lateral_limit_m=0.015)
    assert c[0] == pytest.approx(-0.05, abs=1e-15)
    assert c[1] == pytest.approx(-0.0125, abs=1e-12)
    assert c[2] == -0.01
    assert abs(c[0] * d[1] - c[1] * d[0]) < 1e-15   # c is on the line through 0 along d
    wide = contact_point(direction_O=np.array([np.cos(0.5), np.sin(0.5), 0.0]), normal_O=n,
                         half_edge_m=0.05, height_m=0.0, lateral_limit_m=0.015)
    assert wide[1] == pytest.approx(-0.015, abs=1e-15)


def test_a_segment_joins_its_states_smoothly():
    """A re-planned segment starts at the state it was given and ends at its target at
    rest, and its velocity is the derivative of its position (central differences)."""
    p0, v0, a0 = np.array([0.9, 0.0, 0.1]), np.array([0.1, 0.02, 0.0]), np.array([1, 0, 0.])
    seg = Segment(0.2, p0, v0, a0, 0.8, np.array([1.0, 0.03, 0.09]), np.zeros(3))
    p, v, a = seg.at(0.2)
    np.testing.assert_allclose(np.concatenate([p, v, a]), np.concatenate([p0, v0, a0]),
                               atol=1e-12)
    p, v, a = seg.at(0.8 + 1e-3)
    np.testing.assert_allclose(p, [1.0, 0.03, 0.09], atol=1e-12)
    assert not v.any() and not a.any()
    t, e = 0.5, 1e-6
    np.testing.assert_allclose((seg.at(t + e)[0] - seg.at(t - e)[0]) / (2 * e), seg.at(t)[1],
                               atol=1e-7)


def test_the_carry_decelerates_within_half_the_friction():
    """A quintic from rest to rest over D in T peaks at QUINTIC_PEAK D / T^2; the carry's
    duration keeps that at mu g / 2 or below, and is CARRY_END_S - t_start when that is
    longer."""
    seg = Segment(0.0, np.zeros(3), np.zeros(3), np.zeros(3), 1.0, np.array([1, 0, 0.]),
                  np.zeros(3))
    peak = max(abs(seg.at(t)[2][0]) for t in np.linspace(0, 1, 20001))
    assert peak == pytest.approx(QUINTIC_PEAK, rel=1e-6)
    T = carry_duration(distance_m=0.5, mu=0.3, t_start=0.2)
    assert QUINTIC_PEAK * 0.5 / T**2 == pytest.approx(0.5 * 0.3 * GRAVITY_M_S2, rel=1e-12)
    assert carry_duration(distance_m=0.05, mu=0.5, t_start=0.2) == CARRY_END_S - 0.2


def test_the_plate_ends_where_the_goal_pose_puts_the_face():
    """The reference ends at p_goal + R(yaw_goal) c_O with the normal R(yaw_goal) n_O,
    and meets the contact point at t_c at CONTACT_SPEED_M_S along the face's normal."""
    p_O = np.array([0.979, 0.0, 0.097])
    n, c = np.array([1.0, 0.0, 0.0]), np.array([-0.05, -0.0125, -0.01])
    goal, yaw = p_O + np.array([0.10, 0.025, 0.0]), 0.15
    ref = CarryReference(p_E0=np.array([0.85, 0.0, 0.15]), p_O=p_O, yaw_O=0.0,
                         face_normal_O=n, contact_O=c, goal_W=goal, goal_yaw=yaw, mu=0.5)
    p, v, _ = ref.at(ref.t_c)
    np.testing.assert_allclose(p, p_O + c, atol=1e-12)
    np.testing.assert_allclose(v, [CONTACT_SPEED_M_S, 0, 0], atol=1e-12)
    p, v, _ = ref.at(ref.t_end)
    np.testing.assert_allclose(p, goal + rotate_z(yaw, c), atol=1e-12)
    np.testing.assert_allclose(ref.normal(ref.t_end), [np.cos(yaw), np.sin(yaw), 0],
                               atol=1e-12)
    # a cube seen to have slid 4 mm along the plate moves the end target by as much
    ref.observe(t=0.5, p_O=p_O, yaw_O=0.0, c_O=c + [0, 0.004, 0])
    np.testing.assert_allclose(ref.at(ref.t_end)[0], goal + rotate_z(yaw, c + [0, 0.004, 0]),
                               atol=1e-12)


def _successes(world, task, settings, controller, samples) -> int:
    n = 0
    for sample in samples:
        w = make_world(world, task=task, settings=settings, sample=sample)
        run = w.execute(make_controller(controller, task=task, settings=settings),
                        np.zeros((task.num_control_steps, 7)))
        n += summarize(run, task=task)["success"]
    return n


@pytest.mark.parametrize("world", ["mujoco", "drake"])
def test_the_push_reaches_a_sideways_goal_where_open_loop_does_not(settings, first_samples,
                                                                   world):
    """At the goal set's first sideways goal (0.10, 0.025) m, on the first four samples of
    seed 0, the push succeeds in more worlds than the open loop does (zero torques here:
    a plan is not the push's input). Regression: the push succeeded in 2 (MuJoCo) and 3
    (Drake) of the four when this test was written; the straight push that came before
    it, in none."""
    push = _successes(world, SIDEWAYS, settings, "push", first_samples)
    open_loop = _successes(world, SIDEWAYS, settings, "open-loop", first_samples)
    assert push > open_loop
    assert push >= {"mujoco": 2, "drake": 3}[world]


def test_a_goal_yaw_turns_the_cube_with_the_plate(settings):
    """With a goal yaw of 0.15 rad (0.10 m ahead, the nominal world) the carried cube ends
    turned within the task's orientation tolerance of it, not left at its start yaw."""
    task = dataclasses.replace(SIDEWAYS, goal_offset_m=[0.10, 0.0], goal_yaw_rad=0.15)
    from drake_cito.perturbation import Sample

    w = make_world("mujoco", task=task, settings=settings, sample=Sample())
    run = w.execute(make_controller("push", task=task, settings=settings),
                    np.zeros((task.num_control_steps, 7)))
    s = summarize(run, task=task)
    assert s["final_orientation_error_rad"] <= task.orientation_tolerance_rad
    assert s["final_error_m"] <= task.success_tolerance_m
