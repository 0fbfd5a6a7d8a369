"""A sustained push under feedback: the end effector carries the cube.

A strike (the physical method's plans: one 10 ms contact step, then a 0.25 m
slide) leaves the outcome to one impact and to friction over the whole slide.
Here the plate meets the cube's face at CONTACT_SPEED_M_S and pushes it. Which
push, ``reach.py`` decides from the model (inverse kinematics and the torque
limits). For a goal within reach, in any direction and with any goal yaw, the
plate carries the cube flat on the pushed face through its centre to where the
goal pose puts the face, and stops there, decelerating more gently than friction
decelerates the cube (``carry.py``). A goal beyond reach is approached by carrying
the cube at a constant acceleration to RELEASE_REACH_M (1.06 m from the arm's
base), reaching there the speed that slides it to the goal, and then moving the
plate out of the cube's way sideways instead of braking along the push, which the
arm cannot do that far out (``push_path.py``). Measured, the arm saturates before
the release (from about 1.02 m on) and the cube leaves the plate on its own; for
the paper's 0.25 m push this succeeds in 0-2 of 32 perturbed worlds
(docs/robustness.md, "Pushes that keep contact").

The law is operational-space control of the end-effector candidate (position,
and the plate's normal: along the face's normal for a carry, along the push for a
launch) on a model of the arm, plus a null-space posture and damping term:

    u = J^T Lambda (a_ref + Kp e + Kd e_dot - Jdot qdot) + N^T (Kq (q0 - q) - Dq qdot)

clipped to the torque limits; the world adds C_hat(q, v) itself. The arm's
state is used at every simulation step; the cube's observed pose at 20 Hz: the
path is laid out from its first sample; for a carry later ones move its end target
(``carry.py``), for a launch they move the line of the push with the cube, turn the
cube back by pushing off-centre (YAW_GAIN_M_RAD) and re-aim the carry (until the
release: then the line is frozen and the exit added).
The model is MuJoCo's scene of the nominal task
(``engines/mujoco_scene.py``), so the controller is the same object in both
world engines.
"""

from __future__ import annotations

import mujoco
import numpy as np

from drake_cito.control.base import Controller, copy_sharing
from drake_cito.control.carry import CarryReference, contact_point, rotate_z
from drake_cito.control.estimation import RESTING_M_S
from drake_cito.control.push_path import (  # noqa: F401 (the path's names, re-exported)
    CONTACT_SPEED_M_S,
    EXIT_LATERAL_M,
    GRAVITY_M_S2,
    RELEASE_REACH_M,
    PushPath,
    quintic,
    release_speed,
)
from drake_cito.control.reach import CONTACT_HEIGHT_M, reach
from drake_cito.engines.base import V_WO, quat_to_matrix, rpy_from_matrix
from drake_cito.engines.mujoco_scene import EE_SITE, build_model
from drake_cito.task import TORQUE_LIMITS_NM

#: Position gains of the end-effector candidate: Kp [1/s^2] (20 rad/s), Kd [1/s].
KP, KD = 400.0, 40.0
#: Orientation gains of the plate's normal: [1/s^2] and [1/s].
KR, DR = 400.0, 40.0
#: Null-space posture stiffness [N m/rad] and damping [N m s/rad].
KQ, DQ = 5.0, 2.0
#: The cube's pose is observed every CUBE_PERIOD_S [s] (20 Hz); its lateral
#: position is followed through a first-order filter of LATERAL_TAU_S [s].
CUBE_PERIOD_S = 0.05
LATERAL_TAU_S = 0.1
#: The plate pushes off the face's centre by YAW_GAIN_M_RAD [m/rad] times the cube's
#: yaw, towards the end of the face that lags, so that the push turns it back. Chosen
#: on ten fixed corner cases per engine (the cube shifted 5 mm and turned 0.05 rad,
#: beta = 7 and 6, goal 0.08 m), largest final orientation MuJoCo / Drake: 0.076 /
#: 0.074 rad with 0, 0.060 / 0.066 with 0.2, 0.038 / 0.044 with 0.4.
YAW_GAIN_M_RAD = 0.4


class PushController(Controller):
    """Carries the cube towards the goal with the plate and lets it go at the speed that
    slides it there (module docstring); ignores plan_u.

    feedback: re-aim the carry from each observed cube pose (False: the path laid
    out from the first observation only, the arm still under its own feedback).
    """

    #: Its name among the controllers.
    name = "push"

    def __init__(self, *, feedback: bool = True):
        self.feedback = feedback
        self.model = None
        self._regime = None     # ((task, settings), reach's answer) of the last reset

    def reset(self, *, task, settings, plan_u: np.ndarray) -> None:
        self.model = build_model(task, settings)
        self.data = mujoco.MjData(self.model)
        self.site = self.model.site(EE_SITE).id
        self.q0 = task.q0()
        self.goal = np.asarray(task.goal_position_W(), dtype=float)
        self.goal_yaw = task.nearest_goal_yaw_rad()
        self.half_edge = float(np.linalg.norm(task.object_candidate.p_FC))
        self.h = settings.time_step_s
        self.mu = settings.pair_friction("object", "table")
        self.limits = np.asarray(TORQUE_LIMITS_NM, dtype=float)
        key = (task, settings)
        if self._regime is None or self._regime[0] != key:
            self._regime = (key, reach(task=task, settings=settings))
        self.within_reach = self._regime[1].within_reach
        self.path = None        # the throw's path (push_path.py)
        self.carry = None       # the carry's reference (carry.py)
        self._line = None       # the push's line, frozen at the release (3,) [m]
        self.cube = None        # the last sampled cube position (3,) [m]
        self.lateral = None     # the filtered cube position the plate follows (3,) [m]
        self.yaw = 0.0          # the last sampled cube yaw [rad]
        self.c_O = None         # the plate's measured place in the cube's frame (3,) [m]
        self.rest = None        # (sum of x, y, yaw, count) while the cube rests
        self.last_ref = None    # the candidate's last reference position (3,) [m]
        self._next_sample = 0.0
        nv = self.model.nv
        self._jp, self._jr = np.zeros((3, nv)), np.zeros((3, nv))
        self._jpd, self._jrd = np.zeros((3, nv)), np.zeros((3, nv))
        self._M = np.zeros((nv, nv))

    def __deepcopy__(self, memo):
        """A copy in the same state that shares the model, its working data (every
        control() sets the state before reading it) and the regime (a Drake Context's
        clone copies the controller at every step: ``drake_system.py``)."""
        return copy_sharing(self, memo, ("model", "data", "_regime", "_jp", "_jr", "_jpd",
                                         "_jrd", "_M"))

    def _plate_radius(self) -> float:
        """How far the plate's collision geometry reaches from its centre's normal [m]."""
        m = self.model
        body = m.site_bodyid[self.site]
        r = 0.0
        for g in np.flatnonzero(m.geom_bodyid == body):
            off = m.geom_pos[g] - m.site_pos[self.site]
            r = max(r, float(np.hypot(off[0], off[1])) + float(m.geom_size[g][0]))
        return r

    def _start(self, p_E: np.ndarray) -> None:
        """Lays out the path from the first observation of the cube."""
        d = np.array([self.goal[0] - self.cube[0], self.goal[1] - self.cube[1], 0.0])
        if np.linalg.norm(d) < 1e-6:
            raise ValueError("goal: it coincides with the cube's start; nothing to push")
        if self.within_reach:
            self._start_carry(p_E)
            return
        d /= np.linalg.norm(d)
        s0 = float(d @ p_E)
        self.path = PushPath(s0=s0, cross0=p_E - s0 * d, d=d, p_O0=self.cube,
                             goal=self.goal, half_edge_m=self.half_edge, mu=self.mu)
        self.lateral = self.cube.copy()

    def _face_normal_O(self) -> np.ndarray:
        """The pushed face's inward normal in the cube's frame (3,): the face reach checked."""
        face = self._regime[1].face
        return -np.asarray(face.center_O, dtype=float) / np.linalg.norm(face.center_O)

    def _contact_point(self) -> np.ndarray:
        """The carry's contact point in the cube's frame (3,) [m] (``carry.contact_point``)
        for the push reach checked, from the task's start to the goal. (From the observed
        cube instead, and re-aimed while it rests, it did worse on held-out goals:
        docs/alternatives.md.)"""
        d_W = np.asarray(self._regime[1].direction_W, dtype=float)
        return contact_point(direction_O=rotate_z(-self.yaw, d_W), normal_O=self._face_normal_O(),
                             half_edge_m=self.half_edge,
                             height_m=self._regime[1].plate_height_m - self.half_edge,
                             lateral_limit_m=self.half_edge - self._plate_radius())

    def _start_carry(self, p_E: np.ndarray) -> None:
        self.c_O = self._contact_point()
        self.carry = CarryReference(p_E0=p_E, p_O=self.cube, yaw_O=self.yaw,
                                    face_normal_O=self._face_normal_O(), contact_O=self.c_O,
                                    goal_W=self.goal, goal_yaw=self.goal_yaw, mu=self.mu)

    def _observe(self, t: float, x: np.ndarray, p_E: np.ndarray) -> None:
        """The cube's pose at 20 Hz: the first lays out the path, later ones re-aim it."""
        self.cube = x[11:14].copy()
        self.yaw = float(rpy_from_matrix(quat_to_matrix(x[7:11]))[2])
        self._next_sample += CUBE_PERIOD_S
        if self.within_reach:
            self._observe_carry(t, x, p_E)
            return
        if self.path is None:
            self._start(p_E)
        elif self.feedback:
            self.path.replan(cube_along_m=float(self.path.d @ self.cube))

    def _observe_carry(self, t: float, x: np.ndarray, p_E: np.ndarray) -> None:
        resting = np.linalg.norm(x[V_WO]) <= RESTING_M_S and (
            self.carry is None or self.carry.phase == "approach")
        if resting:   # the mean of the observations while the cube rests
            s = np.array([*self.cube[:2], self.yaw, 1.0])
            self.rest = s if self.rest is None else self.rest + s
            self.cube[:2], self.yaw = self.rest[:2] / self.rest[3], self.rest[2] / self.rest[3]
        if self.carry is None:
            self._start(p_E)
            return
        if not self.feedback:
            return
        if self.carry.phase != "approach":
            # Only the plate's place along the face is measured: pressing on the face
            # and the height are the reference's own choice.
            n = self.carry.n_O
            c = rotate_z(-self.yaw, p_E - self.cube)
            side = c - (c @ n) * n
            side[2] = 0.0
            old = self.c_O - (self.c_O @ n) * n
            old[2] = 0.0
            self.c_O += side - old
        self.carry.observe(t=t, p_O=self.cube, yaw_O=self.yaw, c_O=self.c_O)

    def control(self, *, t: float, x_observed: np.ndarray) -> np.ndarray:
        """u (7,) N m at time t [s] from the observed canonical state (27,); call it at
        every simulation step from t = 0 (the reference path advances one step a call)."""
        if self.model is None:
            raise ValueError("control: reset() must be called first")
        x = np.asarray(x_observed, dtype=float)
        if x.shape != (27,) or not np.all(np.isfinite(x)):
            raise ValueError(f"x_observed must be a finite canonical state (27,), got shape "
                             f"{x.shape}")
        q, v = x[:7], x[14:21]
        m, d = self.model, self.data
        d.qpos[:7], d.qvel[:7] = q, v
        d.qpos[7:10], d.qpos[10:14] = x[11:14], x[7:11]
        d.qvel[7:] = 0.0
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)
        p_E = d.site_xpos[self.site].copy()
        if t + 1e-9 >= self._next_sample:  # the cube's pose, at 20 Hz
            self._observe(t, x, p_E)
        if self.within_reach:
            p_ref, v_ref, a_ref = self.carry.at(t)
            normal, w_ref = self.carry.normal(t), np.array([0.0, 0.0, self.carry.yaw(t)[1]])
        else:
            p_ref, v_ref, a_ref = self._throw_reference(t, p_E, v)
            normal, w_ref = self.path.d, np.zeros(3)
        self.last_ref = p_ref
        return self._law(q, v, p_E, p_ref, v_ref, a_ref, normal, w_ref)

    def _throw_reference(self, t: float, p_E: np.ndarray, v: np.ndarray):
        """The throw's reference (push_path.py): carry, release and exit."""
        m, d = self.model, self.data
        if t > 0:
            self.lateral += self.h / LATERAL_TAU_S * (self.cube - self.lateral)
        path, dvec = self.path, self.path.d
        exiting = path.t_exit is not None
        s, ds, dds = path.advance(t, self.h)
        if path.t_exit is not None and not exiting:
            # Let go: the brake starts from where the plate is, not from a reference
            # beyond the arm's reach near full extension.
            mujoco.mj_jacSite(m, d, self._jp, self._jr, self.site)
            s, ds, dds = path.release(s=float(dvec @ p_E),
                                      v=float(dvec @ (self._jp[:, :7] @ v)), h=self.h)
        b, db, ddb = path.blend(t)
        side = np.cross([0.0, 0.0, 1.0], dvec)
        if path.t_exit is None:
            line = self.lateral - (dvec @ self.lateral) * dvec  # the cube's lateral place
            line[2] = self.lateral[2] - self.half_edge + CONTACT_HEIGHT_M
            if self.feedback and path.phase != "approach":
                line += YAW_GAIN_M_RAD * self.yaw * side
            self._line = line
        line = self._line           # frozen at the release
        p_ref = s * dvec + path.cross0 + b * (line - path.cross0)
        v_ref = ds * dvec + db * (line - path.cross0)
        a_ref = dds * dvec + ddb * (line - path.cross0)
        e, de, dde = path.exit_offset(t)
        if e or de:
            off = EXIT_LATERAL_M * side   # to the left of the push
            p_ref, v_ref, a_ref = p_ref + e * off, v_ref + de * off, a_ref + dde * off
        return p_ref, v_ref, a_ref

    def _law(self, q, v, p_E, p_ref, v_ref, a_ref, normal, w_ref) -> np.ndarray:
        """The operational-space law (module notes), clipped to the torque limits."""
        m, d = self.model, self.data
        mujoco.mj_jacSite(m, d, self._jp, self._jr, self.site)
        mujoco.mj_jacDot(m, d, self._jpd, self._jrd, d.site_xpos[self.site],
                         m.site_bodyid[self.site])
        Jp, Jr = self._jp[:, :7], self._jr[:, :7]
        v_E, w_E = Jp @ v, Jr @ v
        z = d.site_xmat[self.site].reshape(3, 3)[:, 2]   # the plate's normal
        e_R = np.cross(z, normal)                          # its tilt from the reference
        acc = np.concatenate([a_ref + KP * (p_ref - p_E) + KD * (v_ref - v_E),
                              KR * e_R + DR * (w_ref - w_E)])
        acc -= np.concatenate([self._jpd[:, :7] @ v, self._jrd[:, :7] @ v])
        mujoco.mj_crb(m, d)
        mujoco.mj_fullM(m, d, self._M)
        M = self._M[:7, :7]
        J = np.vstack([Jp, Jr])
        Minv_JT = np.linalg.solve(M, J.T)
        Lam = np.linalg.inv(J @ Minv_JT + 1e-6 * np.eye(6))
        u = J.T @ (Lam @ acc)
        Jbar = Minv_JT @ Lam                       # (7, 6) dynamically consistent inverse
        null = np.eye(7) - J.T @ Jbar.T
        u += null @ (KQ * (self.q0 - q) - DQ * v)
        return np.clip(u, -self.limits, self.limits)
