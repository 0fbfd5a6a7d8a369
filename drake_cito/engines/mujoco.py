"""The MuJoCo engine: semi-implicit Euler steps with mjd_transitionFD Jacobians.

Each step computes the control law of paper eq. 2 in Python from the current
state and writes it to the actuators: ctrl[:7] = u + C_hat - J_E^T lambda_c
(C_hat = qfrc_bias of the robot's dofs: its own gravity, Coriolis and
centrifugal terms), ctrl[7] = gamma (the site actuator pushing the cube along
the face normal). The step's Jacobians come from ``mjd_transitionFD`` with
respect to state and ctrl (forward differences), chained with the Jacobian of
the control law itself (forward differences of that cheap, contact-free
function over the robot's dofs; analytic in the cube's rotation; in
``mujoco_derivatives.py`` with the observation's). State derivatives are in
MuJoCo's tangent space (ndx = 26).
"""

from __future__ import annotations

import logging

import mujoco
import numpy as np

from drake_cito.engines.base import Engine, Observation, StepResult, quat_to_matrix, rpy_from_matrix
from drake_cito.engines.mujoco_derivatives import TRANSITION_EPS, Derivatives
from drake_cito.engines.mujoco_rollouts import Rollouts
from drake_cito.engines.mujoco_scene import EE_SITE, OBJ_SITE, build_model
from drake_cito.settings import Settings
from drake_cito.task import Task

#: Entries of a step Jacobian above this are checked for a discontinuity.
JUMP_THRESHOLD = 1e4
#: MuJoCo's warnings that mean a step diverged (or, for CTRL, that MuJoCo replaced a
#: non-finite or huge control by zero and went on).
_UNSTABLE = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL,
             mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADCTRL)
_log = logging.getLogger("drake_cito.mujoco")


def _route_warnings() -> None:
    """Sends MuJoCo's text warnings to Python logging instead of MUJOCO_LOG.TXT in the
    working directory (MuJoCo's default). Process-wide; idempotent."""
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(lambda msg: _log.warning("MuJoCo: %s", msg))


class MujocoEngine(Derivatives, Rollouts, Engine):
    """The scene of one task in MuJoCo."""

    takes_torque_factor = True

    name = "mujoco"

    def __init__(self, task: Task, settings: Settings):
        _route_warnings()
        self.model = build_model(task, settings)
        # State sizes from the model: qpos (nq = 14) then qvel (nv = 13); tangent 2 nv.
        self.nq, self.nv = self.model.nq, self.model.nv
        self.nx, self.ndx = self.nq + self.nv, 2 * self.nv
        cube_joint = self.model.joint("cube").id
        if (self.model.jnt_qposadr[cube_joint], self.model.jnt_dofadr[cube_joint]) != (7, 7):
            raise RuntimeError("expected the robot's 7 joints first, then the cube's")
        self.data = mujoco.MjData(self.model)
        self._query = mujoco.MjData(self.model)  # for queries at a given state x
        self.time_step = settings.time_step_s
        self.reaction = settings.apply_reaction_on_robot
        self.ee_site = self.model.site(EE_SITE).id
        self.obj_site = self.model.site(OBJ_SITE).id
        self.cube_body = self.model.body("obj/cube").id
        self.n_O = np.asarray(task.object_normal_O, dtype=float)
        x0 = np.zeros(self.nx)
        x0[:7] = task.q0()
        x0[7:10] = task.object_position_W
        x0[10] = 1.0
        self._x0 = x0
        self._A = np.zeros((self.ndx, self.ndx))
        self._B = np.zeros((self.ndx, self.model.nu))
        self._ee_body = self.model.body(task.ee_candidate.frame).id
        # The robot's bodies: the arm's tree, the one that holds the end effector.
        root = self.model.body_rootid[self._ee_body]
        self._robot_bodies = {b for b in range(self.model.nbody)
                              if self.model.body_rootid[b] == root}
        # _stray_pair[g1, g2]: a contact of geometries g1, g2 would be a stray robot
        # contact (a robot body in it, and not the end effector's body on the cube).
        body = np.asarray(self.model.geom_bodyid, dtype=int)
        robot = np.isin(body, list(self._robot_bodies))
        ee_cube = (((body[:, None] == self._ee_body) & (body[None, :] == self.cube_body))
                   | ((body[:, None] == self.cube_body) & (body[None, :] == self._ee_body)))
        self._stray_pair = (robot[:, None] | robot[None, :]) & ~ee_cube
        self._unstable = np.array([int(w) for w in _UNSTABLE])
        self._cube_box = {i for i in range(self.model.ngeom)
                          if self.model.geom_bodyid[i] == self.cube_body
                          and self.model.geom_type[i] == mujoco.mjtGeom.mjGEOM_BOX}
        # _touch_pair[g1, g2]: a robot geometry and the cube's box.
        box = np.zeros(self.model.ngeom, dtype=bool)
        box[list(self._cube_box)] = True
        self._touch_pair = (robot[:, None] & box[None, :]) | (box[:, None] & robot[None, :])
        self._jac_p = np.zeros((3, self.nv))
        self._jac_p2 = np.zeros((3, self.nv))
        self._bias_buffer = np.empty(self.nv)
        # Columns e_i x n_O (i = 0, 1, 2): d n_W / d theta = R_WO [e_i x n_O] for a small
        # rotation theta about cube axis i.
        self._dn_O = np.cross(np.eye(3), self.n_O).T

    def reset(self) -> None:
        """Clears everything a step can inherit from the previous one (time, the
        constraint solver's warm start, warnings), so equal inputs give equal steps."""
        mujoco.mj_resetData(self.model, self.data)
        mujoco.mj_resetData(self.model, self._query)

    def warm_start(self) -> np.ndarray:
        """The constraint solver's warm start of the next step, qacc_warmstart (nv,): the
        last step's accelerations. With it a step's result depends on the steps before
        it: their derivatives by about 1e-6, their states by up to about 1e-9 (contact)."""
        return self.data.qacc_warmstart.copy()

    def set_warm_start(self, w) -> None:
        self.data.qacc_warmstart[:] = w

    # -- state conversions ----------------------------------------------------

    def nominal_state(self) -> np.ndarray:
        return self._x0.copy()

    def to_canonical(self, x: np.ndarray) -> np.ndarray:
        qpos, qvel = x[:self.nq], x[self.nq:]
        quat = qpos[10:14]
        R = quat_to_matrix(quat)
        return np.concatenate([qpos[:7], quat, qpos[7:10], qvel[:7], R @ qvel[10:13],
                               qvel[7:10]])

    def from_canonical(self, xc: np.ndarray) -> np.ndarray:
        xc = np.asarray(xc, dtype=float)
        quat = xc[7:11]
        R = quat_to_matrix(quat)
        qpos = np.concatenate([xc[:7], xc[11:14], quat])
        qvel = np.concatenate([xc[14:21], xc[24:27], R.T @ xc[21:24]])
        return np.concatenate([qpos, qvel])

    def _set(self, d, x):
        d.qpos[:] = x[:self.nq]
        d.qvel[:] = x[self.nq:]

    def _perturbed(self, x, i, eps):
        """x moved by eps along tangent direction i (positions integrated on the manifold)."""
        xp = x.copy()
        if i < self.nv:
            dq = np.zeros(self.nv)
            dq[i] = eps
            qpos = xp[:self.nq].copy()
            mujoco.mj_integratePos(self.model, qpos, dq, 1.0)
            xp[:self.nq] = qpos
        else:
            xp[self.nq + i - self.nv] += eps
        return xp

    # -- kinematics and the control law ---------------------------------------

    def _kinematics(self, d):
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)

    def _gap(self, d):
        return d.site_xpos[self.ee_site] - d.site_xpos[self.obj_site]

    def _normal_W(self, d):
        return d.site_xmat[self.obj_site].reshape(3, 3)[:, 0]

    def _bias(self, d):
        """C_hat = qfrc_bias of the robot's dofs (7,) [N m], from d's kinematics and velocities."""
        mujoco.mj_comVel(self.model, d)
        bias = np.empty(self.nv)
        mujoco.mj_rne(self.model, d, 0, bias)
        return bias[:7]

    def _robot_law(self, d, gamma, bias=None):
        """C_hat - J_E^T n gamma for the robot's dofs (7,), kinematics current; bias: the
        qfrc_bias already computed for d's state (mj_step1's), else computed here."""
        tau = self._bias(d) if bias is None else bias[:7].copy()
        if self.reaction:
            mujoco.mj_jacSite(self.model, d, self._jac_p, None, self.ee_site)
            tau -= self._jac_p[:, :7].T @ (self._normal_W(d) * gamma)
        return tau

    # -- Engine interface -----------------------------------------------------

    def _clear_warnings(self, d) -> None:
        d.warning.number[self._unstable] = 0

    def _diverged(self, d) -> bool:
        """Whether MuJoCo warned of divergence (or a bad control) since the last clear."""
        return bool(d.warning.number[self._unstable].any())

    def _next_state(self, d) -> np.ndarray:
        """d's state after a step; NaN if the step diverged (never a finite state)."""
        x_next = np.concatenate([d.qpos, d.qvel])
        if self._diverged(d) or not np.all(np.isfinite(x_next)):
            x_next[:] = np.nan
        return x_next

    def step(self, x, u, gamma_of_phi, *, derivatives=False) -> StepResult:
        m, d = self.model, self.data
        self._set(d, x)
        if not derivatives:
            return self._plain_step(u, gamma_of_phi)
        self._kinematics(d)
        gap = self._gap(d)
        phi = float(np.linalg.norm(gap))
        gamma = float(gamma_of_phi(phi))
        law = self._robot_law(d, gamma)
        d.ctrl[:7] = np.asarray(u, dtype=float) + law
        d.ctrl[7] = gamma
        mujoco.mj_jacSite(m, d, self._jac_p, None, self.ee_site)
        mujoco.mj_jacSite(m, d, self._jac_p2, None, self.obj_site)
        phi_x = np.zeros(self.ndx)
        if phi > 0:
            phi_x[:self.nv] = gap @ (self._jac_p - self._jac_p2) / phi
        jac_E = self._jac_p[:, :7].copy()
        n_W = self._normal_W(d).copy()
        mujoco.mjd_transitionFD(m, d, TRANSITION_EPS, 0, self._A, self._B, None, None)
        if np.abs(self._A).max() > JUMP_THRESHOLD or np.abs(self._B).max() > JUMP_THRESHOLD:
            self._tame_jumps(m, d)
        Bt = self._B[:, :7]
        G = self._B[:, 7].copy()
        if self.reaction:
            G -= Bt @ (jac_E.T @ n_W)
        out = StepResult(x_next=None, phi=phi, gamma=gamma,
                         A=self._A + Bt @ self._law_jacobian(x, gamma), B=Bt.copy(), G=G,
                         phi_x=phi_x)
        self._clear_warnings(d)
        mujoco.mj_step(m, d)
        out.x_next = self._next_state(d)
        return out

    def _plain_step(self, u, gamma_of_phi) -> StepResult:
        """``step`` without derivatives, d's state set: the law from mj_step1's own
        kinematics and bias (the same functions of the same state as ``_robot_law``'s),
        the torques applied in mj_step2; mj_step1 + mj_step2 is mj_step."""
        m, d = self.model, self.data
        self._clear_warnings(d)
        mujoco.mj_step1(m, d)
        phi = float(np.linalg.norm(self._gap(d)))
        gamma = float(gamma_of_phi(phi))
        d.ctrl[:7] = np.asarray(u, dtype=float) + self._robot_law(d, gamma, bias=d.qfrc_bias)
        d.ctrl[7] = gamma
        mujoco.mj_step2(m, d)
        return StepResult(x_next=self._next_state(d), phi=phi, gamma=gamma)

    def _obs_vector(self, d, x):
        self._set(d, x)
        self._kinematics(d)
        mujoco.mj_comVel(self.model, d)
        gap = self._gap(d)
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(self.model, d, mujoco.mjtObj.mjOBJ_SITE, self.ee_site, vel, 0)
        R = d.xmat[self.cube_body].reshape(3, 3)
        return np.concatenate([[np.linalg.norm(gap)], d.site_xpos[self.ee_site], vel[3:],
                               d.xpos[self.cube_body], rpy_from_matrix(R)])

    def observe(self, x, *, derivatives=False) -> Observation:
        d = self._query
        y = self._obs_vector(d, x)
        obs = Observation(phi=float(y[0]), p_WE=y[1:4], v_WE=y[4:7], p_WO=y[7:10],
                          rpy_WO=y[10:13])
        if derivatives:
            self._observe_derivatives(d, x, y, obs)
        return obs

    def robot_cube_contact(self, x) -> tuple[bool, np.ndarray]:
        """(whether a robot geometry penetrates the cube at x, the robot's contact force
        on the cube (3,) in world [N]), from MuJoCo's constraint solve at x with the
        controls left at zero: the force is not that of a step under eq. 2 (for that,
        ``robot_cube_force`` after the step)."""
        self._set(self._query, x)
        mujoco.mj_forward(self.model, self._query)
        return self.robot_cube_force(self._query)

    def robot_cube_force(self, d=None) -> tuple[bool, np.ndarray]:
        """(whether a robot geometry penetrates the cube, the robot's contact force on
        the cube (3,) in world [N]) in d's contact list and constraint forces (default:
        the engine's data). After ``step``, these are the step's own: its contacts are
        those of the state it started from, its forces those it applied over the step."""
        m, d = self.model, (self.data if d is None else d)
        f_W, f_C = np.zeros(3), np.zeros(6)
        for i, c in enumerate(d.contact[:d.ncon]):
            g = (int(c.geom1), int(c.geom2))
            if not self._touch_pair[g]:  # (within the margin too: its force counts)
                continue
            mujoco.mj_contactForce(m, d, i, f_C)
            # f_C is in the contact frame (rows of c.frame), acting on geom2 from geom1.
            f = c.frame.reshape(3, 3).T @ f_C[:3]
            f_W += f if g[1] in self._cube_box else -f
        return self.touching(d), f_W

    def touching(self, d=None) -> bool:
        """Whether d's contact list (default: the engine's data) holds a robot geometry
        penetrating the cube's box: the one definition of the arm touching the cube in
        MuJoCo (``robot_touches_cube``, ``robot_cube_force`` and the world's executions
        read it)."""
        d = self.data if d is None else d
        n = d.ncon
        if n == 0:
            return False
        g = d.contact.geom[:n]
        return bool(np.any(self._touch_pair[g[:, 0], g[:, 1]] & (d.contact.dist[:n] < 0)))

    def robot_touches_cube(self, x) -> bool:
        """Whether a robot geometry penetrates the cube at x (actual contact): the flag of
        ``robot_cube_contact`` from the collision stage alone (the contacts depend on the
        geometries' poses only; no constraint solve)."""
        m, d = self.model, self._query
        self._set(d, x)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        return self.touching(d)

    def _stray(self, d) -> int:
        """Robot contacts in d's contact list other than end effector on the cube."""
        n = d.ncon
        if n == 0:
            return 0
        c = d.contact
        g = c.geom[:n]
        return int(np.count_nonzero(self._stray_pair[g[:, 0], g[:, 1]] & (c.dist[:n] < 0)))

    def stray_contacts(self, x) -> int:
        d = self._query
        self._set(d, x)
        mujoco.mj_forward(self.model, d)
        return self._stray(d)
