"""The reference of a sustained push to a goal within reach: the plate carries the cube.

A goal within reach (``control/reach.py``) needs no launch: the plate can hold the
cube's face at the goal, so it can carry the cube there and stop. The plate presses flat
on the face whose inward normal points most along the push (``reach.pushed_face``), at
the point where the line through the cube's centre along the push meets the face, so
that the push needs no torque from the contact patch to go straight (Lynch and Mason's
stable push: a flat patch holds the cube's yaw to the plate's while the push stays
inside the contact's friction cone). Pushed that way the cube and the plate move as one
body, so the plate's pose alone decides where the cube ends:

    p_E(end) = p_goal + R(yaw_goal) c_O,    n_E(end) = R(yaw_goal) n_O

with c_O the plate's centre and n_O the face's inward normal in the cube's frame. The
plate's normal turns from the cube's start yaw to the goal yaw during the carry; that is
how a goal yaw is reached.

Feedback (at every observation of the cube, ``PushController``): before contact the
contact point follows the cube's averaged rest pose; after it, c_O is re-measured from
the plate's exact position and the cube's observed pose, so that a cube that
slid along the face or lags in yaw moves the plate's end target with it. Each
observation re-plans the rest of the current segment, a quintic in each coordinate
from the reference's present position, velocity and acceleration, so the reference
stays smooth.

The segments: approach (from the plate's start at rest to the contact point, met at
CONTACT_SPEED_M_S along the push at t_c), carry (to the end target at rest) and hold.
The carry's duration is the longer of CARRY_END_S - t_c and the time whose quintic's
largest deceleration is half the friction's, mu g / 2, so that the cube, which friction
alone would decelerate at mu g, stays against the plate while it slows.
"""

from __future__ import annotations

import numpy as np

from drake_cito.control.push_path import (
    CARRY_END_S,
    CONTACT_SPEED_M_S,
    GRAVITY_M_S2,
    TIME_BASE_S,
    TIME_PER_M_S,
    quintic,
)

#: A quintic from rest over distance D in time T peaks at this times D / T^2 in
#: acceleration (at t = T (3 -+ sqrt 3) / 6): 10 sqrt(3) / 3.
QUINTIC_PEAK = 10.0 * np.sqrt(3.0) / 3.0


def rotate_z(yaw: float, v: np.ndarray) -> np.ndarray:
    """v (3,) turned by yaw [rad] about the vertical."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])


def contact_point(*, direction_O: np.ndarray, normal_O: np.ndarray, half_edge_m: float,
                  height_m: float, lateral_limit_m: float) -> np.ndarray:
    """The plate's contact point c_O (3,) [m] on the face of inward normal normal_O (the
    cube's frame): where the line through the centre along the push direction_O (3,)
    meets the face, its offset along the face clipped at lateral_limit_m (the plate stays
    on the face), at height_m above the cube's centre."""
    d = np.array([direction_O[0], direction_O[1], 0.0])
    n = np.asarray(normal_O, dtype=float)
    c = -half_edge_m / float(d @ n) * d
    along = float(c @ n)
    side = c - along * n
    w = float(np.linalg.norm(side))
    if w > lateral_limit_m:
        side *= lateral_limit_m / w
    c = along * n + side
    c[2] = height_m
    return c


class Segment:
    """A quintic in each of x, y, z from a state at t0 to a state at t1 [s]."""

    def __init__(self, t0, p0, v0, a0, t1, p1, v1):
        self.t0, self.t1 = float(t0), float(t1)
        T = max(self.t1 - self.t0, 1e-3)
        self.c = [quintic(p0[i], v0[i], a0[i], p1[i], v1[i], 0.0, T) for i in range(3)]
        self.end = (np.asarray(p1, dtype=float), np.asarray(v1, dtype=float))

    def at(self, t: float):
        """Position, velocity and acceleration (3,) each at t (held at the end past t1)."""
        if t >= self.t1:
            return self.end[0].copy(), self.end[1].copy(), np.zeros(3)
        tau = t - self.t0
        P = np.polynomial.polynomial
        return (np.array([P.polyval(tau, c) for c in self.c]),
                np.array([P.polyval(tau, P.polyder(c)) for c in self.c]),
                np.array([P.polyval(tau, P.polyder(c, 2)) for c in self.c]))


def carry_duration(*, distance_m: float, mu: float, t_start: float) -> float:
    """The carry's duration [s] (module notes): at least CARRY_END_S - t_start, and long
    enough that the quintic's peak deceleration stays at mu g / 2."""
    t_friction = np.sqrt(QUINTIC_PEAK * max(distance_m, 0.0) / (0.5 * mu * GRAVITY_M_S2))
    return max(CARRY_END_S - t_start, float(t_friction), 0.1)


class CarryReference:
    """The plate's reference for a push within reach (module notes).

    face_normal_O, contact_O: the face's inward normal and the plate's contact point in
    the cube's frame (3,) [-, m]; goal_W (3,) [m], goal_yaw [rad]: the cube's goal pose;
    mu: the cube-table friction coefficient [-].
    """

    def __init__(self, *, p_E0: np.ndarray, p_O: np.ndarray, yaw_O: float,
                 face_normal_O: np.ndarray, contact_O: np.ndarray, goal_W: np.ndarray,
                 goal_yaw: float, mu: float):
        self.n_O, self.c_O = np.asarray(face_normal_O, float), np.asarray(contact_O, float)
        self.goal, self.goal_yaw, self.mu = np.asarray(goal_W, float), float(goal_yaw), mu
        self.yaw0 = float(yaw_O)
        p_c = p_O + rotate_z(self.yaw0, self.c_O)
        self.d = rotate_z(self.yaw0, self.n_O)   # the push's direction at contact
        self.t_c = TIME_BASE_S + TIME_PER_M_S * float(np.linalg.norm((p_c - p_E0)[:2]))
        self.segment = Segment(0.0, p_E0, np.zeros(3), np.zeros(3), self.t_c, p_c,
                               CONTACT_SPEED_M_S * self.d)
        self.t_end = self.t_c + carry_duration(
            distance_m=float(np.linalg.norm((self.goal - p_O)[:2])), mu=mu, t_start=self.t_c)
        self.phase = "approach"

    def end_target(self, c_O: np.ndarray) -> np.ndarray:
        """Where the plate ends for the cube to end at the goal pose, c_O in the cube's
        frame."""
        return self.goal + rotate_z(self.goal_yaw, c_O)

    def yaw(self, t: float) -> tuple[float, float]:
        """The plate's (and the carried cube's) yaw [rad] and its rate [rad/s] at t."""
        if t <= self.t_c:
            return self.yaw0, 0.0
        T = self.t_end - self.t_c
        c = quintic(self.yaw0, 0.0, 0.0, self.goal_yaw, 0.0, 0.0, T)
        tau = min(t - self.t_c, T)
        P = np.polynomial.polynomial
        return float(P.polyval(tau, c)), float(P.polyval(tau, P.polyder(c)))

    def normal(self, t: float) -> np.ndarray:
        """The plate's normal reference (3,) at t: the face's inward normal, turned to the
        reference yaw (the flat contact aligns the face with the plate)."""
        return rotate_z(self.yaw(t)[0], self.n_O)

    def observe(self, *, t: float, p_O: np.ndarray, yaw_O: float, c_O: np.ndarray) -> None:
        """Re-plans the present segment from an observation at t: before contact, the
        cube's (averaged) pose p_O (3,) [m] and yaw [rad] move the contact point; from it
        on, the plate's measured place on the face c_O (3,) [m] (cube frame)
        moves the end target."""
        p, v, a = self.segment.at(t)
        if self.phase == "approach" and t < self.t_c - 1e-9:
            # The cube at rest: its (averaged) pose moves the contact point and the yaw the
            # carry starts from.
            self.yaw0 = float(yaw_O)
            self.d = rotate_z(self.yaw0, self.n_O)
            p_c = p_O + rotate_z(yaw_O, self.c_O)
            self.segment = Segment(t, p, v, a, self.t_c, p_c, CONTACT_SPEED_M_S * self.d)
            return
        if self.phase == "approach":
            self.phase = "carry"
        if t < self.t_end - 1e-9:
            self.segment = Segment(t, p, v, a, self.t_end, self.end_target(c_O),
                                   np.zeros(3))

    def at(self, t: float):
        """The plate centre's reference position, velocity, acceleration (3,) at t."""
        if self.phase == "approach" and t >= self.t_c - 1e-9:
            # The carry starts at contact even between two observations.
            p, v, a = self.segment.at(t)
            self.phase = "carry"
            self.segment = Segment(t, p, v, a, self.t_end, self.end_target(self.c_O),
                                   np.zeros(3))
        return self.segment.at(t)
