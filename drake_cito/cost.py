"""The paper's task cost (Section II-D): one definition for every solver and controller.

    E   = w1 ||(p_WO - p_goal) / s||^2 + w2 ||e(rpy_WO)||^2         (terminal)
    c_i = (t_c / N) sum_l (w3 ||xdot_l||^2 + w4 gamma_l^2)           (running)

p_WO is the cube centre's position at t = horizon_s and rpy_WO its roll-pitch-yaw, e its
difference to the goal's (``Task.orientation_residual_rpy``: roll, pitch and the yaw less
the goal yaw, the paper's Euler angles; d e / d rpy_WO = I; the success criteria's error
also takes the cube's symmetry into account, the cost does not); s = Task.position_scale_m()
(the start's distance to the goal, so that w1 weighs the fraction of the push left
undone); xdot_l is the end-effector candidate's velocity and gamma_l the virtual normal
force at the end of control step l; w1 ... w4 the weights of the task's contact model.

Users: the program (``program.Problem``, E + c_i with gradients), DDP
(``solvers/program_ddp.py``, E + c_i with gradients and Gauss-Newton Hessians), the
physical method's objective (``stages/objective.py``, E of executions) and the MPC
(``control/mpc.py``, E of its rollouts).

Derivatives take the Jacobians of the observed quantities with respect to any n
variables; the Hessians are Gauss-Newton's (the squared residuals' Jacobians, no second
derivatives of the observations).
"""

from __future__ import annotations

import numpy as np


class TaskCost:
    """E and c_i of one task (module notes)."""

    def __init__(self, task):
        w = task.weights()
        self.w1, self.w2, self.w3, self.w4 = w.w1, w.w2, w.w3, w.w4
        self.goal = task.goal_position_W()
        # rpy_WO (..., 3) rad -> the orientation residual (..., 3) rad
        self.orientation_error = task.orientation_residual_rpy
        self.scale = task.position_scale_m()
        # t_c / N [s]: the running terms' integration weight
        self.a = task.control_period_s / task.num_control_steps

    # -- terminal --------------------------------------------------------------------

    def terminal(self, p_WO: np.ndarray, rpy_WO: np.ndarray):
        """E of final positions p_WO (..., 3) m and roll-pitch-yaw rpy_WO (..., 3) rad:
        shape (...) (a float for one pose); NaN where an input is. (np.vecdot: one pose's
        E is the same to the last bit alone or in a batch.)"""
        e = (np.asarray(p_WO, dtype=float) - self.goal) / self.scale
        r = self.orientation_error(rpy_WO)
        E = np.vecdot(self.w1 * e, e) + np.vecdot(self.w2 * r, r)
        return float(E) if np.ndim(E) == 0 else E

    def terminal_gradient(self, p_WO, rpy_WO, dp: np.ndarray, drpy: np.ndarray) -> np.ndarray:
        """dE / dz (n,) given the final pose p_WO (3,) m, rpy_WO (3,) rad and its Jacobians
        dp = d p_WO / dz, drpy = d rpy_WO / dz, (3, n) each (drpy is the orientation
        error's Jacobian too)."""
        e = (np.asarray(p_WO, dtype=float) - self.goal) / self.scale
        r = self.orientation_error(rpy_WO)
        return 2 * self.w1 * (e @ dp) / self.scale + 2 * self.w2 * (r @ drpy)

    def terminal_hessian(self, dp: np.ndarray, drpy: np.ndarray) -> np.ndarray:
        """E's Gauss-Newton Hessian (n, n) from the Jacobians dp, drpy (3, n) (drpy: the
        orientation error's as well, d e / d rpy_WO being the identity)."""
        Jp = dp / self.scale
        return 2 * self.w1 * Jp.T @ Jp + 2 * self.w2 * drpy.T @ drpy

    # -- running ---------------------------------------------------------------------

    def running(self, v_WE: np.ndarray, gamma: np.ndarray) -> float:
        """c_i of the end-effector velocities v_WE (L, 3) m/s and virtual forces gamma
        (L,) N at the ends of L control steps (all N for the whole cost)."""
        return float(self.a * (self.w3 * np.sum(v_WE ** 2) + self.w4 * np.sum(gamma ** 2)))

    def running_gradient(self, v_WE, dv: np.ndarray, gamma, dgamma: np.ndarray) -> np.ndarray:
        """d c_i / dz (n,) given the Jacobians dv = d v_WE / dz (L, 3, n) and
        dgamma = d gamma / dz (L, n)."""
        return self.a * (2 * self.w3 * np.einsum("li,lij->j", v_WE, dv)
                         + 2 * self.w4 * gamma @ dgamma)

    def running_hessian(self, dv: np.ndarray, dgamma: np.ndarray) -> np.ndarray:
        """c_i's Gauss-Newton Hessian (n, n) from the Jacobians dv (L, 3, n) and
        dgamma (L, n)."""
        return 2 * self.a * (self.w3 * np.einsum("lij,lik->jk", dv, dv)
                             + self.w4 * dgamma.T @ dgamma)
