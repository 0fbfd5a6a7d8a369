"""The MuJoCo engine's step and observation Jacobians beyond mjd_transitionFD.

A mixin of ``MujocoEngine`` (``mujoco.py``): the Jacobian of the contact-free
control law, the repair of differences taken across a soft constraint's jump,
and the observation's derivatives, exact where the map is kinematic.
"""

from __future__ import annotations

import mujoco
import numpy as np

from drake_cito.engines.base import quat_to_matrix, rpy_from_matrix

#: Finite-difference step of the smooth, contact-free control law and observations.
FD_EPS = 1e-6
#: Step of mjd_transitionFD: smaller than the cube's resting penetration, so
#: that no perturbation lifts a corner off the table.
TRANSITION_EPS = 1e-8


class Derivatives:
    """Jacobians of a MujocoEngine's control law and observations (tangent space)."""

    def _tame_jumps(self, m, d):
        """Removes the jump from differences taken across a discontinuity.

        MuJoCo's soft constraints can switch on with a jump in force (a joint
        limit or a contact reached at speed); a forward difference across it is
        D(e) = J / e + s, growing like 1/e. With a second difference at 2e,
        s = 2 D(2e) - D(e) is the slope of the branch the state moves onto.
        Applied only to entries that disagree between the two step sizes.
        """
        A2, B2 = np.zeros_like(self._A), np.zeros_like(self._B)
        mujoco.mjd_transitionFD(m, d, 2 * TRANSITION_EPS, 0, A2, B2, None, None)
        for M, M2 in ((self._A, A2), (self._B, B2)):
            bad = np.abs(M - M2) > 1e-3 * (1.0 + np.abs(M2))
            M[bad] = 2 * M2[bad] - M[bad]

    def _law_jacobian(self, x, gamma):
        """d(control law)/dx, shape (7, ndx).

        Forward differences over the robot's positions (kinematics and bias
        change) and velocities (only the bias changes); the cube's rotation
        enters only through n_W = R_WO n_O, whose derivative is analytic.
        The law does not see the cube's position or velocity.
        """
        m, d = self.model, self._query
        J = np.zeros((7, self.ndx))
        self._set(d, x)
        self._kinematics(d)
        bias0 = self._bias(d)
        base = self._robot_law(d, gamma, bias=bias0)
        jac_E = self._jac_p[:, :7].copy()
        R_WO = d.xmat[self.cube_body].reshape(3, 3)
        # The robot's positions leave the cube, so its normal, as they are: lambda_c once.
        lam = self._normal_W(d) * gamma
        react = self.reaction and gamma != 0.0  # (no virtual force: no reaction to vary)
        qpos0 = d.qpos.copy()
        bias = self._bias_buffer
        for i in range(7):  # _robot_law of the perturbed positions, written out
            d.qpos[i] = qpos0[i] + FD_EPS
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_comVel(m, d)
            mujoco.mj_rne(m, d, 0, bias)
            tau = bias[:7]
            if react:
                mujoco.mj_jacSite(m, d, self._jac_p, None, self.ee_site)
                tau -= self._jac_p[:, :7].T @ lam
            J[:, i] = (tau - base) / FD_EPS
            d.qpos[i] = qpos0[i]
        self._kinematics(d)
        mujoco.mj_comVel(m, d)
        for i in range(7):  # the bias of the perturbed velocities (mj_rne reads cvel)
            v0 = d.qvel[i]
            d.qvel[i] = v0 + FD_EPS
            mujoco.mj_comVel(m, d)
            mujoco.mj_rne(m, d, 0, bias)
            J[:, self.nv + i] = (bias[:7] - bias0) / FD_EPS
            d.qvel[i] = v0
        if react:
            # d n_W / d theta_i = R_WO (e_i x n_O) for a rotation theta about cube axis i.
            J[:, 10:13] = -gamma * (jac_E.T @ (R_WO @ self._dn_O))
        return J

    def _observe_derivatives(self, d, x, y, obs) -> None:
        """Tangent-space derivatives of the observation (d holds x's kinematics).

        Exact where the map is kinematic: phi and p_WE from the site Jacobians,
        v_WE with respect to the robot's velocities (J_E), the cube's position (the
        free joint's own coordinates). Forward differences for v_WE over the robot's
        positions and for rpy over the cube's rotation (a rotation about body axis i,
        as MuJoCo's free joint integrates it). The cube's velocity enters nothing.
        """
        m = self.model
        mujoco.mj_jacSite(m, d, self._jac_p, None, self.ee_site)
        mujoco.mj_jacSite(m, d, self._jac_p2, None, self.obj_site)
        phi, gap = y[0], self._gap(d)
        obs.phi_x = np.zeros(self.ndx)
        if phi > 0:
            obs.phi_x[:self.nv] = gap @ (self._jac_p - self._jac_p2) / phi
        obs.v_WE_x = np.zeros((3, self.ndx))
        obs.v_WE_x[:, self.nv:self.nv + 7] = self._jac_p[:, :7]
        for i in range(7):
            yi = self._obs_vector(d, self._perturbed(x, i, FD_EPS))
            obs.v_WE_x[:, i] = (yi[4:7] - y[4:7]) / FD_EPS
        obs.p_WO_x = np.zeros((3, self.ndx))
        obs.p_WO_x[:, 7:10] = np.eye(3)
        R = quat_to_matrix(x[10:14])
        obs.rpy_WO_x = np.zeros((3, self.ndx))
        for i in range(3):
            w = np.zeros(3)
            w[i] = FD_EPS
            obs.rpy_WO_x[:, 10 + i] = (rpy_from_matrix(R @ _rotation(w)) - y[10:13]) / FD_EPS


def _rotation(w: np.ndarray) -> np.ndarray:
    """The rotation matrix exp([w]x) of a rotation vector w (3,) [rad] (Rodrigues)."""
    a = float(np.linalg.norm(w))
    if a == 0.0:
        return np.eye(3)
    k = w / a
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * (K @ K)
