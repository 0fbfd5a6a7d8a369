"""Whether a goal is within the arm's reach or a throw (control/reach.py): the pushed face,
the inverse kinematics checked by forward kinematics in both engines, the torque check and
the regime in robustness.json and the report."""

import json
import math

import mujoco
import numpy as np
import pytest

from drake_cito import resources
from drake_cito.control.holding import RESIDUAL_FRACTION, arm_joints, holding_torques
from drake_cito.control.reach import (
    CONTACT_HEIGHT_M,
    pushed_face,
    reach,
    reach_in_model,
)
from drake_cito.engines.mujoco_scene import EE_SITE, OBJ_SITE, build_model
from drake_cito.settings import Settings
from drake_cito.task import Task

#: Half the cube's edge [m], from its URDF.
HALF = max(resources.collision_box_size(resources.CUBE_URL, "cube_box")) / 2


def _tolerances(task):
    return (RESIDUAL_FRACTION * task.success_tolerance_m,
            RESIDUAL_FRACTION * task.orientation_tolerance_rad)


def _plate_target(task, yaw=0.0, height=CONTACT_HEIGHT_M):
    """The rear face's centre at the goal turned by yaw, the plate's centre `height` above
    the cube's bottom [m]."""
    goal = task.goal_position_W()
    c, s = math.cos(yaw), math.sin(yaw)
    return goal + np.array([-HALF * c, -HALF * s, -HALF + height])


@pytest.mark.parametrize("direction, name, center, normal, angle", [
    ((1.0, 0.0), "-x", (-HALF, 0, 0), (1, 0, 0), 0.0),
    ((math.cos(math.radians(14)), math.sin(math.radians(14))), "-x", (-HALF, 0, 0), (1, 0, 0),
     math.radians(14)),
    ((0.0, -1.0), "+y", (0, HALF, 0), (0, -1, 0), 0.0),
])
def test_the_pushed_face_is_the_one_facing_the_push(direction, name, center, normal, angle):
    face = pushed_face(task=Task(), direction_W=np.array([*direction, 0.0]))
    assert face.name == name
    np.testing.assert_allclose(face.center_O, center, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(face.normal_W, normal)
    assert face.angle_rad == pytest.approx(angle, abs=1e-12)


def test_the_papers_goal_is_a_throw_and_says_why():
    """Task(): the goal 0.25 m ahead, the cube's rear face there 1.179 m from the base."""
    task = Task()
    r = reach(task=task, settings=Settings())
    assert not r.within_reach and r.regime == "throw"
    np.testing.assert_allclose(r.plate_target_W, _plate_target(task), rtol=0, atol=1e-15)
    m = build_model(task, Settings())
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    along = r.plate_target_W[0] - d.xpos[m.body("right_arm_base_link").id][0]
    assert f"{along:.3f} m from the arm's base" in r.reason and f"{along:.3f}" == "1.179"
    assert r.position_residual_m > _tolerances(task)[0]
    assert f"misses by {r.position_residual_m * 1e3:.1f} mm" in r.reason


@pytest.mark.parametrize("offset, yaw, ratio, height", [
    ((0.08, 0.0), 0.0, 0.4842, 0.0600), ((0.08, 0.0), 0.3, 0.4934, 0.0573)])
def test_a_goal_8_cm_ahead_is_within_reach_with_the_plate_on_the_face(offset, yaw, ratio,
                                                                       height):
    """The IK's configuration puts the plate's centre on the goal face's centre (turned
    by the goal's yaw) with its normal along the face's inward normal, by forward
    kinematics in MuJoCo and in Drake. Regression values (commit c3bcb12): the torque
    ratio (right_j1 holding the arm) and the plate's height above the cube's bottom
    (raised from CONTACT_HEIGHT_M for the wrist; 0.06 m is the highest it may go)."""
    task = Task(goal_offset_m=list(offset))
    r = reach(task=task, settings=Settings(), yaw_W=yaw)
    assert r.within_reach and r.regime == "within reach" and r.reason == ""
    assert r.torque_ratio == pytest.approx(ratio, abs=1e-3)
    assert r.plate_height_m == pytest.approx(height, abs=1e-3)
    assert CONTACT_HEIGHT_M <= r.plate_height_m <= 2 * HALF - CONTACT_HEIGHT_M + 1e-12
    target = _plate_target(task, yaw, r.plate_height_m)
    normal = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    np.testing.assert_allclose(r.plate_target_W, target, rtol=0, atol=1e-15)
    tol_p, tol_n = _tolerances(task)
    m = build_model(task, Settings())
    d = mujoco.MjData(m)
    qadr, _, lo, hi, _ = arm_joints(m)
    assert np.all((r.q_W >= lo) & (r.q_W <= hi))
    d.qpos[qadr] = r.q_W
    mujoco.mj_kinematics(m, d)
    site = m.site(EE_SITE).id
    assert np.linalg.norm(d.site_xpos[site] - target) <= tol_p
    assert math.acos(min(d.site_xmat[site].reshape(3, 3)[:, 2] @ normal, 1.0)) <= tol_n
    p, z = _drake_plate(task, r.q_W)
    assert np.linalg.norm(p - target) <= tol_p
    assert math.acos(min(z @ normal, 1.0)) <= tol_n


def _drake_plate(task, q):
    """The plate's centre (3,) [m] and normal (3,) at arm joints q in Drake's plant."""
    from pydrake.systems.framework import DiagramBuilder

    from drake_cito.engines.drake_scene import add_scene

    builder = DiagramBuilder()
    scene = add_scene(builder, task, Settings())
    plant = scene.plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, scene.robot, q)
    X = plant.GetFrameByName(task.ee_candidate.frame, scene.robot).CalcPoseInWorld(context)
    return X.multiply(np.asarray(task.ee_candidate.p_FC)), X.rotation().matrix()[:, 2]


def test_a_goal_that_only_turns_the_cube_is_pushed_on_the_candidates_face():
    task = Task()
    r = reach(task=task, settings=Settings(), goal_W=task.object_position_W, yaw_W=0.4)
    assert r.face.name == "-x" and list(r.direction_W) == [1.0, 0.0, 0.0]
    np.testing.assert_allclose(r.plate_target_W, np.asarray(task.object_position_W)
                               + [-HALF * math.cos(0.4), -HALF * math.sin(0.4),
                                  -HALF + r.plate_height_m], rtol=0, atol=1e-15)


def test_the_holding_torques_are_drakes_gravity_plus_the_pushs_friction():
    """holding_torques at the 8 cm goal's configuration: Drake's gravity torques and J^T F
    of the sliding force, F = mu m g along the push (Drake's Jacobian and the cube's mass)."""
    from pydrake.multibody.tree import JacobianWrtVariable
    from pydrake.systems.framework import DiagramBuilder

    from drake_cito.engines.drake_scene import add_scene

    task, settings = Task(goal_offset_m=[0.08, 0.0]), Settings()
    q = reach(task=task, settings=settings).q_W
    builder = DiagramBuilder()
    scene = add_scene(builder, task, settings)
    plant = scene.plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, scene.robot, q)
    mass = plant.GetBodyByName("cube", scene.cube).default_mass()
    force = settings.pair_friction("object", "table") * mass * 9.81 * np.array([1.0, 0, 0])
    hand = plant.GetFrameByName(task.ee_candidate.frame, scene.robot)
    J = plant.CalcJacobianTranslationalVelocity(
        context, JacobianWrtVariable.kV, hand, np.asarray(task.ee_candidate.p_FC),
        plant.world_frame(), plant.world_frame())
    expected = plant.GetVelocitiesFromArray(
        scene.robot, -plant.CalcGravityGeneralizedForces(context) + J.T @ force)
    m = build_model(task, settings)
    qadr, dadr, _, _, _ = arm_joints(m)
    tau = holding_torques(m, mujoco.MjData(m), q=q, qadr=qadr, dadr=dadr,
                          site=m.site(EE_SITE).id, force_W=force)
    np.testing.assert_allclose(tau, expected, rtol=1e-6, atol=1e-6)


def _mass_at_the_torque_limit(m, q, mu):
    """At arm joints q, the holding torques g + M c (g the arm's gravity, c per kilogram of
    the cube: J^T of mu 9.81 N/kg along +x); the joint j whose |g_j + M c_j| first reaches
    its limit as the cube's mass M grows, that mass [kg], g_j and c_j."""
    qadr, dadr, _, _, limits = arm_joints(m)
    d, site = mujoco.MjData(m), m.site(EE_SITE).id
    g = holding_torques(m, d, q=q, qadr=qadr, dadr=dadr, site=site, force_W=np.zeros(3))
    per_kg = holding_torques(m, d, q=q, qadr=qadr, dadr=dadr, site=site,
                             force_W=mu * 9.81 * np.array([1.0, 0.0, 0.0])) - g
    # |g_j + M c_j| = limit_j at M = (sign(c_j) limit_j - g_j) / c_j
    with np.errstate(divide="ignore"):   # a joint the push does not load: never
        needed = np.where(per_kg != 0, (np.sign(per_kg) * limits - g) / per_kg, np.inf)
    j = int(np.argmin(needed))
    return j, float(needed[j]), g[j], per_kg[j], limits[j]


def test_the_torque_check_fails_for_a_cube_too_heavy_to_slide():
    """From q0 alone (one configuration, the same at any mass), the mass at which the
    holding torque mu m g J^T d + gravity first reaches a joint's limit: just above it
    the goal is not within reach, naming that joint, and outside the workspace (the face
    at the goal, 1.009 m from the base along the push, is short of the launch's release
    point: no launch throws it there); just below it within reach."""
    task, settings = Task(goal_offset_m=[0.08, 0.0]), Settings()
    mu = settings.pair_friction("object", "table")
    m = build_model(task, settings)
    kwargs = dict(task=task, mu=mu, goal_W=task.goal_position_W(), yaw_W=0.0, starts=1)
    j, needed, g, per_kg, limit = _mass_at_the_torque_limit(
        m, reach_in_model(model=m, **kwargs).q_W, mu)
    cube = m.site_bodyid[m.site(OBJ_SITE).id]
    m.body_mass[cube] = 1.02 * needed
    heavy = reach_in_model(model=m, **kwargs)
    assert not heavy.within_reach and heavy.regime == "outside the workspace"
    assert f"right_j{j}'s torque limit" in heavy.reason
    assert "the face at 1.009 m from the base along the push" in heavy.reason
    assert heavy.torque_ratio == pytest.approx(abs(g + 1.02 * needed * per_kg) / limit,
                                               rel=1e-9)
    m.body_mass[cube] = 0.98 * needed
    assert reach_in_model(model=m, **kwargs).within_reach


def _base_W(task):
    """The arm's base in MuJoCo's model of the task (3,) [m]."""
    m = build_model(task, Settings())
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    return d.xpos[m.body("right_arm_base_link").id].copy()


@pytest.mark.parametrize("offset, s_start, s_goal", [
    ((-0.10, 0.0), -1.029, -0.929), ((0.0, 0.30), -0.050, 0.250)])
def test_a_goal_behind_the_cube_or_far_to_its_side_is_outside_the_workspace(offset, s_start,
                                                                            s_goal):
    """Behind the cube (a push towards the arm's base) and 0.30 m to its side, the plate
    cannot hold the face at the goal, and the launch cannot throw the cube: along the push
    its face (the cube's centre less half its edge) starts at s_start and ends at s_goal
    from the arm's base [m], towards the base at the start and short of the release point
    RELEASE_REACH_M where the launch lets it go. check_in_workspace refuses it as bad
    input."""
    from drake_cito.control.push_path import RELEASE_REACH_M
    from drake_cito.control.reach import check_in_workspace
    from drake_cito.errors import InputError

    task = Task(goal_offset_m=list(offset))
    r = reach(task=task, settings=Settings())
    assert not r.within_reach and r.regime == "outside the workspace"
    d = np.array([*offset, 0.0]) / np.linalg.norm(offset)
    base = _base_W(task)
    assert d @ (np.asarray(task.object_position_W) - base) - HALF == pytest.approx(s_start)
    assert d @ (task.goal_position_W() - base) - HALF == pytest.approx(s_goal)
    assert r.reason.startswith(f"the plate cannot hold the {r.face.name} face at the goal")
    assert (f"the push along ({d[0]:+.2f}, {d[1]:+.2f}) starts with the face behind the arm's "
            f"base along it (at {s_start:.3f} m), where no launch accelerates the cube"
            ) in r.reason
    assert (f"ends short of the launch's release point (the face at {s_goal:.3f} m from the "
            f"base along the push, the release at {RELEASE_REACH_M:.3f} m)") in r.reason
    with pytest.raises(InputError, match="^goal_offset_m: .* outside the arm's workspace"):
        check_in_workspace(task=task, settings=Settings())


def test_a_cube_whose_face_starts_beyond_the_release_point_is_outside_the_workspace():
    """The cube started 1.20 m out, its rear face 1.15 m from the arm's base, beyond the
    launch's release point (RELEASE_REACH_M): no launch can accelerate it, and the goal
    0.15 m further is out of the plate's reach."""
    from drake_cito.control.push_path import RELEASE_REACH_M

    task = Task(object_position_W=[1.2, 0.0, 0.097], goal_offset_m=[0.15, 0.0])
    r = reach(task=task, settings=Settings())
    assert r.regime == "outside the workspace" and RELEASE_REACH_M < 1.15
    assert ("starts at or beyond the launch's release point (the face at 1.150 m from the "
            f"base along the push, the release at {RELEASE_REACH_M:.3f} m)") in r.reason


def test_a_throw_needs_the_plate_to_hold_the_face_at_the_start():
    """The paper's goal is a throw because the launch can start: the plate holds the
    cube's rear face at its start, its normal along the push. From q0 alone (starts=1: one
    configuration there, the same at any mass), the cube's mass at which a holding torque
    at the start reaches its joint's limit: just above it the goal is outside the
    workspace, naming the start and that joint; just below it a throw, for the reason
    at the goal alone."""
    from drake_cito.control.holding import hold_face
    from drake_cito.control.reach import _face_top_m

    task, settings = Task(), Settings()
    mu = settings.pair_friction("object", "table")
    m = build_model(task, settings)
    start = np.asarray(task.object_position_W) + [-HALF, 0.0, -HALF + CONTACT_HEIGHT_M]
    held = hold_face(m, task=task, target_W=start, normal_W=np.array([1.0, 0.0, 0.0]),
                     force_W=np.zeros(3), top_m=_face_top_m(task), starts=1)
    assert held.reached
    j, needed, _, _, _ = _mass_at_the_torque_limit(m, held.q_W, mu)
    kwargs = dict(task=task, mu=mu, goal_W=task.goal_position_W(), yaw_W=0.0, starts=1)
    cube = m.site_bodyid[m.site(OBJ_SITE).id]
    m.body_mass[cube] = 1.02 * needed
    heavy = reach_in_model(model=m, **kwargs)
    assert heavy.regime == "outside the workspace"
    assert ("holding the plate at the cube's start with its normal along the push against "
            "the cube's friction") in heavy.reason
    assert f"right_j{j}'s torque limit" in heavy.reason
    m.body_mass[cube] = 0.98 * needed
    light = reach_in_model(model=m, **kwargs)
    assert light.regime == "throw" and "; and" not in light.reason


def test_the_answer_is_the_same_on_every_call():
    task, settings = Task(goal_offset_m=[0.10, 0.025]), Settings()
    a, b = (reach_in_model(model=build_model(task, settings), task=task,
                           mu=settings.pair_friction("object", "table"),
                           goal_W=task.goal_position_W(), yaw_W=0.0) for _ in range(2))
    assert a.within_reach == b.within_reach and a.reason == b.reason
    np.testing.assert_array_equal(a.q_W, b.q_W)
    assert (a.position_residual_m, a.torque_ratio) == (b.position_residual_m, b.torque_ratio)
    assert reach(task=task, settings=settings) is reach(task=task, settings=settings)


def test_the_report_names_the_regime(tmp_path):
    from drake_cito.report import build_report
    from drake_cito.robustness import regime_line

    r = reach(task=Task(), settings=Settings())
    stats = {"success_rate": 0.5, "median_error_m": 0.01, "worst_error_m": 0.05,
             "contact_share": 0.1}
    res = {"samples": 2, "seed": 0, "summary": {"mujoco": {"open-loop": stats}},
           "regime": r.summary()}
    (tmp_path / "robustness.json").write_text(json.dumps(res))
    assert regime_line(res) == f"Regime: throw ({r.reason})"
    page = build_report(tmp_path, tmp_path / "report.html").read_text()
    assert "<td>throw</td>" in page and r.reason.replace("'", "&#x27;") in page


def test_robustness_records_and_prints_the_regime(capsys, b7_plan, result_of_plan):
    """One sample in MuJoCo, open loop: robustness.json's regime is reach's record of the
    result's task, and the printed header and robustness.md name it."""
    from drake_cito.cli import main

    d = result_of_plan(b7_plan)
    assert main(["robustness", "--result", str(d), "--samples", "1", "--engine", "mujoco",
                 "--quiet"]) == 0
    r = reach(task=Task(beta=7.0), settings=Settings())
    assert json.loads((d / "robustness.json").read_text())["regime"] == r.summary()
    line = f"Regime: throw ({r.reason})"
    assert line in capsys.readouterr().out.splitlines()
    assert line in (d / "robustness.md").read_text().splitlines()


def test_the_plate_is_raised_until_the_wrist_clears_the_table():
    """At CONTACT_HEIGHT_M the IK's arm, holding the plate flat on the face 0.08 m ahead,
    puts a collision sphere below the table top (the wrist's, radius 0.06 m, on the
    plate's axis); reach raises the plate until the arm clears the table by CLEARANCE_M,
    or to the highest the plate may go on the face."""
    from drake_cito.control.holding import CLEARANCE_M, _search, _table_clearance_m
    from drake_cito.control.reach import _face_top_m

    task, settings = Task(goal_offset_m=[0.08, 0.0]), Settings()
    m = build_model(task, settings)
    low = _plate_target(task)
    force = np.zeros(3)
    tol = _tolerances(task)
    _, q_low, _, _, _ = _search(m, task=task, target=low, normal=np.array([1.0, 0, 0]),
                                force=force, tol=tol, starts=1)
    assert _table_clearance_m(m, q_low) < 0.0
    r = reach(task=task, settings=settings)
    top = _face_top_m(task) - (task.object_position_W[2] - HALF)
    assert r.plate_height_m > CONTACT_HEIGHT_M
    assert (_table_clearance_m(m, r.q_W) >= CLEARANCE_M - 1e-6
            or r.plate_height_m == pytest.approx(top, abs=1e-12))
