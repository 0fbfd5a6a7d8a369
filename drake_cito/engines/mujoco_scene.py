"""The pushing scene compiled for MuJoCo from the same URDF files as Drake's.

``mujoco.MjSpec`` loads each URDF (static links are kept, not fused), adds
the cube's free joint, the two contact-candidate sites, the actuators and
explicit contact pairs:

* robot collision spheres vs the cube box and vs the table box,
* the cube's corner spheres vs the table box,

each pair with the friction coefficient Settings.pair_friction gives (tangential only,
condim 3), MuJoCo solref/solimp from Settings. Geoms have contype =
conaffinity = 0, so no other pair collides (the cube box never touches the
table, the robot never itself).

Actuators (ctrl): 7 motors on right_j0 ... right_j6 with gear 1, carrying the
whole robot torque of eq. 2, then one site actuator on the object candidate
that pushes along the face's inward normal with force ctrl[7] = gamma. Each arm
joint's actuator force range is set from ``task.TORQUE_LIMITS_NM`` (the value the
URDF import gives it too): MuJoCo clips the joint's total actuator torque, gain *
(u + C_hat - J_E^T lambda_c), at it, as Drake's engine and plant do.
"""

from __future__ import annotations

import mujoco
import numpy as np

from drake_cito import resources as models
from drake_cito.settings import Settings
from drake_cito.task import TORQUE_LIMITS_NM, Task

EE_SITE = "ee_candidate"
OBJ_SITE = "object_candidate"


def _quat_x_to(n: np.ndarray) -> np.ndarray:
    """A unit quaternion (w, x, y, z) rotating the x axis onto unit vector n."""
    x = np.array([1.0, 0.0, 0.0])
    c = float(np.dot(x, n))
    axis = np.cross(x, n)
    s = np.linalg.norm(axis)
    if s < 1e-12:
        return np.array([1.0, 0, 0, 0]) if c > 0 else np.array([0.0, 0, 0, 1])
    angle = np.arctan2(s, c)
    a = axis / s * np.sin(angle / 2)
    return np.array([np.cos(angle / 2), *a])


def build_model(task: Task, settings: Settings) -> mujoco.MjModel:
    """Compiles the scene of ``task`` with the engine parameters of ``settings``."""
    spec = mujoco.MjSpec.from_file(str(models.resolve(models.SAWYER_URL)))
    # The robot's collision geometries, read before the cube and the table join the spec
    # (in the arm's URDF only right_l3 ... right_hand carry any).
    robot_geoms = [g for body in spec.bodies for g in body.geoms]
    spec.compiler.fusestatic = False
    spec.option.timestep = settings.time_step_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    # A tight solver tolerance keeps finite-difference noise below the derivatives.
    spec.option.tolerance = 1e-12
    # No silent reset to qpos0 on divergence: the engine reads d.warning after each step
    # and reports a diverged step as non-finite.
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
    spec.option.cone = (mujoco.mjtCone.mjCONE_ELLIPTIC if settings.mujoco_cone == "elliptic"
                        else mujoco.mjtCone.mjCONE_PYRAMIDAL)

    cube_spec = mujoco.MjSpec.from_file(str(models.resolve(models.CUBE_URL)))
    table_spec = mujoco.MjSpec.from_file(str(models.resolve(models.TABLE_URL)))
    frame = spec.worldbody.add_frame(pos=list(task.object_position_W))
    cube = frame.attach_body(cube_spec.body("cube"), "obj/", "")
    cube.add_freejoint(name="cube")
    frame = spec.worldbody.add_frame(pos=list(task.table_top_W))
    table = frame.attach_body(table_spec.body("table_top"), "tbl/", "")

    hand = spec.body(task.ee_candidate.frame)
    hand.add_site(name=EE_SITE, pos=list(task.ee_candidate.p_FC), size=[0.002, 0, 0])
    cube.add_site(name=OBJ_SITE, pos=list(task.object_candidate.p_FC), size=[0.002, 0, 0],
                  quat=list(_quat_x_to(np.asarray(task.object_normal_O, dtype=float))))

    for i, (armature, limit) in enumerate(zip(settings.joint_armature_kg_m2,
                                              TORQUE_LIMITS_NM, strict=True)):
        joint = spec.joint(f"right_j{i}")
        joint.armature = armature
        joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_TRUE
        joint.actfrcrange = [-float(limit), float(limit)]
    for i in range(len(TORQUE_LIMITS_NM)):
        act = spec.add_actuator(name=f"right_j{i}", target=f"right_j{i}",
                                trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.gear = [1, 0, 0, 0, 0, 0]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    push = spec.add_actuator(name="virtual_force", target=OBJ_SITE,
                             trntype=mujoco.mjtTrn.mjTRN_SITE)
    push.gear = [1, 0, 0, 0, 0, 0]
    push.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE

    for g in spec.geoms:
        g.contype = 0
        g.conaffinity = 0
    cube_box = [g for g in cube.geoms if g.type == mujoco.mjtGeom.mjGEOM_BOX]
    corners = [g for g in cube.geoms if g.type == mujoco.mjtGeom.mjGEOM_SPHERE]
    (table_box,) = list(table.geoms)
    for i, g in enumerate(robot_geoms):
        if not g.name:
            g.name = f"robot_sphere_{i}"
    mu_ro = settings.pair_friction("robot", "object")
    mu_rt = settings.pair_friction("robot", "table")
    mu_ot = settings.pair_friction("object", "table")
    pairs = ([(g, cube_box[0], mu_ro) for g in robot_geoms]
             + [(g, table_box, mu_rt) for g in robot_geoms]
             + [(g, table_box, mu_ot) for g in corners])
    for g1, g2, mu in pairs:
        pair = spec.add_pair(geomname1=g1.name, geomname2=g2.name)
        pair.condim = 3
        pair.friction = [mu, mu, 0.0, 0.0, 0.0]
        pair.solref = list(settings.mujoco_solref)
        pair.solimp = list(settings.mujoco_solimp)
    return spec.compile()


def torque_limits(model: mujoco.MjModel) -> np.ndarray:
    """The arm's torque limits in a compiled scene, shape (7,) [N m]: the force ranges
    of the joints the arm's motors (actuators 0 ... 6) drive."""
    joints = model.actuator_trnid[:len(TORQUE_LIMITS_NM), 0]
    return np.asarray(model.jnt_actfrcrange[joints, 1], dtype=float)


def clipped(data: mujoco.MjData, limits: np.ndarray) -> bool:
    """Whether the step data last took clipped an arm joint's torque: an arm motor's force
    (gain * ctrl, before the joint's range clips it) beyond its limit; limits: the model's
    ``torque_limits`` (7,) [N m]."""
    return bool(np.any(np.abs(data.actuator_force[:len(limits)]) > limits))
