"""The MuJoCo engine's plain forward passes, with little Python per step.

A mixin of ``MujocoEngine`` (``mujoco.py``), as ``mujoco_derivatives.py`` is: a control
step's simulation steps in one call (``steps``, the forward passes of the optimizers),
the execution of a plan with the virtual force off (``execute``) and its final pose
alone (``final_pose``, for a planner that scores only the end). Each repeats the
engine's own step (``MujocoEngine._plain_step``) call for call; tests check them
against it bit for bit.
"""

from __future__ import annotations

from contextlib import contextmanager

import mujoco
import numpy as np

from drake_cito.engines.base import rpy_from_matrix


class Rollouts:
    """Plain rollouts of a MujocoEngine (model, data, sites and helpers from it)."""

    def steps(self, x, u, gamma_of_phi, count):
        """``Engine.steps``: ``_plain_step``'s operations in the same order, without
        ``step``'s Python per step (docs/benchmarks.md has the times); a test checks that
        the states are ``step``'s bit for bit."""
        m, d = self.model, self.data
        self._set(d, x)
        nq = self.nq
        out = np.full((count, nq + self.nv), np.nan)
        u = np.asarray(u, dtype=float)
        warn, unstable = d.warning.number, self._unstable
        site_xpos, ee, obj = d.site_xpos, self.ee_site, self.obj_site
        bias, ctrl = d.qfrc_bias, d.ctrl
        reaction, jac = self.reaction, self._jac_p
        for i in range(count):
            warn[unstable] = 0
            mujoco.mj_step1(m, d)
            gap = site_xpos[ee] - site_xpos[obj]
            gamma = float(gamma_of_phi(float(np.sqrt(gap.dot(gap)))))
            tau = bias[:7].copy()
            if reaction:
                mujoco.mj_jacSite(m, d, jac, None, ee)
                tau -= jac[:, :7].T @ (self._normal_W(d) * gamma)
            ctrl[:7] = u + tau
            ctrl[7] = gamma
            mujoco.mj_step2(m, d)
            row = out[i]
            row[:nq], row[nq:] = d.qpos, d.qvel
            if warn[unstable].any() or not np.isfinite(row).all():
                row[:] = np.nan
                break
        return out

    def execute(self, u: np.ndarray, *, steps_per_control: int,
                x0: np.ndarray | None = None, data=None, torque_factor=None) -> dict:
        with self._torque_factor(torque_factor):
            return self._execute(u, steps_per_control, x0, data)

    def _execute(self, u, steps_per_control, x0, data) -> dict:
        """The plan u (N, 7) [N m] with the virtual force off, tau = u + C_hat: the
        same physics as ``rollout`` with ``NoForce`` (the bias comes from MuJoCo's own
        mj_step1, the torques are applied in mj_step2), without its Python per step.

        Returns phi (N,) [m], p_WE (N, 3) [m], v_WE (N, 3) [m/s], the cube's velocity
        v_WO (N, 3) [m/s], its angular velocity w_WO (N, 3) [rad/s] in world and
        stray_contacts (N,) (``stray_contacts``) at the end of each control step,
        the final p_WO (3,) [m] and rpy_WO (3,) [rad], all NaN if the rollout diverged.
        data: an MjData of this model to work in (for threads); default: the engine's.
        torque_factor: (7,) [-] or None: tau = torque_factor (u + C_hat), as a perturbed
        world applies it (``_torque_factor``).
        """
        m = self.model
        d = mujoco.MjData(m) if data is None else data
        mujoco.mj_resetData(m, d)
        x = self.initial_state() if x0 is None else x0
        self._set(d, x)
        N = u.shape[0]
        out = {"phi": np.empty(N), "v_WE": np.empty((N, 3)), "p_WE": np.empty((N, 3)),
               "v_WO": np.empty((N, 3)), "w_WO": np.empty((N, 3)),
               "stray_contacts": np.zeros(N, dtype=int)}
        vel = np.zeros(6)
        ctrl, bias = d.ctrl[:7], d.qfrc_bias[:7]
        d.ctrl[7] = 0.0  # the virtual force's actuator; MuJoCo never writes ctrl
        for l in range(N):
            for k in range(steps_per_control):
                mujoco.mj_step1(m, d)
                if k == 0 and l > 0:
                    # mj_step1 has the kinematics, velocities and contacts of the state
                    # that ended control step l - 1: read them there.
                    self._record(d, out, l - 1, vel)
                np.add(u[l], bias, out=ctrl)
                mujoco.mj_step2(m, d)
            if self._diverged(d):
                for key in ("phi", "v_WE", "p_WE", "v_WO", "w_WO"):
                    out[key][:] = np.nan
                out["p_WO"], out["rpy_WO"] = np.full(3, np.nan), np.full(3, np.nan)
                return out
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)
        mujoco.mj_collision(m, d)
        self._record(d, out, N - 1, vel)
        R = d.xmat[self.cube_body].reshape(3, 3)
        out["p_WO"], out["rpy_WO"] = d.xpos[self.cube_body].copy(), rpy_from_matrix(R)
        return out

    def final_pose(self, u: np.ndarray, *, steps_per_control: int,
                   x0: np.ndarray | None = None, data=None, torque_factor=None) -> dict:
        """``execute``'s final p_WO (3,) [m] and rpy_WO (3,) [rad] alone, for a planner
        that scores only the end state: execute's mj_step1 / mj_step2 calls on the same
        controls from the same reset data, without its records of each control step
        (which read the data and never write it), so the same final state bit for bit.
        NaN if the rollout diverged (checked after each control step, as execute does)."""
        m = self.model
        d = mujoco.MjData(m) if data is None else data
        if not self._final(d, u, steps_per_control, x0, torque_factor):
            return {"p_WO": np.full(3, np.nan), "rpy_WO": np.full(3, np.nan)}
        mujoco.mj_kinematics(m, d)
        R = d.xmat[self.cube_body].reshape(3, 3)
        return {"p_WO": d.xpos[self.cube_body].copy(), "rpy_WO": rpy_from_matrix(R)}

    def final_state(self, u: np.ndarray, *, steps_per_control: int,
                    x0: np.ndarray | None = None, data=None, torque_factor=None) -> np.ndarray:
        """The engine state (nx,) at the end of ``execute``'s rollout (the same steps);
        NaN if it diverged."""
        m = self.model
        d = mujoco.MjData(m) if data is None else data
        if not self._final(d, u, steps_per_control, x0, torque_factor):
            return np.full(m.nq + m.nv, np.nan)
        return np.concatenate([d.qpos, d.qvel])

    def _final(self, d, u, steps_per_control, x0, torque_factor) -> bool:
        """Runs execute's steps of u in d from x0 (None: the initial state) without its
        records; False if the rollout diverged (checked after each control step)."""
        m = self.model
        mujoco.mj_resetData(m, d)
        self._set(d, self.initial_state() if x0 is None else x0)
        ctrl, bias, warned = d.ctrl[:7], d.qfrc_bias[:7], d.warning.number
        d.ctrl[7] = 0.0
        step1, step2, add, unstable = mujoco.mj_step1, mujoco.mj_step2, np.add, self._unstable
        with self._torque_factor(torque_factor):
            for u_l in u:
                for _ in range(steps_per_control):
                    step1(m, d)
                    add(u_l, bias, out=ctrl)
                    step2(m, d)
                if warned[unstable].any():
                    return False
        return True

    @contextmanager
    def _torque_factor(self, f):
        """The arm's motors' gains set to f (7,) [-] for the duration (None: left at 1).
        The motors have gear 1 and no control limits, so MuJoCo's force gain * ctrl is
        f (u + C_hat), the product a perturbed world forms itself (``control/world.py``),
        to the bit, without a Python operation per step."""
        if f is None:
            yield
            return
        gains = self.model.actuator_gainprm
        saved = gains[:7, 0].copy()
        gains[:7, 0] = np.asarray(f, dtype=float)
        try:
            yield
        finally:
            gains[:7, 0] = saved

    def _record(self, d, out: dict, l: int, vel: np.ndarray) -> None:
        """Writes row l of execute's outputs from d (kinematics, velocities, contacts
        current)."""
        out["phi"][l] = np.linalg.norm(self._gap(d))
        out["p_WE"][l] = d.site_xpos[self.ee_site]
        mujoco.mj_objectVelocity(self.model, d, mujoco.mjtObj.mjOBJ_SITE, self.ee_site, vel, 0)
        out["v_WE"][l] = vel[3:]
        out["v_WO"][l] = d.qvel[7:10]  # the free joint's linear velocity, in world
        # its angular velocity: the free joint's is in the cube's frame, here in world
        out["w_WO"][l] = d.xmat[self.cube_body].reshape(3, 3) @ d.qvel[10:13]
        out["stray_contacts"][l] = self._stray(d)
