"""The plate holding a face of the cube: inverse kinematics on MuJoCo's model of the task,
the static torques that hold the pose against the cube's friction, and the arm's clearance
of the table (``reach.py`` asks it at the goal, and at the start for a launch).

The inverse kinematics is damped least squares (``solve_ik``) from q0 and from IK_STARTS - 1
random joint configurations drawn with the fixed seed IK_SEED, so the answer is the same on
every machine. The arm's joints, their limits and its base come from the built model.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from drake_cito.engines.mujoco_scene import EE_SITE, torque_limits

#: The arm's collision geometry should clear the table top by CLEARANCE_M [m] where the
#: plate holds a face; where the wrist would touch it at the pushing height (reach's
#: CONTACT_HEIGHT_M), the plate is raised until it does not (``Reach.plate_height_m``), as far
#: as the plate stays on the face (a wrist that still touches the table there does not make
#: the goal a throw: the arm slides on it).
CLEARANCE_M = 2e-3
#: The inverse kinematics starts from q0 and from IK_STARTS - 1 random joint
#: configurations, uniform within the joint limits, drawn with seed IK_SEED.
IK_STARTS = 16
IK_SEED = 0
#: Damped least squares: IK_ITERATIONS steps at most, of IK_GAIN times the step to the
#: target, damping IK_DAMPING [m^2]; it stops once the pose error's norm is below IK_STOP.
IK_ITERATIONS = 400
IK_GAIN = 0.5
IK_DAMPING = 1e-4
IK_STOP = 1e-9
#: The pose the plate must hold, as a fraction of the task's success tolerances: a tenth
#: of success_tolerance_m [m] and of orientation_tolerance_rad [rad], so that where the
#: plate leaves the cube is well inside what counts as success.
RESIDUAL_FRACTION = 0.1
#: Rounds of raising the plate for the arm to clear the table.
CLEARANCE_STEPS = 4


def arm_joints(m: mujoco.MjModel):
    """The joints the arm's motors drive: qpos and dof addresses (n,), their position
    limits lo, hi (n,) [rad] and torque limits (n,) [N m]."""
    joints = m.actuator_trnid[m.actuator_trntype == mujoco.mjtTrn.mjTRN_JOINT, 0]
    limits = torque_limits(m)
    assert len(joints) == len(limits), "the arm's motors and torque limits disagree"
    return (m.jnt_qposadr[joints], m.jnt_dofadr[joints], m.jnt_range[joints, 0],
            m.jnt_range[joints, 1], limits)


def arm_base_W(m: mujoco.MjModel) -> np.ndarray:
    """The arm's base in world (3,) [m]: the origin of the body of its first joint's chain
    welded to the world."""
    body = int(m.jnt_bodyid[m.actuator_trnid[0, 0]])
    while m.body_parentid[body] != 0:
        body = int(m.body_parentid[body])
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    return d.xpos[body].copy()


def _pose(m, d, site, q, qadr, target, normal):
    """FK of the site at arm joints q: its position error (3,) [m], its normal's error
    z x normal (3,), the position and normal residuals [m, rad]."""
    d.qpos[qadr] = q
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    z = d.site_xmat[site].reshape(3, 3)[:, 2]
    ep, er = target - d.site_xpos[site], np.cross(z, normal)
    return ep, er, float(np.linalg.norm(ep)), float(np.arctan2(np.linalg.norm(er), z @ normal))


def solve_ik(m, d, *, site: int, target_W, normal_W, q, qadr, dadr, lo, hi,
             iterations: int = IK_ITERATIONS, stop: float = 0.0):
    """Damped least squares for the site `site` at target_W (3,) [m] with its z axis along
    normal_W (3,) [unit], from arm joints q (n,) [rad] (qpos / dof addresses qadr, dadr),
    kept within [lo, hi] (n,) [rad]; it stops early once the pose error's norm is below
    `stop`. Returns q (n,), the position and normal residuals at it [m, rad] and the
    site's 6 x n Jacobian (translation over rotation) there."""
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    q = np.clip(np.asarray(q, dtype=float), lo, hi)
    for _ in range(iterations):
        ep, er, _, _ = _pose(m, d, site, q, qadr, target_W, normal_W)
        err = np.concatenate([ep, er])
        if np.linalg.norm(err) < stop:
            break
        mujoco.mj_jacSite(m, d, jp, jr, site)
        J = np.vstack([jp[:, dadr], jr[:, dadr]])
        step = J.T @ np.linalg.solve(J @ J.T + IK_DAMPING * np.eye(6), err)
        q = np.clip(q + IK_GAIN * step, lo, hi)
    _, _, e_p, e_n = _pose(m, d, site, q, qadr, target_W, normal_W)
    mujoco.mj_jacSite(m, d, jp, jr, site)
    return q, e_p, e_n, np.vstack([jp[:, dadr], jr[:, dadr]])


def holding_torques(m, d, *, q, qadr, dadr, site: int, force_W) -> np.ndarray:
    """The static arm torques (n,) [N m] that hold the site at arm joints q (n,) [rad]
    while it pushes on the cube with force_W (3,) [N]: the arm's gravity at q plus
    J_p^T force_W (the cube pushes back with -force_W)."""
    d.qpos[qadr] = q
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    jp = np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jp, None, site)
    return d.qfrc_bias[dadr] + jp[:, dadr].T @ np.asarray(force_W, dtype=float)


@dataclass(frozen=True, eq=False)
class Held:
    """The plate holding a face (``hold_face``): the best inverse kinematics found."""

    # Whether it reaches the target within the tolerances and the joint limits.
    reached: bool
    # The arm's joints (n,) [rad], n = 7.
    q_W: np.ndarray
    # The plate's target (3,) [m]: the one asked for, raised for the arm to clear the table.
    target_W: np.ndarray
    # The distance of the plate's centre at q_W from target_W [m].
    position_residual_m: float
    # The angle between the plate's normal at q_W and the one asked for [rad].
    normal_residual_rad: float
    # |tau_j| / limit_j of the static holding torques at q_W (n,) (dimensionless).
    torque_ratios: np.ndarray


def tolerances(task) -> tuple[float, float]:
    """How closely the plate must hold its pose: RESIDUAL_FRACTION (a tenth) of the task's
    position and orientation tolerances [m, rad], well inside what counts as success."""
    return (RESIDUAL_FRACTION * task.success_tolerance_m,
            RESIDUAL_FRACTION * task.orientation_tolerance_rad)


def hold_face(m, *, task, target_W, normal_W, force_W, top_m: float,
              starts: int = IK_STARTS) -> Held:
    """The plate's centre at target_W (3,) [m] with its normal along normal_W (3,) [unit],
    pushing with force_W (3,) [N] (``_search`` from q0 and starts - 1 seeded
    configurations, within ``tolerances``), the plate raised by up to CLEARANCE_STEPS
    rounds where the arm would touch the table (CLEARANCE_M), its centre no higher than
    top_m [m]."""
    tol, target = tolerances(task), np.asarray(target_W, dtype=float)
    for k in range(CLEARANCE_STEPS):
        reached, q, e_p, e_n, ratios = _search(m, task=task, target=target, normal=normal_W,
                                               force=force_W, tol=tol, starts=starts)
        lift = CLEARANCE_M - _table_clearance_m(m, q)
        if not reached or lift <= 0.0 or target[2] >= top_m or k == CLEARANCE_STEPS - 1:
            break
        target = target.copy()
        target[2] = min(target[2] + lift, top_m)
    return Held(reached=reached, q_W=q, target_W=target, position_residual_m=e_p,
                normal_residual_rad=e_n, torque_ratios=ratios)


def _table_clearance_m(m: mujoco.MjModel, q: np.ndarray) -> float:
    """The height of the arm's lowest collision sphere above the table top at arm joints q
    (n,) [rad] [m]: spheres on the bodies of the arm's tree (the one its first motor's
    joint is on), against the top face of the table's box."""
    d = mujoco.MjData(m)
    qadr = arm_joints(m)[0]
    d.qpos[qadr] = q
    mujoco.mj_kinematics(m, d)
    arm_root = m.body_rootid[m.jnt_bodyid[m.actuator_trnid[0, 0]]]
    table = next(g for g in range(m.ngeom) if m.geom(g).name.endswith("table_box"))
    top = float(d.geom_xpos[table][2] + m.geom_size[table][2])
    low = [d.geom_xpos[g][2] - m.geom_size[g][0] for g in range(m.ngeom)
           if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
           and m.body_rootid[m.geom_bodyid[g]] == arm_root]
    return float(min(low) - top)


def _search(m, *, task, target, normal, force, tol, starts: int):
    """The inverse kinematics from q0 and starts - 1 random configurations (seed IK_SEED):
    (reached, q (n,) [rad], position and normal residuals [m, rad], |tau| / limit (n,))
    of the best: those that reach the target within tol = (position [m], normal [rad])
    and the joint limits with every torque ratio at most 1 first, q0's own before the
    others (the posture the push stays near; once q0's is among them the others are not
    tried), then by torque ratio; then those that reach it, by torque ratio; then the rest,
    by their residuals."""
    d = mujoco.MjData(m)
    qadr, dadr, lo, hi, limits = arm_joints(m)
    site = m.site(EE_SITE).id
    rng = np.random.default_rng(IK_SEED)
    best = None
    for k in range(starts):
        q_start = task.q0() if k == 0 else rng.uniform(lo, hi)
        q, e_p, e_n, _ = solve_ik(m, d, site=site, target_W=target, normal_W=normal,
                                  q=q_start, qadr=qadr, dadr=dadr, lo=lo, hi=hi, stop=IK_STOP)
        tau = holding_torques(m, d, q=q, qadr=qadr, dadr=dadr, site=site, force_W=force)
        ratios = np.abs(tau) / limits
        reached = e_p <= tol[0] and e_n <= tol[1] and bool(np.all((q >= lo) & (q <= hi)))
        rank = ((0, k > 0, ratios.max()) if reached and ratios.max() <= 1.0
                else (1, 0, ratios.max()) if reached
                else (2, 0, e_p / tol[0] + e_n / tol[1]))
        if best is None or rank < best[0]:
            best = (rank, q, e_p, e_n, ratios)
        if rank[:2] == (0, False):   # q0's own, within the limits: no other start ranks above
            break
    rank, q, e_p, e_n, ratios = best
    return rank[0] < 2, q, e_p, e_n, ratios
