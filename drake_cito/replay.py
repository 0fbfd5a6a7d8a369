"""Replaying solved controls: a Drake Simulator with a controller LeafSystem, and MuJoCo.

The controller implements paper eq. 2 from the plant's state at every step:
its "tau" output (7) drives the arm's actuation input with
u_l + C_hat - J_E^T lambda_c, and its "virtual_force" output applies
lambda_c = gamma n_W to the cube at its candidate through the plant's
externally-applied spatial force input. It shares no code path with the
optimizer's engine (which writes generalized forces), so the replay checks it.
The plant clamps the arm's torque at its actuators' effort limits
(``task.TORQUE_LIMITS_NM``), as MuJoCo's joint force ranges do; each replay counts
the simulation steps in which it clipped a joint (clipped_steps).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from drake_cito.contact import make_contact_model
from drake_cito.engines.base import CANONICAL_SIZE
from drake_cito.engines.drake import RobotOnCube
from drake_cito.engines.drake_scene import add_scene, effort_limits, torque_clipped


class VirtualForceController(LeafSystem):
    """tau = u_l + C_hat(q, v) - J_E^T lambda_c and lambda_c on the cube, from the state."""

    def __init__(self, plant, task, settings, u: np.ndarray, p: np.ndarray | None,
                 contact=None):
        super().__init__()
        self._plant = plant
        self._ctx = plant.CreateDefaultContext()
        self._u = np.asarray(u, dtype=float)
        self._p = p
        self._tc = task.control_period_s
        self._contact = make_contact_model(task) if contact is None else contact
        self._reaction = settings.apply_reaction_on_robot
        self._n_O = np.asarray(task.object_normal_O, dtype=float)
        self._ee = plant.GetFrameByName(task.ee_candidate.frame)
        self._obj = plant.GetFrameByName(task.object_candidate.frame)
        self._cube = plant.GetBodyByName("cube")
        self._p_EC = np.asarray(task.ee_candidate.p_FC, dtype=float)
        self._p_OC = np.asarray(task.object_candidate.p_FC, dtype=float)
        self._state = self.DeclareVectorInputPort("state", plant.num_multibody_states())
        self.DeclareVectorOutputPort("tau", 7, self._calc_tau)
        self.DeclareAbstractOutputPort(
            "virtual_force", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_force)

    def _step_index(self, t: float) -> int:
        return min(int(t / self._tc + 1e-9), self._u.shape[0] - 1)

    def _gamma(self, context):
        x = self._state.Eval(context)
        self._plant.SetPositionsAndVelocities(self._ctx, x)
        world = self._plant.world_frame()
        p_WE = self._plant.CalcPointsPositions(self._ctx, self._ee, self._p_EC, world)[:, 0]
        p_WC = self._plant.CalcPointsPositions(self._ctx, self._obj, self._p_OC, world)[:, 0]
        l = self._step_index(context.get_time())
        param = self._p[l] if self._p is not None else 0.0
        gamma = self._contact.gamma(float(np.linalg.norm(p_WE - p_WC)), param)[0]
        n_W = self._plant.EvalBodyPoseInWorld(self._ctx, self._cube).rotation().multiply(self._n_O)
        return gamma, n_W, l

    def _calc_tau(self, context, output):
        gamma, n_W, l = self._gamma(context)
        plant, ctx = self._plant, self._ctx
        bias = plant.CalcBiasTerm(ctx) - plant.CalcGravityGeneralizedForces(ctx)
        tau = self._u[l] + bias[:7]
        if self._reaction:
            J_E = plant.CalcJacobianTranslationalVelocity(
                ctx, JacobianWrtVariable.kV, self._ee, self._p_EC, plant.world_frame(),
                plant.world_frame())
            tau = tau - J_E[:, :7].T @ (gamma * n_W)
        output.SetFromVector(tau)

    def _calc_force(self, context, output):
        gamma, n_W, _ = self._gamma(context)
        f = ExternallyAppliedSpatialForce()
        f.body_index = self._cube.index()
        f.p_BoBq_B = self._p_OC
        f.F_Bq_W = SpatialForce(np.zeros(3), gamma * n_W)
        output.set_value([f])


def drake_replay(task, settings, u, p, x0: np.ndarray, *, contact=None) -> dict:
    """Simulates the controls in a Drake Simulator from canonical state x0 (27,).

    contact: the contact model giving the virtual force (default: the task's;
    ``NoForce()`` executes the plan as a robot would, tau = u + C_hat).

    Returns t (K+1,) s, x (K+1, 27) canonical states, contact_time_s (the time k h of
    the first state k at which a robot geometry touches the cube, None if never), and
    per simulation step k = 0 ... K-1 the robot-on-cube contact force
    contact_force_W (K, 3) N that step applies (from state k to state k + 1: the plant's
    contact results at state k; its impulse is h contact_force_W[k]) and its mean point
    contact_point_W (K, 3) m (NaN without contact), and clipped_steps: the number of
    steps whose arm torque exceeded a joint's limit, which the plant clipped.
    ``mujoco_replay`` uses the same rows and count.
    """
    builder = DiagramBuilder()
    scene = add_scene(builder, task, settings)
    plant = scene.plant
    ctrl = builder.AddSystem(VirtualForceController(plant, task, settings, u, p, contact))
    builder.Connect(plant.get_state_output_port(), ctrl.get_input_port(0))
    builder.Connect(ctrl.GetOutputPort("tau"), plant.get_actuation_input_port())
    builder.Connect(ctrl.GetOutputPort("virtual_force"),
                    plant.get_applied_spatial_force_input_port())
    diagram = builder.Build()
    sim = Simulator(diagram)
    context = sim.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositionsAndVelocities(plant_context, x0)
    h = settings.time_step_s
    K = int(round(task.horizon_s / h))
    xs = np.empty((K + 1, CANONICAL_SIZE))
    xs[0] = x0
    touch = RobotOnCube(scene)
    limits = effort_limits(plant, scene.robot)
    tau_port, ctrl_context = ctrl.GetOutputPort("tau"), ctrl.GetMyContextFromRoot(context)
    clipped_steps = 0
    contact_time = None
    force = np.zeros((K, 3))   # robot-on-cube contact force, world [N]
    point = np.full((K, 3), np.nan)  # where it acts (mean contact point) [m]
    sim.Initialize()
    for k in range(1, K + 1):
        # State k - 1: the contact results of the step from it to state k.
        results = plant.get_contact_results_output_port().Eval(plant_context)
        pts = []
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            if touch.pair(info.bodyA_index(), info.bodyB_index()):
                # contact_force() acts on body B; make it the force on the cube.
                on_cube = int(info.bodyB_index()) == touch.cube
                f = info.contact_force() if on_cube else -info.contact_force()
                force[k - 1] += f
                pts.append(info.contact_point())
        if pts:
            point[k - 1] = np.mean(pts, axis=0)
            if contact_time is None:
                contact_time = (k - 1) * h
        # The torque the step applies (the port's value at state k - 1, which the step
        # reads), before the plant clamps it.
        clipped_steps += torque_clipped(tau_port.Eval(ctrl_context), limits)
        sim.AdvanceTo(k * h)
        xs[k] = plant.GetPositionsAndVelocities(plant_context)
    return {"t": np.arange(K + 1) * h, "x": xs, "contact_time_s": contact_time,
            "contact_force_W": force, "contact_point_W": point,
            "clipped_steps": clipped_steps}


def mujoco_replay(task, settings, u, p, x0: np.ndarray, *, contact=None) -> dict:
    """The same controls in MuJoCo from canonical state x0 (27,), the control law
    computed from MuJoCo's own state (contact as for ``drake_replay``), stepped as
    ``rollout`` steps it. Returns t (K+1,) s, x (K+1, 27) canonical states,
    contact_time_s and contact_force_W (K, 3) N with the rows of ``drake_replay``: row
    k is the force step k applies (from state k to state k + 1), read from that step's
    own contact list and constraint forces (``MujocoEngine.robot_cube_force``); NaN
    from a diverged step on; clipped_steps as for ``drake_replay`` (the steps before a
    diverged one)."""
    from drake_cito.engines.mujoco import MujocoEngine
    from drake_cito.engines.mujoco_scene import clipped, torque_limits

    engine = MujocoEngine(task, settings)
    contact = make_contact_model(task) if contact is None else contact
    spc = settings.steps_per_control(task.control_period_s)
    u = np.asarray(u, dtype=float)
    h = settings.time_step_s
    K = u.shape[0] * spc
    xs = np.full((K + 1, CANONICAL_SIZE), np.nan)
    xs[0] = x0
    force = np.full((K, 3), np.nan)
    contact_time = None
    limits, clipped_steps = torque_limits(engine.model), 0
    engine.reset()
    x = engine.from_canonical(x0)
    for k in range(K):
        l = k // spc
        param = p[l] if contact.has_parameter else 0.0
        res = engine.step(x, u[l], lambda phi: contact.gamma(phi, param)[0])
        if not np.all(np.isfinite(res.x_next)):
            break
        clipped_steps += clipped(engine.data, limits)
        touching, force[k] = engine.robot_cube_force()
        if touching and contact_time is None:
            contact_time = k * h
        x = res.x_next
        xs[k + 1] = engine.to_canonical(x)
    return {"t": np.arange(K + 1) * h, "x": xs, "contact_time_s": contact_time,
            "contact_force_W": force, "clipped_steps": clipped_steps}
