"""A sustained push under feedback: the end effector carries the cube.

A strike (the physical method's plans: one 10 ms contact step, then a 0.25 m
slide) leaves the outcome to one impact and to friction over the whole slide.
Here the plate is driven along a smooth path that meets the cube's rear face at
CONTACT_SPEED_M_S, pushes the face ahead of it and, for a goal within the arm's
reach, stops with the face at the goal, decelerating more gently than friction
decelerates the cube (mu g = 4.9 m/s^2 at mu = 0.5), so that the cube stays
against the plate and stops where the plate stops: where it ends depends on the
arm's motion, which feedback controls, and hardly on friction, the cube's mass
or where exactly it started. A goal beyond reach is approached by carrying the
cube to RELEASE_REACH_M and letting it go at the speed that slides it to the
goal; for the paper's 0.25 m push that speed (about 1.3 m/s) cannot be reached
in contact within the plate's few centimetres of travel without tipping the
cube (README, "Pushes that keep contact").

The law is operational-space control of the end-effector candidate (position,
and the plate's normal along the push direction) on a model of the arm, plus a
null-space posture and damping term:

    u = J^T Lambda (a_ref + Kp e + Kd e_dot - Jdot qdot) + N^T (Kq (q0 - q) - Dq qdot)

clipped to the torque limits; the world adds C_hat(q, v) itself. The arm's
state is used at every simulation step; the cube's observed pose at 20 Hz: the
path is laid out from its first sample, later ones move the line of the push
with the cube, turn the cube back by pushing off-centre (YAW_GAIN_M_RAD) and
re-aim the carry. The model is MuJoCo's scene of the nominal task
(``engines/mujoco_scene.py``), so the controller is the same object in both
world engines.
"""

from __future__ import annotations

import mujoco
import numpy as np

from drake_cito.control.base import Controller
from drake_cito.engines.base import quat_to_matrix, rpy_from_matrix
from drake_cito.engines.mujoco_scene import EE_SITE, build_model
from drake_cito.task import TORQUE_LIMITS_NM

#: Position gains of the end-effector candidate: Kp [1/s^2] (20 rad/s), Kd [1/s].
KP, KD = 400.0, 40.0
#: Orientation gains of the plate's normal: [1/s^2] and [1/s].
KR, DR = 400.0, 40.0
#: Null-space posture stiffness [N m/rad] and damping [N m s/rad].
KQ, DQ = 5.0, 2.0
#: Height of the plate's centre (the candidate) above the cube's bottom while it
#: pushes [m]: below the cube's centre (0.05 m), where the push tips the cube less,
#: with the plate (radius 0.035 m) clear of the table.
CONTACT_HEIGHT_M = 0.04
#: The plate meets the cube's face at CONTACT_SPEED_M_S [m/s] at TIME_BASE_S +
#: TIME_PER_M_S x the approach distance [s, s/m], carries the cube at a constant
#: acceleration to the speed that slides it to the goal, and lets it go where its
#: face is RELEASE_REACH_M [m] from the arm's base along the push (with its
#: normal along the push the plate reaches about 1.10 m at this height; the arm
#: can still brake hard within 1.00 m).
CONTACT_SPEED_M_S = 0.1
TIME_BASE_S, TIME_PER_M_S = 0.12, 0.8
RELEASE_REACH_M = 1.0
#: A goal within reach, its face at most CARRY_REACH_M [m] from the arm's base
#: along the push (the arm nears its stretched singularity beyond): the plate
#: carries the cube along a quintic from the face to the goal, at rest at
#: CARRY_END_S [s].
CARRY_REACH_M = 1.03
CARRY_END_S = 0.8
#: The plate brakes at this rate [m/s^2] (faster than friction decelerates the cube,
#: mu g = 4.9 m/s^2, so that the cube slides on alone), then backs away by
#: RETREAT_M [m] in RETREAT_S [s].
BRAKE_M_S2 = 12.0
RETREAT_M, RETREAT_S = 0.10, 0.3
GRAVITY_M_S2 = 9.81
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


def quintic(s0, v0, a0, s1, v1, a1, T) -> np.ndarray:
    """Coefficients c (6,) of s(t) = sum c_i t^i from (s0, v0, a0) at t = 0 to
    (s1, v1, a1) at t = T [m, m/s, m/s^2, s]."""
    A = np.array([[1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0], [0, 0, 2, 0, 0, 0],
                  [1, T, T**2, T**3, T**4, T**5], [0, 1, 2 * T, 3 * T**2, 4 * T**3, 5 * T**4],
                  [0, 0, 2, 6 * T, 12 * T**2, 20 * T**3]], dtype=float)
    return np.linalg.solve(A, np.array([s0, v0, a0, s1, v1, a1], dtype=float))


def _eval(c: np.ndarray, t: float) -> tuple[float, float, float]:
    """s, s_dot, s_ddot of a quintic at t."""
    p = np.polynomial.polynomial
    return (float(p.polyval(t, c)), float(p.polyval(t, p.polyder(c))),
            float(p.polyval(t, p.polyder(c, 2))))


def release_speed(*, s_release: float, s_goal_face: float, mu: float) -> float:
    """The plate's speed [m/s] at which a cube let go at s_release [m] slides on
    Coulomb friction mu to rest with its face at s_goal_face [m]: v^2 = 2 mu g D."""
    return float(np.sqrt(2.0 * mu * GRAVITY_M_S2 * max(s_goal_face - s_release, 0.0)))


class PushPath:
    """The reference s(t) [m] of the plate's contact point along the push direction d.

    Approach: a quintic from s0 at rest to the cube's face s_c, reached at t_c at
    CONTACT_SPEED_M_S with the carry's acceleration. Carry: for a goal within
    reach (its face at most CARRY_REACH_M along d), a quintic to the goal's face
    s_goal, at rest at CARRY_END_S; beyond it, constant acceleration to the launch
    speed v_r (``release_speed``) at the release point s_r, re-aimed by ``replan``
    from the cube's observed place. Brake at BRAKE_M_S2 to rest, then a quintic
    back by RETREAT_M. The lateral and vertical parts move from
    the start to the push's line by t_c.
    """

    def __init__(self, *, s0: float, cross0: np.ndarray, d: np.ndarray, p_O0: np.ndarray,
                 goal: np.ndarray, half_edge_m: float, mu: float):
        self.d, self.cross0 = d, cross0
        self.half_edge, self.mu = half_edge_m, mu
        self.s_c = float(d @ p_O0) - half_edge_m
        self.s_goal = float(d @ goal) - half_edge_m   # the face at the goal
        self.s_r = min(RELEASE_REACH_M, self.s_goal)
        self.v_r = release_speed(s_release=self.s_r, s_goal_face=self.s_goal, mu=mu)
        self.t_c = TIME_BASE_S + TIME_PER_M_S * max(self.s_c - s0, 0.0)
        # Within reach: carried to rest at the goal; beyond: launched from s_r.
        self.reachable = self.s_goal <= CARRY_REACH_M
        if self.reachable:
            self.a_carry = 0.0
            self.c2 = quintic(self.s_c, CONTACT_SPEED_M_S, 0.0, self.s_goal, 0.0, 0.0,
                              max(CARRY_END_S - self.t_c, 0.1))
        else:
            self.a_carry = self._carry_acceleration(self.s_c, CONTACT_SPEED_M_S)
        self.c1 = quintic(s0, 0.0, 0.0, self.s_c, CONTACT_SPEED_M_S, self.a_carry, self.t_c)
        self.phase = "approach"
        self.s, self.v, self.a = s0, 0.0, 0.0
        self.t_stop, self.c3 = None, None

    def _carry_acceleration(self, s: float, v: float) -> float:
        return (self.v_r**2 - v**2) / (2.0 * max(self.s_r - s, 1e-3))

    def replan(self, *, cube_along_m: float) -> None:
        """Re-aims the carry from the cube's observed coordinate along d [m]: it will be
        let go where it is now plus the plate's remaining travel."""
        if self.phase != "carry" or self.reachable:
            return
        lead = min(max(cube_along_m - self.half_edge - self.s, 0.0), 0.02)
        self.v_r = release_speed(s_release=self.s_r + lead, s_goal_face=self.s_goal,
                                 mu=self.mu)
        self.a_carry = self._carry_acceleration(self.s, self.v)

    def advance(self, t: float, h: float) -> tuple[float, float, float]:
        """s [m], s_dot [m/s], s_ddot [m/s^2] at t [s]; call it at every step h [s]."""
        if self.phase == "approach" and t < self.t_c - 1e-9:
            self.s, self.v, self.a = _eval(self.c1, t)
            return self.s, self.v, self.a
        if self.phase == "approach":
            self.phase = "carry"
            self.s, self.v, self.a = _eval(self.c1, self.t_c)
        if self.phase == "carry" and self.reachable:
            tau = t - self.t_c
            if tau < CARRY_END_S - self.t_c:
                self.s, self.v, self.a = _eval(self.c2, tau)
                return self.s, self.v, self.a
            self.phase, self.v, self.a = "brake", 0.0, 0.0
        if self.phase == "carry" and (self.s >= self.s_r or self.v <= 0.0 or
                                      (self.a_carry > 0 and self.v >= self.v_r)):
            self.phase = "brake"
        if self.phase == "carry":
            self.a = self.a_carry
        elif self.phase == "brake":
            self.a = -min(BRAKE_M_S2, self.v / h)
            if self.v <= 1e-12:
                self.phase, self.t_stop = "retreat", t
                self.c3 = quintic(self.s, 0.0, 0.0, self.s - RETREAT_M, 0.0, 0.0, RETREAT_S)
        if self.phase == "retreat":
            self.s, self.v, self.a = _eval(self.c3, min(t - self.t_stop, RETREAT_S))
            return self.s, self.v, self.a
        out = self.s, self.v, self.a
        self.s += self.v * h + 0.5 * self.a * h * h
        self.v += self.a * h
        return out

    def blend(self, t: float) -> tuple[float, float, float]:
        """The lateral blend b(t) in [0, 1] from the start to the push line (min-jerk
        over [0, t_c]) with its first and second derivatives."""
        if t >= self.t_c:
            return 1.0, 0.0, 0.0
        x = t / self.t_c
        b = 10 * x**3 - 15 * x**4 + 6 * x**5
        db = (30 * x**2 - 60 * x**3 + 30 * x**4) / self.t_c
        ddb = (60 * x - 180 * x**2 + 120 * x**3) / self.t_c**2
        return b, db, ddb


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

    def reset(self, *, task, settings, plan_u: np.ndarray) -> None:
        self.model = build_model(task, settings)
        self.data = mujoco.MjData(self.model)
        self.site = self.model.site(EE_SITE).id
        self.q0 = task.q0()
        self.goal = np.asarray(task.goal_position_W(), dtype=float)
        self.half_edge = float(np.linalg.norm(task.object_candidate.p_FC))
        self.h = settings.time_step_s
        self.mu = settings.pair_friction("object", "table")
        self.limits = np.asarray(TORQUE_LIMITS_NM, dtype=float)
        self.path = None
        self.cube = None        # the last sampled cube position (3,) [m]
        self.lateral = None     # the filtered cube position the plate follows (3,) [m]
        self.yaw = 0.0          # the last sampled cube yaw [rad]
        self.last_ref = None    # the candidate's last reference position (3,) [m]
        self._next_sample = 0.0
        nv = self.model.nv
        self._jp, self._jr = np.zeros((3, nv)), np.zeros((3, nv))
        self._jpd, self._jrd = np.zeros((3, nv)), np.zeros((3, nv))
        self._M = np.zeros((nv, nv))

    def _start(self, p_E: np.ndarray) -> None:
        """Lays out the path from the first observation of the cube."""
        d = np.array([self.goal[0] - self.cube[0], self.goal[1] - self.cube[1], 0.0])
        if np.linalg.norm(d) < 1e-6:
            raise ValueError("goal: it coincides with the cube's start; nothing to push")
        d /= np.linalg.norm(d)
        s0 = float(d @ p_E)
        self.path = PushPath(s0=s0, cross0=p_E - s0 * d, d=d, p_O0=self.cube,
                             goal=self.goal, half_edge_m=self.half_edge, mu=self.mu)
        self.lateral = self.cube.copy()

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
            self.cube = x[11:14].copy()
            self.yaw = float(rpy_from_matrix(quat_to_matrix(x[7:11]))[2])
            self._next_sample += CUBE_PERIOD_S
            if self.path is None:
                self._start(p_E)
            elif self.feedback:
                self.path.replan(cube_along_m=float(self.path.d @ self.cube))
        if t > 0:
            self.lateral += self.h / LATERAL_TAU_S * (self.cube - self.lateral)
        path, dvec = self.path, self.path.d
        s, ds, dds = path.advance(t, self.h)
        b, db, ddb = path.blend(t)
        line = self.lateral - (dvec @ self.lateral) * dvec  # the cube's lateral place
        line[2] = self.lateral[2] - self.half_edge + CONTACT_HEIGHT_M
        if self.feedback and path.phase != "approach":
            line += YAW_GAIN_M_RAD * self.yaw * np.cross([0.0, 0.0, 1.0], dvec)
        p_ref = s * dvec + path.cross0 + b * (line - path.cross0)
        v_ref = ds * dvec + db * (line - path.cross0)
        a_ref = dds * dvec + ddb * (line - path.cross0)
        self.last_ref = p_ref
        mujoco.mj_jacSite(m, d, self._jp, self._jr, self.site)
        mujoco.mj_jacDot(m, d, self._jpd, self._jrd, d.site_xpos[self.site],
                         m.site_bodyid[self.site])
        Jp, Jr = self._jp[:, :7], self._jr[:, :7]
        v_E, w_E = Jp @ v, Jr @ v
        z = d.site_xmat[self.site].reshape(3, 3)[:, 2]   # the plate's normal
        e_R = np.cross(z, dvec)                            # its tilt from the push [rad]
        acc = np.concatenate([a_ref + KP * (p_ref - p_E) + KD * (v_ref - v_E),
                              KR * e_R - DR * w_E])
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
