"""What a closed-loop controller estimates of its world from what it observes.

Three estimates, all from what the controller observes (``control/base.py``: the arm's
state exact, the cube's pose in the table's plane noisy, its velocity exact):

* ``RestFilter``: until the arm first comes near the cube (or the cube is seen moving), the
  cube lies where it settled, so the mean of its observed x, y and yaw since the start is
  a better estimate than the latest observation (the noise's standard deviation falls as
  1 / sqrt(n) over n simulation steps). From then on the observations pass as they are.
* ``TorqueFactorEstimator``: the world applies tau = f (u + C_hat) with an unknown factor
  f (7,) per joint. While the arm is apart from the cube, each control step's end state is
  compared with the planner's prediction from the step's start under the current estimate;
  recursive least squares on the linearised prediction (forward differences in f) updates
  f. The arm's state is observed exactly, so a few control steps pin f down when the
  planner's arm is the world's (MuJoCo planner, MuJoCo world at the plan's step: within
  2e-3); f also absorbs what else tells the planner's arm from the world's: across engines
  their dynamics, and in a world at a finer physics step than the planner's the
  discretization (up to 1.8e-2 at 2 ms, docs/robustness.md).
* ``PoseFilter``: at every simulation step the estimate of the cube's x, y and yaw moves by
  the observed velocity over the step and then a fraction of the way to the observed pose:
  an observer whose time constant is the time step over that fraction, for a cube that
  moves (the noise's standard deviation falls by about sqrt(2 / fraction)).
"""

from __future__ import annotations

import numpy as np

from drake_cito.engines.base import (
    ARM_STATE,
    P_WO,
    QUAT_WO,
    V_WO,
    W_WO,
    quat_to_matrix,
    rpy_from_matrix,
)
from drake_cito.perturbation import quat_mul, yaw_quat

#: The arm is near the cube once the candidates' distance phi is below this [m] (or a robot
#: geometry touches the cube).
NEAR_M = 0.01
#: A cube observed moving faster than this [m/s] is not at rest (its velocity is observed
#: without noise; a settled cube's is ~1e-5 m/s).
RESTING_M_S = 1e-3
#: Prior standard deviation of each torque factor about 1 [-].
PRIOR_STD = 0.05
#: Standard deviations of the arm's predicted end state, joint positions [rad] and
#: velocities [rad/s]: what weighs the two in the least squares.
POSITION_STD_RAD, VELOCITY_STD_RAD_S = 1e-4, 1e-3
#: Forward-difference step in f [-].
FD_STEP = 1e-4


def disturbed(planner, x_observed: np.ndarray) -> bool:
    """Whether the cube of canonical state x_observed (27,) may no longer be at rest where
    it settled: it moves faster than RESTING_M_S, or the arm is near it, judged on the
    planner engine (phi < NEAR_M or a robot geometry on the cube)."""
    if np.linalg.norm(np.asarray(x_observed)[V_WO]) > RESTING_M_S:
        return True
    x = planner.from_canonical(x_observed)
    return planner.observe(x).phi < NEAR_M or planner.robot_touches_cube(x)


class RestFilter:
    """The cube's observed x, y and yaw averaged while it has not been disturbed."""

    def __init__(self):
        self.reset()

    def reset(self) -> None:
        self.active = True  # not disturbed yet
        self._sum, self.count = np.zeros(4), 0  # x, y, sin and cos of the yaw

    def update(self, x_observed: np.ndarray, *, is_disturbed: bool) -> np.ndarray:
        """The estimate of the canonical state (27,): x_observed with the cube's x, y and
        yaw (the circular mean) replaced by their means over the observations so far, and
        its roll and pitch kept, while the filter is active (a copy). The first disturbed
        observation (``disturbed``) ends the filter for good."""
        x = np.array(x_observed, dtype=float)
        if self.active and is_disturbed:
            self.active = False
        if not self.active:
            return x
        yaw = rpy_from_matrix(quat_to_matrix(x[QUAT_WO]))[2]
        p = x[P_WO]
        self._sum += [p[0], p[1], np.sin(yaw), np.cos(yaw)]
        self.count += 1
        mx, my = self._sum[:2] / self.count
        return _with_planar_pose(x, np.array([mx, my, np.arctan2(self._sum[2], self._sum[3])]),
                                 yaw)


def _with_planar_pose(x: np.ndarray, x_y_yaw: np.ndarray, yaw: float) -> np.ndarray:
    """x (27,) with the cube's x, y and yaw set to x_y_yaw (3,), its observed yaw being yaw
    [rad]; its roll and pitch kept (a turn about the world's vertical, applied on the
    left, changes the yaw alone)."""
    x[QUAT_WO] = quat_mul(yaw_quat(x_y_yaw[2] - yaw), x[QUAT_WO])
    x[P_WO.start], x[P_WO.start + 1] = x_y_yaw[0], x_y_yaw[1]
    return x


class PoseFilter:
    """The cube's x, y and yaw from noisy poses and exact velocities (module notes)."""

    def __init__(self, *, time_step_s: float, fraction: float):
        """time_step_s: the simulation step [s]; fraction: in (0, 1], how far each step
        moves the estimate to the observation (1: the observation itself)."""
        if not 0.0 < fraction <= 1.0:
            raise ValueError(f"fraction must be in (0, 1], got {fraction!r}")
        self.h, self.fraction = float(time_step_s), float(fraction)
        self.reset()

    def reset(self) -> None:
        self.estimate = None  # x, y [m] and yaw [rad] (3,)

    def update(self, x_observed: np.ndarray) -> np.ndarray:
        """The estimate of the canonical state (27,): x_observed with the cube's x, y and
        yaw replaced by the filter's (a copy); the first observation starts it."""
        x = np.array(x_observed, dtype=float)
        yaw = rpy_from_matrix(quat_to_matrix(x[QUAT_WO]))[2]
        observed = np.array([x[P_WO.start], x[P_WO.start + 1], yaw])
        if self.estimate is None:
            self.estimate = observed
            return x
        # The step's motion at the observed velocity (the engines' semi-implicit step
        # moves the pose by the velocity at the step's end), then the correction; the
        # yaw's innovation wrapped to (-pi, pi].
        moved = self.estimate + self.h * np.array([*x[V_WO][:2], x[W_WO][2]])
        innovation = observed - moved
        innovation[2] = np.angle(np.exp(1j * innovation[2]))
        self.estimate = moved + self.fraction * innovation
        return _with_planar_pose(x, self.estimate, yaw)


class TorqueFactorEstimator:
    """f (7,) [-] by recursive least squares on the control steps spent apart from the cube.

    planner: an Engine whose rollouts take a torque factor (``takes_torque_factor``);
    steps_per_control: simulation steps per control step; data: the planner's working
    data (MuJoCo: an MjData) or None.
    """

    def __init__(self, planner, *, steps_per_control: int, data=None):
        if not planner.takes_torque_factor:
            raise ValueError(f"planner: the {planner.name} engine's rollouts take no "
                             f"torque factor")
        self.planner, self.spc, self.data = planner, int(steps_per_control), data
        self._w = np.r_[np.full(7, 1 / POSITION_STD_RAD), np.full(7, 1 / VELOCITY_STD_RAD_S)]
        self.reset()

    def reset(self) -> None:
        self.f = np.ones(7)
        self._H = np.eye(7) / PRIOR_STD ** 2  # information matrix of f - 1
        self._g = np.zeros(7)
        self.updates = 0

    def _arm_after(self, x_start: np.ndarray, u: np.ndarray, f: np.ndarray) -> np.ndarray:
        """The arm's positions and velocities (14,) [rad, rad/s] the planner predicts at the
        end of one control step from canonical state x_start (27,) under u (7,) N m and
        torque factor f (7,); NaN if the step diverged."""
        e = self.planner
        x = e.final_state(np.asarray(u, dtype=float)[None], steps_per_control=self.spc,
                          x0=e.from_canonical(x_start), data=self.data, torque_factor=f)
        return e.to_canonical(x)[ARM_STATE] if np.all(np.isfinite(x)) else np.full(14, np.nan)

    def update(self, x_start: np.ndarray, u: np.ndarray, x_end: np.ndarray) -> None:
        """One control step: from canonical state x_start (27,) under u (7,) N m the world
        reached x_end (27,); both apart from the cube."""
        base = self._arm_after(x_start, u, self.f)
        J = np.empty((14, 7))
        for i in range(7):
            fi = self.f.copy()
            fi[i] += FD_STEP
            J[:, i] = (self._arm_after(x_start, u, fi) - base) / FD_STEP
        r = np.asarray(x_end, dtype=float)[ARM_STATE] - base
        if not (np.all(np.isfinite(J)) and np.all(np.isfinite(r))):
            return
        Jw, rw = J * self._w[:, None], r * self._w
        self._H += Jw.T @ Jw
        self._g += Jw.T @ (rw + Jw @ (self.f - 1.0))
        self.f = 1.0 + np.linalg.solve(self._H, self._g)
        self.updates += 1
