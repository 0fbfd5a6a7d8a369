"""The engine interface and the engine-independent state layout.

An engine simulates the scene under the control law of paper eq. 2,

    tau = u + C_hat(q, qdot) - J_c^T lambda_c,   lambda_c = gamma n on the cube,

one time step at a time, and linearises that step. The rollout in
``drake_cito.rollout`` chains the steps and their Jacobians; contact models
stay outside the engines.

Canonical state (both engines convert to it, shape (CANONICAL_SIZE,) = (27,)):
    [q_robot (7) rad, quat_WO (w, x, y, z), p_WO (3) m,
     v_robot (7) rad/s, w_WO (3) rad/s in world, v_WO (3) m/s in world]
which is Drake's own ordering for this scene.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Callable

import numpy as np

#: The robot's joints (positions, velocities and torques each).
NQ_ROBOT = 7
#: Size of the canonical state, and where each part of it lies.
CANONICAL_SIZE = 27
Q_ROBOT = slice(0, 7)        # rad
QUAT_WO = slice(7, 11)       # (w, x, y, z)
P_WO = slice(11, 14)         # m
V_ROBOT = slice(14, 21)      # rad/s
W_WO = slice(21, 24)         # rad/s, world
V_WO = slice(24, 27)         # m/s, world
#: The arm's positions and velocities in a canonical state (14 indices).
ARM_STATE = np.r_[Q_ROBOT, V_ROBOT]


@dataclass
class StepResult:
    """One simulation step x -> x_next and, if asked for, its linearisation.

    Jacobians are with respect to the engine's state coordinates, of size ndx:
    A (ndx, ndx) = dx_next/dx, B (ndx, 7) = dx_next/du [per N m],
    G (ndx,) = dx_next/dgamma [per N], phi_x (ndx,) = dphi/dx [m per unit].
    observation: x_next observed with derivatives, at the end of a control step of a
    derivative pass (``rollout.linearize_steps``).
    """

    x_next: np.ndarray
    phi: float
    gamma: float
    A: np.ndarray | None = None
    B: np.ndarray | None = None
    G: np.ndarray | None = None
    phi_x: np.ndarray | None = None
    observation: "Observation | None" = None


@dataclass
class Observation:
    """What the costs need from one state, with Jacobians (ndx columns) if asked for.

    phi [m]: distance between the contact candidates; p_WE (3,) [m]: the
    end-effector candidate; v_WE (3,) [m/s]: its translational velocity;
    p_WO (3,) [m]: the cube's centre; rpy_WO (3,) [rad]: the cube's
    roll-pitch-yaw (R = Rz(yaw) Ry(pitch) Rx(roll)).
    """

    phi: float
    p_WE: np.ndarray
    v_WE: np.ndarray
    p_WO: np.ndarray
    rpy_WO: np.ndarray
    phi_x: np.ndarray | None = None
    v_WE_x: np.ndarray | None = None
    p_WO_x: np.ndarray | None = None
    rpy_WO_x: np.ndarray | None = None


GammaFn = Callable[[float], float]


class Engine(ABC):
    """A physics engine holding the scene of one task."""

    #: "drake" or "mujoco".
    name: str = ""
    #: Size of the engine's state vector.
    nx: int = 0
    #: Size of its tangent (derivative) coordinates.
    ndx: int = 0
    #: Simulation time step [s].
    time_step: float = 0.0
    #: Rough cost of one ``execute`` against MuJoCo's (about 4 ms); batches over several
    #: engines run the cheapest first (``stages/objective.py``).
    execute_cost: float = 1.0
    #: Whether execute and final_pose take a torque_factor (MuJoCo's do; Drake's plant
    #: leaves gravity off the arm, which a factor on u + C_hat would need back).
    takes_torque_factor: bool = False

    #: Time the cube is left to settle on the table before t = 0 [s].
    settle_time_s: float = 0.3

    @abstractmethod
    def nominal_state(self) -> np.ndarray:
        """The arm at q0 and still, the cube at task.object_position_W, shape (nx,)."""

    def initial_state(self) -> np.ndarray:
        """x0: the nominal state after the cube has settled on the table, shape (nx,).

        The cube starts exactly touching the table; it is simulated for
        settle_time_s with no virtual force, then the arm is put back at q0, at
        rest, so that t = 0 begins from a cube at rest in its contact.
        """
        if getattr(self, "_x0_settled", None) is None:
            x = self.nominal_state()
            xn = self.to_canonical(x)
            q, v = xn[Q_ROBOT].copy(), xn[V_ROBOT].copy()
            for _ in range(int(round(self.settle_time_s / self.time_step))):
                x = self.step(x, np.zeros(NQ_ROBOT), lambda phi: 0.0).x_next
            xc = self.to_canonical(x)
            xc[Q_ROBOT], xc[V_ROBOT] = q, v
            xc[W_WO], xc[V_WO] = 0.0, 0.0
            self._x0_settled = self.from_canonical(xc)
        return self._x0_settled.copy()

    def reset(self) -> None:
        """Clears any state a step can inherit from earlier steps (solver warm starts,
        time); rollouts call it first so equal inputs give bit-identical results."""

    def warm_start(self) -> np.ndarray | None:
        """What the next ``step`` inherits from the steps before it besides the state it
        is given: MuJoCo's constraint solver warm start (nv,) [rad/s^2, m/s^2]; None for
        an engine whose step depends on its inputs alone (Drake). A forward pass records
        it at each control step's start, so that a derivative pass can start that control
        step from the same engine state in any process (``rollout.linearize_steps``)."""
        return None

    def set_warm_start(self, w: np.ndarray | None) -> None:
        """The next ``step`` starts from w, a value ``warm_start`` returned."""

    @abstractmethod
    def step(self, x: np.ndarray, u: np.ndarray, gamma_of_phi: GammaFn, *,
             derivatives: bool = False) -> StepResult:
        """Advances x by one time step with control torques u (7,) [N m].

        gamma_of_phi maps the current distance phi [m] to the virtual force
        magnitude gamma [N]; within the step gamma is an input, so that
        dx_next/dgamma comes back as G.
        """

    def steps(self, x: np.ndarray, u: np.ndarray, gamma_of_phi: GammaFn,
              count: int) -> np.ndarray:
        """``count`` plain steps (no derivatives) from x under the same u (7,) [N m]:
        the states after each, shape (count, nx), the same numbers as ``step``'s
        x_next one step at a time. A step that diverges (a non-finite state) ends the
        loop: its row holds that state, the rows after it NaN."""
        out = np.full((count, len(x)), np.nan)
        for i in range(count):
            x = self.step(x, u, gamma_of_phi).x_next
            out[i] = x
            if not np.all(np.isfinite(x)):
                break
        return out

    def execute(self, u: np.ndarray, *, steps_per_control: int,
                x0: np.ndarray | None = None, data=None, torque_factor=None) -> dict:
        """The plan u (N, 7) [N m] with the virtual force off (tau = u + C_hat).

        Returns phi (N,) [m], p_WE (N, 3) [m], v_WE (N, 3) [m/s], the cube's velocity
        v_WO (N, 3) [m/s] and angular velocity w_WO (N, 3) [rad/s] in world, and
        stray_contacts (N,) (``stray_contacts``) at the end of each control step,
        the final p_WO (3,) [m] and rpy_WO (3,) [rad]; NaN if the rollout diverged.
        Engines may override this with a faster path of the same physics; data is
        the override's per-thread working data and is ignored here. torque_factor (7,) [-]:
        tau = torque_factor (u + C_hat), for the engines that take it
        (``takes_torque_factor``; here: None only).
        """
        if torque_factor is not None:
            raise ValueError(f"torque_factor: the {self.name} engine's rollouts take none")
        self.reset()
        x = self.initial_state() if x0 is None else np.array(x0, dtype=float)
        N = u.shape[0]
        phi, v_WE, p_WE = np.full(N, np.nan), np.full((N, 3), np.nan), np.full((N, 3), np.nan)
        v_WO, w_WO = np.full((N, 3), np.nan), np.full((N, 3), np.nan)
        stray = np.zeros(N, dtype=int)
        nan = {"phi": phi, "v_WE": v_WE, "p_WE": p_WE, "v_WO": v_WO, "w_WO": w_WO,
               "stray_contacts": stray, "p_WO": np.full(3, np.nan),
               "rpy_WO": np.full(3, np.nan)}
        for l in range(N):
            for _ in range(steps_per_control):
                x = self._no_force_step(x, u[l])
            if not np.all(np.isfinite(x)):
                return nan
            obs = self.observe(x)
            phi[l], v_WE[l], p_WE[l] = obs.phi, obs.v_WE, obs.p_WE
            xc = self.to_canonical(x)
            w_WO[l], v_WO[l] = xc[W_WO], xc[V_WO]
            stray[l] = self.stray_contacts(x)
        return {"phi": phi, "v_WE": v_WE, "p_WE": p_WE, "v_WO": v_WO, "w_WO": w_WO,
                "stray_contacts": stray, "p_WO": obs.p_WO, "rpy_WO": obs.rpy_WO}

    def final_pose(self, u: np.ndarray, *, steps_per_control: int,
                   x0: np.ndarray | None = None, data=None, torque_factor=None) -> dict:
        """``execute``'s final p_WO (3,) [m] and rpy_WO (3,) [rad] (NaN if it diverged),
        for a planner that scores only the end state; an engine may compute them without
        execute's records of each control step."""
        r = self.execute(u, steps_per_control=steps_per_control, x0=x0, data=data,
                         torque_factor=torque_factor)
        return {"p_WO": r["p_WO"], "rpy_WO": r["rpy_WO"]}

    def final_state(self, u: np.ndarray, *, steps_per_control: int,
                    x0: np.ndarray | None = None, data=None, torque_factor=None) -> np.ndarray:
        """The engine state (nx,) at the end of ``execute``'s rollout of u (N, 7) [N m]
        (the same steps; NaN if it diverged); an engine may run it without execute's
        records. torque_factor as for ``execute``."""
        if torque_factor is not None:
            raise ValueError(f"torque_factor: the {self.name} engine's rollouts take none")
        self.reset()
        x = self.initial_state() if x0 is None else np.array(x0, dtype=float)
        for u_l in u:
            for _ in range(steps_per_control):
                x = self._no_force_step(x, u_l)
            if not np.all(np.isfinite(x)):
                return np.full(len(x), np.nan)
        return x

    def _no_force_step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The state after one step of tau = u + C_hat with the virtual force off; an
        engine may write it out faster (the same numbers as ``step`` with gamma = 0)."""
        return self.step(x, u, lambda _phi: 0.0).x_next

    @abstractmethod
    def robot_touches_cube(self, x: np.ndarray) -> bool:
        """Whether a robot geometry is in contact with the cube at state x."""

    @abstractmethod
    def stray_contacts(self, x: np.ndarray) -> int:
        """Robot contacts at state x other than the end effector's body on the cube (a
        forearm sweeping the cube, the hand dragging on the table)."""

    @abstractmethod
    def observe(self, x: np.ndarray, *, derivatives: bool = False) -> Observation:
        """The quantities the costs use at state x."""

    @abstractmethod
    def to_canonical(self, x: np.ndarray) -> np.ndarray:
        """x in the canonical layout, shape (CANONICAL_SIZE,)."""

    @abstractmethod
    def from_canonical(self, xc: np.ndarray) -> np.ndarray:
        """The engine state for a canonical state (CANONICAL_SIZE,)."""


def rpy_from_matrix(R: np.ndarray) -> np.ndarray:
    """Roll-pitch-yaw of a rotation matrix, R = Rz(y) Ry(p) Rx(r), shape (3,) [rad]."""
    pitch = np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0]))
    roll = np.arctan2(R[2, 1], R[2, 2])
    yaw = np.arctan2(R[1, 0], R[0, 0])
    return np.array([roll, pitch, yaw])


def quat_to_matrix(quat_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrix of a (normalised here) quaternion (w, x, y, z)."""
    w, x, y, z = np.asarray(quat_wxyz, dtype=float) / np.linalg.norm(quat_wxyz)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def object_pose_series(x: np.ndarray) -> dict:
    """Cube position p_WO (K, 3) [m] and roll-pitch-yaw rpy_WO (K, 3) [rad] of
    canonical states x (K, CANONICAL_SIZE)."""
    x = np.asarray(x, dtype=float)
    rpy = np.array([rpy_from_matrix(quat_to_matrix(q)) for q in x[:, QUAT_WO]])
    return {"p_WO": x[:, P_WO], "rpy_WO": rpy}
