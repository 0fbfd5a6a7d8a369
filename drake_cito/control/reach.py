"""Whether a goal is within the arm's reach (a push) or a throw.

A goal is *within reach* when the end-effector plate can hold the cube's pushed face at the
goal: the plate's centre (the end-effector candidate) on the face's centre at the pushing
height (CONTACT_HEIGHT_M above the cube's bottom), the plate's normal along the
face's inward normal, found by inverse kinematics on MuJoCo's model of the task inside the
joint limits, and the static torques that hold it there inside the torque limits: the arm's
gravity at that configuration plus J^T of the force that slides the cube along the push,
mu m g (mu of the cube on the table, m the cube's mass). Otherwise the goal is a *throw*:
the cube has to be launched and slide the rest of the way alone.

The inverse kinematics is damped least squares (``solve_ik``) from q0 and from IK_STARTS - 1
random joint configurations drawn with the fixed seed IK_SEED, so the answer is the same on
every machine. The arm's joints, their limits, its base and the cube's mass come from the
built model; the cube's size from its URDF.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from drake_cito import resources
from drake_cito.engines.base import quat_to_matrix
from drake_cito.engines.mujoco_scene import EE_SITE, OBJ_SITE, build_model, torque_limits
from drake_cito.errors import InputError
from drake_cito.perturbation import yaw_quat

#: Height of the plate's centre (the end-effector candidate) above the cube's bottom
#: while it pushes [m]: below the cube's centre (0.05 m), where the push tips the cube
#: less, with the plate (radius 0.035 m) clear of the table. The sustained push
#: (``push.py``, which asks ``reach`` for its regime) holds the plate at the same height.
CONTACT_HEIGHT_M = 0.04
#: The arm's collision geometry should clear the table top by CLEARANCE_M [m] at the goal
#: pose; where the wrist would touch it at CONTACT_HEIGHT_M, the plate is raised until it
#: does not (``Reach.plate_height_m``), as far as the plate stays on the face (a wrist
#: that still touches the table there does not make the goal a throw: the arm slides on it).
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

WITHIN_REACH, THROW = "within reach", "throw"


@dataclass(frozen=True, eq=False)
class Face:
    """A face of the cube."""

    # Its name: the cube frame's axis its outward normal points along, "-x" ... "+z".
    name: str
    # The face's centre relative to the cube's centre, in the cube frame (3,) [m].
    center_O: np.ndarray
    # The face's inward normal in world at the cube's start (3,) [unit].
    normal_W: np.ndarray
    # The angle between the push direction and the inward normal [rad].
    angle_rad: float


@dataclass(frozen=True, eq=False)
class Reach:
    """Whether a goal is within the arm's reach (``reach``)."""

    # Whether the plate can hold the pushed face at the goal (the push's regime).
    within_reach: bool
    # "within reach" or "throw".
    regime: str
    # The push direction, horizontal (3,) [unit]: from the cube's start to the goal (for a
    # goal that only turns the cube, the object candidate's face's inward normal).
    direction_W: np.ndarray
    # The face the push presses on.
    face: Face
    # Where the plate's centre holds the face at the goal (3,) [m].
    plate_target_W: np.ndarray
    # The inverse kinematics' configuration of the arm's joints (n,) [rad], n = 7.
    q_W: np.ndarray
    # The distance of the plate's centre at q_W from plate_target_W [m].
    position_residual_m: float
    # The angle between the plate's normal at q_W and the goal face's inward normal [rad].
    normal_residual_rad: float
    # The largest |tau_j| / limit_j of the static torques holding the plate at q_W against
    # the cube's sliding friction (dimensionless).
    torque_ratio: float
    # The height of the plate's centre above the cube's bottom at q_W [m]: CONTACT_HEIGHT_M,
    # or higher where the arm would otherwise touch the table (CLEARANCE_M).
    plate_height_m: float
    # Why the goal is a throw, one line; "" within reach.
    reason: str

    def summary(self) -> dict:
        """The regime's record in robustness.json: regime, within_reach, reason,
        torque_ratio and position_residual_m [m]."""
        return {"regime": self.regime, "within_reach": self.within_reach,
                "reason": self.reason, "torque_ratio": self.torque_ratio,
                "position_residual_m": self.position_residual_m}


def _half_size_m() -> np.ndarray:
    """Half the cube's edges along its frame's axes (3,) [m] (cube.urdf's cube_box)."""
    return np.asarray(resources.collision_box_size(resources.CUBE_URL, "cube_box")) / 2


def pushed_face(*, task, direction_W) -> Face:
    """The face a push along direction_W (3,) [unit, horizontal] presses on: of the cube
    at its start (its axes along the world's: the task gives it no start orientation),
    the face whose outward normal is most opposed to the push."""
    d = np.asarray(direction_W, dtype=float)
    if d.shape != (3,) or not np.all(np.isfinite(d)) or abs(np.linalg.norm(d) - 1) > 1e-9 \
            or abs(d[2]) > 1e-9:
        raise ValueError(f"direction_W must be a horizontal unit vector (3,), got {d}")
    half = _half_size_m()
    R_WO = np.eye(3)
    outward = np.vstack([-np.eye(3), np.eye(3)])   # -x, -y, -z, +x, +y, +z in the cube frame
    k = int(np.argmin(outward @ R_WO.T @ d))
    center_O, n_in_W = outward[k] * half, -(R_WO @ outward[k])
    for a in (center_O, n_in_W):
        a.setflags(write=False)
    return Face(name=("-" if k < 3 else "+") + "xyz"[k % 3], center_O=center_O,
                normal_W=n_in_W, angle_rad=float(np.arccos(np.clip(d @ n_in_W, -1.0, 1.0))))


def arm_joints(m: mujoco.MjModel):
    """The joints the arm's motors drive: qpos and dof addresses (n,), their position
    limits lo, hi (n,) [rad] and torque limits (n,) [N m]."""
    joints = m.actuator_trnid[m.actuator_trntype == mujoco.mjtTrn.mjTRN_JOINT, 0]
    limits = torque_limits(m)
    assert len(joints) == len(limits), "the arm's motors and torque limits disagree"
    return (m.jnt_qposadr[joints], m.jnt_dofadr[joints], m.jnt_range[joints, 0],
            m.jnt_range[joints, 1], limits)


def _base_W(m: mujoco.MjModel) -> np.ndarray:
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


def _goal(task, goal_W, yaw_W) -> tuple[np.ndarray, float]:
    goal = task.goal_position_W() if goal_W is None else np.asarray(goal_W, dtype=float)
    yaw = float(task.nearest_goal_yaw_rad() if yaw_W is None else yaw_W)
    if goal.shape != (3,) or not np.all(np.isfinite(goal)) or not np.isfinite(yaw):
        raise ValueError(f"goal_W must be 3 finite numbers [m] and yaw_W finite [rad], "
                         f"got {goal_W!r}, {yaw_W!r}")
    return goal, yaw


#: reach's answers, keyed by the task's repr, the cube's friction on the table, the goal
#: and its yaw (what the answer depends on); at most CACHE_SIZE of them.
_CACHE: dict = {}
CACHE_SIZE = 64


def reach(*, task, settings, goal_W=None, yaw_W=None) -> Reach:
    """Whether the goal (goal_W (3,) [m], the cube's centre; None: the task's) with the
    cube turned by yaw_W [rad] about z (None: the task's goal_yaw_rad, 0 without one) is
    within the arm's reach (module docstring), on the task's MuJoCo model; cached."""
    goal, yaw = _goal(task, goal_W, yaw_W)
    mu = settings.pair_friction("object", "table")
    key = (repr(task), mu, tuple(goal.tolist()), yaw)
    if key not in _CACHE:
        if len(_CACHE) >= CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = reach_in_model(model=build_model(task, settings), task=task, mu=mu,
                                     goal_W=goal, yaw_W=yaw)
    return _CACHE[key]


def reach_in_model(*, model, task, mu: float, goal_W, yaw_W: float,
                   starts: int = IK_STARTS) -> Reach:
    """``reach`` on a compiled scene of the task (``mujoco_scene.build_model``), the cube's
    friction on the table mu, the goal goal_W (3,) [m] and yaw_W [rad], the inverse
    kinematics from q0 and starts - 1 seeded random configurations (``_search``)."""
    m = model
    direction, face, target, normal = _targets(task, np.asarray(goal_W, dtype=float), yaw_W)
    cube = int(m.site_bodyid[m.site(OBJ_SITE).id])
    force = mu * float(m.body_mass[cube]) * float(np.linalg.norm(m.opt.gravity)) * direction
    # The pose is held well inside what counts as success: RESIDUAL_FRACTION (a tenth) of
    # the task's position and orientation tolerances.
    tol_p = RESIDUAL_FRACTION * task.success_tolerance_m
    tol_n = RESIDUAL_FRACTION * task.orientation_tolerance_rad
    top = _face_top_m(task)
    for k in range(CLEARANCE_STEPS):
        reached, q, e_p, e_n, ratios = _search(m, task=task, target=target, normal=normal,
                                               force=force, tol=(tol_p, tol_n),
                                               starts=starts)
        lift = CLEARANCE_M - _table_clearance_m(m, q)
        if not reached or lift <= 0.0 or target[2] >= top or k == CLEARANCE_STEPS - 1:
            break
        target = target.copy()
        target[2] = min(target[2] + lift, top)
    height = float(target[2] - (goal_W[2] - _half_size_m()[2]))
    j = int(np.argmax(ratios))
    if not reached:
        along = float(direction @ (target - _base_W(m)))
        reason = (f"the plate cannot hold the {face.name} face at the goal, {along:.3f} m "
                  f"from the arm's base along the push: it misses by {e_p * 1e3:.1f} mm and "
                  f"{e_n:.3f} rad (allowed {tol_p * 1e3:.1f} mm, {tol_n:.3f} rad)")
    elif ratios[j] > 1.0:
        _, dadr, _, _, limits = arm_joints(m)
        reason = (f"holding the plate at the goal against the cube's friction "
                  f"({np.linalg.norm(force):.2f} N) needs {ratios[j]:.2f} times "
                  f"{m.joint(int(m.dof_jntid[dadr[j]])).name}'s torque limit "
                  f"({limits[j]:g} N m)")
    else:
        reason = ""
    for a in (q, direction, target):
        a.setflags(write=False)
    return Reach(within_reach=not reason, regime=THROW if reason else WITHIN_REACH,
                 direction_W=direction, face=face, plate_target_W=target, q_W=q,
                 position_residual_m=e_p, normal_residual_rad=e_n,
                 torque_ratio=float(ratios[j]), plate_height_m=height, reason=reason)


#: Rounds of raising the plate for the arm to clear the table.
CLEARANCE_STEPS = 4


def _face_top_m(task) -> float:
    """The highest the plate's centre may be raised to [m]: as far below the cube's top as
    CONTACT_HEIGHT_M is above its bottom, so that the plate stays as much on the face."""
    half = _half_size_m()[2]
    return float(task.object_position_W[2] + half - CONTACT_HEIGHT_M)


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


def _targets(task, goal: np.ndarray, yaw: float):
    """The push direction (3,): from the cube's start to the goal in the table plane (for
    a goal within success_tolerance_m of the start, the inward normal of the task's
    object candidate's face); the pushed face; the plate's target (3,) [m] (the face's
    centre at the goal, turned by yaw [rad], at the pushing height); the face's inward
    normal there (3,)."""
    start = np.asarray(task.object_position_W, dtype=float)
    direction = np.array([goal[0] - start[0], goal[1] - start[1], 0.0])
    if np.linalg.norm(direction) <= task.success_tolerance_m:
        # The start already meets the goal's position (a goal that only turns the cube):
        # the push is along the inward normal of the task's object candidate's face.
        direction = np.array([*task.object_normal_O[:2], 0.0], dtype=float)
        if np.linalg.norm(direction) < 1e-9:
            raise InputError("object_normal_O: a goal that only turns the cube is pushed "
                             "along it, but it is vertical")
    direction /= np.linalg.norm(direction)
    face = pushed_face(task=task, direction_W=direction)
    R = quat_to_matrix(yaw_quat(yaw))
    target = goal + R @ face.center_O
    target[2] = goal[2] - _half_size_m()[2] + CONTACT_HEIGHT_M
    return direction, face, target, R @ face.normal_W


def _search(m, *, task, target, normal, force, tol, starts: int):
    """The inverse kinematics from q0 and starts - 1 random configurations (seed IK_SEED):
    (reached, q (n,) [rad], position and normal residuals [m, rad], |tau| / limit (n,))
    of the best: those that reach the target within tol = (position [m], normal [rad])
    and the joint limits with every torque ratio at most 1 first, q0's own before the
    others (the posture the push stays near), then by torque ratio; then those that reach
    it, by torque ratio; then the rest, by their residuals."""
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
    rank, q, e_p, e_n, ratios = best
    return rank[0] < 2, q, e_p, e_n, ratios
