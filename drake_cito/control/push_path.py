"""The reference path of the sustained push (``push.py``): the plate's travel along the
push and, for a goal beyond reach, its exit from the cube's way.

For a goal beyond reach the plate cannot brake along the push where it has to let the
cube go (docs/robustness.md, "Pushes that keep contact": the arm decelerates the plate along the
push faster than friction decelerates the cube only up to about 1.00 m; the cube has to
be let go within about 0.13 m of its goal). So the plate carries the cube at a moderate
acceleration to the launch speed v_r = sqrt(2 mu g D) at the release point s_r and
then moves sideways out of the cube's way (``exit_offset``), while its motion along the
push brakes as far as the arm can. (Measured: near full extension the carry saturates
the joints and the cube leaves the plate before the exit starts, so the exit changes
nothing in the runs of docs/robustness.md; it keeps the plate off a cube it would catch up with.)
"""

from __future__ import annotations

import numpy as np

#: The plate meets the cube's face at CONTACT_SPEED_M_S [m/s] at TIME_BASE_S +
#: TIME_PER_M_S x the approach distance [s, s/m].
CONTACT_SPEED_M_S = 0.1
TIME_BASE_S, TIME_PER_M_S = 0.12, 0.8
#: A goal within reach (``reach.py``) is carried to rest by CARRY_END_S [s] at the
#: earliest (``carry.py``).
CARRY_END_S = 0.8
#: A goal beyond reach: the cube is let go where its face is RELEASE_REACH_M [m] from the
#: arm's base along the push (the plate reaches about 1.10 m at the push's height).
RELEASE_REACH_M = 1.06
#: The plate brakes harder than friction decelerates the cube (mu g) only while the
#: cube's face is within BRAKING_REACH_M [m] of the arm's base along the push: beyond it
#: the acceleration the arm can command along the push within its torque limits
#: (``scripts/push_reach.py``) falls below that (docs/robustness.md, "Pushes that keep
#: contact"). A throw's release ceiling lets the cube go there (``ceilings.py``).
BRAKING_REACH_M = 1.00
#: After the release the plate's motion along the push brakes at BRAKE_M_S2 [m/s^2]
#: (what the arm does of it is less, near full extension), then backs away by RETREAT_M
#: [m] in RETREAT_S [s]; at the same time it moves out of the cube's way by
#: EXIT_LATERAL_M [m] sideways (the plate's radius, 0.035 m, plus half the face, 0.05 m,
#: and a margin) along a min-jerk curve of EXIT_S [s].
BRAKE_M_S2 = 12.0
RETREAT_M, RETREAT_S = 0.10, 0.3
EXIT_LATERAL_M, EXIT_S = 0.12, 0.12
GRAVITY_M_S2 = 9.81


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


def min_jerk(t: float, T: float) -> tuple[float, float, float]:
    """b(t) in [0, 1] rising from 0 at t = 0 to 1 at T [s] (min-jerk), with b' and b''."""
    if t >= T:
        return 1.0, 0.0, 0.0
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    x = t / T
    return (10 * x**3 - 15 * x**4 + 6 * x**5, (30 * x**2 - 60 * x**3 + 30 * x**4) / T,
            (60 * x - 180 * x**2 + 120 * x**3) / T**2)


def release_speed(*, s_release: float, s_goal_face: float, mu: float) -> float:
    """The plate's speed [m/s] at which a cube let go at s_release [m] slides on
    Coulomb friction mu to rest with its face at s_goal_face [m]: v^2 = 2 mu g D."""
    return float(np.sqrt(2.0 * mu * GRAVITY_M_S2 * max(s_goal_face - s_release, 0.0)))


class PushPath:
    """The reference s(t) [m] of the plate's contact point along the push direction d.

    Approach: a quintic from s0 at rest to the cube's face s_c, reached at t_c at
    CONTACT_SPEED_M_S with the carry's acceleration. Carry (a goal beyond reach:
    ``reach.py``; one within it is ``carry.py``'s): constant acceleration to the launch
    speed v_r (``release_speed``) at the release point s_r, re-aimed by ``replan``
    from the cube's observed place, then the exit (``exit_offset``) from t_exit on.
    Brake at BRAKE_M_S2 to rest, then a quintic back by RETREAT_M. The lateral and
    vertical parts move from the start to the push's line by t_c.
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
        self.a_carry = self._carry_acceleration(self.s_c, CONTACT_SPEED_M_S)
        self.c1 = quintic(s0, 0.0, 0.0, self.s_c, CONTACT_SPEED_M_S, self.a_carry, self.t_c)
        self.phase = "approach"
        self.s, self.v, self.a = s0, 0.0, 0.0
        self.t_stop, self.c3 = None, None
        self.t_exit = None   # when the plate started to leave the face [s]

    def _carry_acceleration(self, s: float, v: float) -> float:
        return (self.v_r**2 - v**2) / (2.0 * max(self.s_r - s, 1e-3))

    def replan(self, *, cube_along_m: float) -> None:
        """Re-aims the carry from the cube's observed coordinate along d [m]: it will be
        let go where it is now plus the plate's remaining travel."""
        if self.phase != "carry":
            return
        lead = min(max(cube_along_m - self.half_edge - self.s, 0.0), 0.02)
        self.v_r = release_speed(s_release=self.s_r + lead, s_goal_face=self.s_goal,
                                 mu=self.mu)
        self.a_carry = self._carry_acceleration(self.s, self.v)

    def exit_offset(self, t: float) -> tuple[float, float, float]:
        """The exit's progress e(t) in [0, 1] (0 until the release, then min-jerk over
        EXIT_S) with e' and e''; the plate moves by e times EXIT_LATERAL_M sideways off
        the push's line."""
        if self.t_exit is None:
            return 0.0, 0.0, 0.0
        return min_jerk(t - self.t_exit, EXIT_S)

    def release(self, *, s: float, v: float, h: float) -> tuple[float, float, float]:
        """At the release: the brake restarts from the plate's measured s [m] and speed
        along d [m/s]; returns this step's s, s_dot, s_ddot, then advances by h [s]."""
        self.s, self.v = s, max(v, 0.0)
        self.a = -min(BRAKE_M_S2, self.v / h)
        out = self.s, self.v, self.a
        self.s += self.v * h + 0.5 * self.a * h * h
        self.v += self.a * h
        return out

    def advance(self, t: float, h: float) -> tuple[float, float, float]:
        """s [m], s_dot [m/s], s_ddot [m/s^2] at t [s]; call it at every step h [s]."""
        if self.phase == "approach" and t < self.t_c - 1e-9:
            self.s, self.v, self.a = _eval(self.c1, t)
            return self.s, self.v, self.a
        if self.phase == "approach":
            self.phase = "carry"
            self.s, self.v, self.a = _eval(self.c1, self.t_c)
        if self.phase == "carry" and (self.s >= self.s_r or self.v <= 0.0 or
                                      (self.a_carry > 0 and self.v >= self.v_r)):
            self.phase, self.t_exit = "brake", t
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
        return min_jerk(t, self.t_c)
