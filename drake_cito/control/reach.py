"""Whether a goal is within the arm's reach (a push), a throw, or outside its workspace.

A goal is *within reach* when the end-effector plate can hold the cube's pushed face at the
goal: the plate's centre (the end-effector candidate) on the face's centre at the pushing
height (CONTACT_HEIGHT_M above the cube's bottom), the plate's normal along the
face's inward normal, found by inverse kinematics on MuJoCo's model of the task inside the
joint limits, and the static torques that hold it there inside the torque limits: the arm's
gravity at that configuration plus J^T of the force that slides the cube along the push,
mu m g (mu of the cube on the table, m the cube's mass). Otherwise the goal is a *throw*
(the cube has to be launched and slide the rest of the way alone) if the launch
(``push_path.PushPath``) can throw it there: the plate holds the pushed face at the cube's
start with its normal along the push (the same inverse kinematics and torque check), and
the push carries the cube away from the arm's base to the launch's release point
(RELEASE_REACH_M from the base along the push) short of the goal, so that the cube leaves the
plate at a speed that slides it on. A goal that is neither is *outside the workspace*:
``check_in_workspace`` refuses it as bad input.

The inverse kinematics and the torques are ``holding.py``'s (seeded, so the answer is the
same on every machine). The arm's joints, their limits, its base and the cube's mass come
from the built model; the cube's size from its URDF.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_cito import resources
from drake_cito.control.holding import (  # noqa: F401 (solve_ik: re-exported)
    IK_STARTS,
    Held,
    arm_base_W,
    arm_joints,
    hold_face,
    solve_ik,
    tolerances,
)
from drake_cito.control.push_path import RELEASE_REACH_M, PushPath
from drake_cito.engines.base import quat_to_matrix
from drake_cito.engines.mujoco_scene import OBJ_SITE, build_model
from drake_cito.errors import InputError
from drake_cito.perturbation import yaw_quat

#: Height of the plate's centre (the end-effector candidate) above the cube's bottom
#: while it pushes [m]: below the cube's centre (0.05 m), where the push tips the cube
#: less, with the plate (radius 0.035 m) clear of the table. The sustained push
#: (``push.py``, which asks ``reach`` for its regime) holds the plate at the same height.
CONTACT_HEIGHT_M = 0.04

WITHIN_REACH, THROW, OUTSIDE = "within reach", "throw", "outside the workspace"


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
    """A goal's regime (``reach``): within the arm's reach, a throw or outside the workspace."""

    # Whether the plate can hold the pushed face at the goal (the push's regime).
    within_reach: bool
    # "within reach", "throw" or "outside the workspace" (module docstring).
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
    # Why the goal is not within reach, one line (outside the workspace: and why the launch
    # cannot throw the cube there either); "" within reach.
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
    within the arm's reach, a throw or outside its workspace (module docstring), on the
    task's MuJoCo model; cached."""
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
    kinematics from q0 and starts - 1 seeded random configurations (``hold_face``)."""
    m, goal = model, np.asarray(goal_W, dtype=float)
    direction, face, target, normal = _targets(task, goal, yaw_W)
    cube = int(m.site_bodyid[m.site(OBJ_SITE).id])
    force = mu * float(m.body_mass[cube]) * float(np.linalg.norm(m.opt.gravity)) * direction
    held = hold_face(m, task=task, target_W=target, normal_W=normal, force_W=force,
                     top_m=_face_top_m(task), starts=starts)
    reason = _hold_failure(m, held, task=task, face=face, direction_W=direction,
                           force_W=force, where="at the goal")
    regime = THROW if reason else WITHIN_REACH
    if reason:
        launch = _launch_failure(m, task=task, face=face, direction_W=direction, goal_W=goal,
                                 force_W=force, mu=mu, starts=starts)
        if launch:
            regime, reason = OUTSIDE, f"{reason}; and no launch throws it there: {launch}"
    q, target = held.q_W, held.target_W
    for a in (q, direction, target):
        a.setflags(write=False)
    return Reach(within_reach=not reason, regime=regime, direction_W=direction, face=face,
                 plate_target_W=target, q_W=q, position_residual_m=held.position_residual_m,
                 normal_residual_rad=held.normal_residual_rad,
                 torque_ratio=float(held.torque_ratios.max()),
                 plate_height_m=float(target[2] - (goal[2] - _half_size_m()[2])),
                 reason=reason)


def check_in_workspace(*, task, settings) -> Reach:
    """``reach`` of the task's goal; a goal outside the arm's workspace is bad input
    (InputError naming goal_offset_m and why)."""
    r = reach(task=task, settings=settings)
    if r.regime == OUTSIDE:
        g = task.goal_position_W()
        raise InputError(f"goal_offset_m: the goal at (x, y) = ({g[0]:.4g}, {g[1]:.4g}) m is "
                         f"outside the arm's workspace, neither within reach nor a throw: "
                         f"{r.reason}")
    return r


def _hold_failure(m, held: Held, *, task, face: Face, direction_W, force_W, where: str) -> str:
    """Why the plate does not hold `face` (``hold_face``'s answer `held`) `where` (words
    for the pose: "at the goal", ...) for the push along direction_W (3,) [unit] against
    the cube's friction force_W (3,) [N], one line; "" when it does."""
    tol_p, tol_n = tolerances(task)
    j = int(np.argmax(held.torque_ratios))
    if not held.reached:
        along = float(direction_W @ (held.target_W - arm_base_W(m)))
        return (f"the plate cannot hold the {face.name} face {where}, {along:.3f} m from the "
                f"arm's base along the push: it misses by {held.position_residual_m * 1e3:.1f}"
                f" mm and {held.normal_residual_rad:.3f} rad (allowed {tol_p * 1e3:.1f} mm, "
                f"{tol_n:.3f} rad)")
    if held.torque_ratios[j] > 1.0:
        _, dadr, _, _, limits = arm_joints(m)
        return (f"holding the plate {where} against the cube's friction "
                f"({np.linalg.norm(force_W):.2f} N) needs {held.torque_ratios[j]:.2f} times "
                f"{m.joint(int(m.dof_jntid[dadr[j]])).name}'s torque limit ({limits[j]:g} N m)")
    return ""


def _launch_failure(m, *, task, face: Face, direction_W, goal_W, force_W, mu: float,
                    starts: int) -> str:
    """Why the launch (``push_path.PushPath``, in coordinates along the push from the arm's
    base) cannot throw the cube from its start to goal_W (3,) [m], one line; "" when it
    can. It carries the cube at a constant acceleration from the pushed face's place at
    the start, s_c, to the release point s_r and lets it go there at the speed that slides
    it to the goal: so the face must start ahead of the base along the push direction_W
    (3,) [unit] (the whole push moves the cube away from the base), and s_c < s_r < the
    face's place at the goal (a release short of the goal, at a speed above 0); and the
    plate must hold the face at the start, its normal along the push (the launch's),
    against the sliding friction force_W (3,) [N]."""
    base, start = arm_base_W(m), np.asarray(task.object_position_W, dtype=float)
    d = np.asarray(direction_W, dtype=float)
    # The approach from s0 does not matter here: only the path's s_c, s_r and s_goal.
    path = PushPath(s0=0.0, cross0=np.zeros(3), d=d, p_O0=start - base, goal=goal_W - base,
                    half_edge_m=float(np.linalg.norm(face.center_O)), mu=mu)
    push = f"the push along ({d[0]:+.2f}, {d[1]:+.2f})"
    failed = []
    if path.s_c <= 0.0:
        failed.append(f"starts with the face behind the arm's base along it (at "
                      f"{path.s_c:.3f} m), where no launch accelerates the cube")
    if path.s_goal <= path.s_r:
        failed.append(f"ends short of the launch's release point (the face at {path.s_goal:.3f}"
                      f" m from the base along the push, the release at {RELEASE_REACH_M:.3f} m)")
    elif path.s_c >= path.s_r:
        failed.append(f"starts at or beyond the launch's release point (the face at "
                      f"{path.s_c:.3f} m from the base along the push, the release at "
                      f"{path.s_r:.3f} m)")
    if failed:
        return f"{push} " + " and ".join(failed)
    target = start + face.center_O
    target[2] = start[2] - _half_size_m()[2] + CONTACT_HEIGHT_M
    held = hold_face(m, task=task, target_W=target, normal_W=d, force_W=force_W,
                     top_m=_face_top_m(task), starts=starts)
    return _hold_failure(m, held, task=task, face=face, direction_W=d, force_W=force_W,
                         where="at the cube's start with its normal along the push")


def _face_top_m(task) -> float:
    """The highest the plate's centre may be raised to [m]: as far below the cube's top as
    CONTACT_HEIGHT_M is above its bottom, so that the plate stays as much on the face."""
    half = _half_size_m()[2]
    return float(task.object_position_W[2] + half - CONTACT_HEIGHT_M)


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
