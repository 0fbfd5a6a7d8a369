"""The Drake engine: a discrete MultibodyPlant stepped directly, with AutoDiffXd Jacobians.

Each step sets the applied generalized forces of paper eq. 2 on the plant,

    robot rows: u + C_hat(q, v) - J_E^T lambda_c   (reaction optional),
    cube rows:  J_O^T lambda_c,                    lambda_c = gamma n_W,

where C_hat = C(q, v) v - tau_g(q) is the plant's own bias and gravity for the
robot's velocities. Its gravity part cancels the plant's gravity on the arm
exactly, so this plant leaves gravity off the arm and compensates C(q, v) v
only: the same step, a quarter less AutoDiffXd work (the Simulator replay in
``replay.py`` keeps both and checks the equivalence). The arm's actuators give
at most their torque limits (``task.TORQUE_LIMITS_NM``, the plant's effort
limits): where the actuator torque u + C_hat - J_E^T lambda_c of a joint
exceeds its limit, the joint gets the limit (with its sign) plus the gravity
the plant leaves off, tau_g(q), as MuJoCo's actuator force range and the
Simulator's plant clamp it; such an entry's derivatives are tau_g's alone, none
with respect to u or what C_hat and lambda_c depend on. J_E and J_O are the
translational Jacobians of the two contact candidates and n_W the cube face's
inward normal. The step itself is
the plant's discrete update (``CalcForcedDiscreteVariableUpdate``), with its
own contacts and friction. For derivatives the same computation runs on the
AutoDiffXd-converted Diagram, seeded with x (the plant's 27 states), u (7) and
gamma (1).
"""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.math import RollPitchYaw_
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder

from drake_cito.engines.base import CANONICAL_SIZE, NQ_ROBOT, Engine, Observation, StepResult
from drake_cito.engines.drake_scene import add_scene, effort_limits
from drake_cito.settings import Settings
from drake_cito.task import Task


class _Side:
    """One scalar type's diagram, context and handles (double or AutoDiffXd)."""

    def __init__(self, diagram, plant_name, task: Task, robot, cube):
        self.diagram = diagram
        self.plant = diagram.GetSubsystemByName(plant_name)
        self.context = diagram.CreateDefaultContext()
        self.plant_context = self.plant.GetMyMutableContextFromRoot(self.context)
        self.discrete = diagram.AllocateDiscreteVariables()
        self.world = self.plant.world_frame()
        self.ee_frame = self.plant.GetFrameByName(task.ee_candidate.frame, robot)
        self.obj_frame = self.plant.GetFrameByName(task.object_candidate.frame, cube)
        self.cube_body = self.plant.GetBodyByName("cube", cube)
        self.p_EC = np.asarray(task.ee_candidate.p_FC, dtype=float).reshape(3, 1)
        self.p_OC = np.asarray(task.object_candidate.p_FC, dtype=float).reshape(3, 1)
        self.force_port = self.plant.get_applied_generalized_force_input_port()
        self.plant.get_actuation_input_port().FixValue(
            self.plant_context, np.zeros(self.plant.num_actuators()))


class DrakeEngine(Engine):
    """The scene of one task in Drake."""

    name = "drake"
    execute_cost = 6.0  # about 25-30 ms an execute

    def __init__(self, task: Task, settings: Settings):
        builder = DiagramBuilder()
        scene = add_scene(builder, task, settings, robot_gravity=False)
        diagram = builder.Build()
        plant = scene.plant
        self.scene = scene
        self._touch = RobotOnCube(scene)
        self.time_step = settings.time_step_s
        self.reaction = settings.apply_reaction_on_robot
        self.n_O = np.asarray(task.object_normal_O, dtype=float)
        self._double = _Side(diagram, plant.get_name(), task, scene.robot, scene.cube)
        self._ad = _Side(diagram.ToAutoDiffXd(), plant.get_name(), task, scene.robot, scene.cube)
        self.robot_v = np.array([plant.GetJointByName(f"right_j{i}").velocity_start()
                                 for i in range(NQ_ROBOT)])
        if not np.array_equal(self.robot_v, np.arange(NQ_ROBOT)):
            raise RuntimeError("expected the robot's velocities first in the plant")
        #: The arm's torque limits (NQ_ROBOT,) [N m], from the plant's actuators.
        self.torque_limits = effort_limits(plant, scene.robot)
        # m_arm g (3,) [N], for tau_g = J_com^T m_arm g: the gravity the plant leaves off
        # the arm.
        self._arm = [scene.robot]
        self._arm_weight_W = (plant.CalcTotalMass(plant.CreateDefaultContext(), self._arm)
                              * np.asarray(plant.gravity_field().gravity_vector(), dtype=float))
        # The plant's state is the canonical one (base.py); its sizes come from the plant.
        self.nx = self.ndx = plant.num_multibody_states()
        self._nq = plant.num_positions()
        if self.nx != CANONICAL_SIZE:
            raise RuntimeError(f"expected {CANONICAL_SIZE} plant states, got {self.nx}")
        self._nseed = self.nx + NQ_ROBOT + 1  # x, u, gamma
        x0 = plant.GetPositionsAndVelocities(plant.CreateDefaultContext())
        x0[:NQ_ROBOT] = task.q0()
        self._x0 = x0

    # -- Engine interface ---------------------------------------------------

    def nominal_state(self) -> np.ndarray:
        return self._x0.copy()

    def to_canonical(self, x: np.ndarray) -> np.ndarray:
        return np.array(x, dtype=float)

    def from_canonical(self, xc: np.ndarray) -> np.ndarray:
        return np.array(xc, dtype=float)

    def step(self, x, u, gamma_of_phi, *, derivatives=False) -> StepResult:
        s = self._double
        s.plant.SetPositionsAndVelocities(s.plant_context, x)  # _clipped reads it
        if not derivatives:
            phi = float(np.linalg.norm(self._candidate_gap(s)))
            gamma = float(gamma_of_phi(phi))
            f = self._generalized_forces(s, np.asarray(u, dtype=float), gamma)
            s.force_port.FixValue(s.plant_context, f)
            s.diagram.CalcForcedDiscreteVariableUpdate(s.context, s.discrete)
            return StepResult(x_next=s.discrete.get_vector().CopyToVector(), phi=phi,
                              gamma=gamma)
        s, nx, nseed = self._ad, self.nx, self._nseed
        x_ad = InitializeAutoDiff(np.asarray(x, dtype=float), nseed, 0)[:, 0]
        u_ad = InitializeAutoDiff(np.asarray(u, dtype=float), nseed, nx)[:, 0]
        s.plant.SetPositionsAndVelocities(s.plant_context, x_ad)
        d = self._candidate_gap(s)
        phi_ad = _norm(d)
        phi = phi_ad.value()
        gamma = float(gamma_of_phi(phi))
        e = np.zeros(nseed)
        e[nseed - 1] = 1.0
        f = self._generalized_forces(s, u_ad, AutoDiffXd(gamma, e))
        s.force_port.FixValue(s.plant_context, f)
        s.diagram.CalcForcedDiscreteVariableUpdate(s.context, s.discrete)
        xn = s.discrete.get_vector().CopyToVector()
        J = ExtractGradient(xn)
        return StepResult(x_next=ExtractValue(xn)[:, 0], phi=phi, gamma=gamma,
                          A=J[:, :nx], B=J[:, nx:nx + NQ_ROBOT], G=J[:, nseed - 1],
                          phi_x=phi_ad.derivatives()[:nx])

    def _no_force_step(self, x, u) -> np.ndarray:
        """``step`` with gamma = 0 written out for ``Engine.execute``: the generalized
        forces are u + C_hat on the robot's rows and zero on the cube's (the virtual
        force's Jacobian terms vanish), so neither the candidates' distance nor their
        Jacobians are evaluated; the same numbers as ``step``."""
        s = self._double
        plant, ctx = s.plant, s.plant_context
        plant.SetPositionsAndVelocities(ctx, x)
        f = np.zeros(plant.num_velocities())
        f[:NQ_ROBOT] = u + plant.CalcBiasTerm(ctx)[:NQ_ROBOT]
        s.force_port.FixValue(ctx, self._clipped(s, f))
        s.diagram.CalcForcedDiscreteVariableUpdate(s.context, s.discrete)
        return s.discrete.get_vector().CopyToVector()

    def observe(self, x, *, derivatives=False) -> Observation:
        s = self._ad if derivatives else self._double
        xx = InitializeAutoDiff(np.asarray(x, dtype=float), self.nx, 0)[:, 0] \
            if derivatives else np.asarray(x, dtype=float)
        s.plant.SetPositionsAndVelocities(s.plant_context, xx)
        d = self._candidate_gap(s)
        p_WE = s.plant.CalcPointsPositions(s.plant_context, s.ee_frame, s.p_EC, s.world)[:, 0]
        J_E = s.plant.CalcJacobianTranslationalVelocity(
            s.plant_context, JacobianWrtVariable.kV, s.ee_frame, s.p_EC, s.world, s.world)
        v_WE = J_E @ xx[self._nq:]
        X_WO = s.plant.EvalBodyPoseInWorld(s.plant_context, s.cube_body)
        p_WO = X_WO.translation()
        if not derivatives:
            rpy = RollPitchYaw_[float](X_WO.rotation()).vector()
            return Observation(phi=float(np.linalg.norm(d)), p_WE=p_WE, v_WE=v_WE,
                               p_WO=np.array(p_WO), rpy_WO=np.array(rpy))
        rpy = RollPitchYaw_[AutoDiffXd](X_WO.rotation()).vector()
        phi_ad = _norm(d)
        return Observation(
            phi=phi_ad.value(), p_WE=ExtractValue(p_WE)[:, 0], v_WE=ExtractValue(v_WE)[:, 0],
            p_WO=ExtractValue(p_WO)[:, 0], rpy_WO=ExtractValue(rpy)[:, 0],
            phi_x=phi_ad.derivatives(), v_WE_x=ExtractGradient(v_WE),
            p_WO_x=ExtractGradient(p_WO), rpy_WO_x=ExtractGradient(rpy))

    # -- the control law -----------------------------------------------------

    def _candidate_gap(self, s: _Side):
        """p_WE - p_WC, the vector between the two candidates (3,) [m]."""
        p_WE = s.plant.CalcPointsPositions(s.plant_context, s.ee_frame, s.p_EC, s.world)
        p_WC = s.plant.CalcPointsPositions(s.plant_context, s.obj_frame, s.p_OC, s.world)
        return (p_WE - p_WC)[:, 0]

    def _generalized_forces(self, s: _Side, u, gamma):
        """Applied generalized forces of paper eq. 2, shape (plant.num_velocities(),)."""
        plant, ctx = s.plant, s.plant_context
        bias = plant.CalcBiasTerm(ctx)  # gravity is off for the arm, see the module notes
        R_WO = plant.EvalBodyPoseInWorld(ctx, s.cube_body).rotation()
        lam_W = R_WO.multiply(self.n_O) * gamma
        J_O = plant.CalcJacobianTranslationalVelocity(
            ctx, JacobianWrtVariable.kV, s.obj_frame, s.p_OC, s.world, s.world)
        f = J_O.T @ lam_W
        if self.reaction:
            J_E = plant.CalcJacobianTranslationalVelocity(
                ctx, JacobianWrtVariable.kV, s.ee_frame, s.p_EC, s.world, s.world)
            f = f - J_E.T @ lam_W
        f[:NQ_ROBOT] = f[:NQ_ROBOT] + u + bias[:NQ_ROBOT]
        return self._clipped(s, f)

    def _clipped(self, s: _Side, f):
        """f (plant.num_velocities(),) of s's scalar type with each arm joint's actuator
        torque f_j - tau_g,j (= u + C_hat - J_E^T lambda_c) clipped at its limit: there f_j
        = tau_g,j +- limit_j, whose derivatives are tau_g's alone; f itself (the same
        numbers) where no joint exceeds its limit. The double side must hold s's state:
        the test is made in double."""
        double = s is self._double
        tau_g = self._arm_gravity(self._double)
        motor = (f[:NQ_ROBOT] if double else np.array([v.value() for v in f[:NQ_ROBOT]])) - tau_g
        over = np.abs(motor) > self.torque_limits
        if not over.any():
            return f
        if not double:
            tau_g = self._arm_gravity(s)  # with its derivatives
        f = f.copy()
        f[:NQ_ROBOT][over] = tau_g[over] + np.copysign(self.torque_limits, motor)[over]
        return f

    def _arm_gravity(self, s: _Side):
        """tau_g(q) (NQ_ROBOT,) [N m] of s's scalar type: the generalized gravity force on
        the arm's joints, J_com^T m_arm g (this plant leaves it off the arm; the plant's own
        gravity forces on a scene with it on, to 1e-14 N m)."""
        J = s.plant.CalcJacobianCenterOfMassTranslationalVelocity(
            s.plant_context, self._arm, JacobianWrtVariable.kV, s.world, s.world)
        return J[:, :NQ_ROBOT].T @ self._arm_weight_W

    def stray_contacts(self, x) -> int:
        ee = self._double.ee_frame.body().name()
        return sum(1 for a, b in self.robot_contacts(x) if (a, b) != (ee, "cube"))

    def robot_touches_cube(self, x) -> bool:
        """Whether a robot geometry penetrates the cube at x (actual contact): a
        penetrating pair that is ``RobotOnCube``'s."""
        return any(self._touch.pair(a.index(), b.index()) for a, b in self._penetrations(x))

    def robot_contacts(self, x) -> list[tuple[str, str]]:
        """Robot geometry contacts at x, as (robot body, other body) names."""
        robot_bodies = {int(b) for b in self._double.plant.GetBodyIndices(self.scene.robot)}
        found = []
        for a, b in self._penetrations(x):
            if int(b.index()) in robot_bodies:
                a, b = b, a
            if int(a.index()) in robot_bodies:
                found.append((a.name(), b.name()))
        return found

    def _penetrations(self, x) -> list:
        """The (body A, body B) of each penetrating geometry pair at x."""
        s = self._double
        s.plant.SetPositionsAndVelocities(s.plant_context, x)
        query = s.plant.get_geometry_query_input_port().Eval(s.plant_context)
        inspector = query.inspector()
        return [(s.plant.GetBodyFromFrameId(inspector.GetFrameId(pair.id_A)),
                 s.plant.GetBodyFromFrameId(inspector.GetFrameId(pair.id_B)))
                for pair in query.ComputePointPairPenetration()]


class RobotOnCube:
    """The one definition of the arm touching the cube in a Drake scene (``add_scene``'s
    DrakeScene): a contact pair of a robot body and the cube's body. The engine reads it
    at a state (``DrakeEngine.robot_touches_cube``: the geometries' penetrations), the
    Simulator's worlds and replays in their plant's contact results."""

    def __init__(self, scene):
        plant = scene.plant
        self.robot = {int(b) for b in plant.GetBodyIndices(scene.robot)}
        #: The cube's body index.
        self.cube = int(plant.GetBodyByName("cube", scene.cube).index())

    def pair(self, a, b) -> bool:
        """Whether bodies a and b (BodyIndex or int) are a robot body and the cube."""
        a, b = int(a), int(b)
        return (a == self.cube and b in self.robot) or (b == self.cube and a in self.robot)

    def touching(self, results) -> bool:
        """Whether a plant's ContactResults hold a point pair of a robot body and the
        cube."""
        return any(self.pair(info.bodyA_index(), info.bodyB_index())
                   for info in map(results.point_pair_contact_info,
                                   range(results.num_point_pair_contacts())))


def _norm(d):
    """Euclidean norm of an AutoDiffXd 3-vector (zero gradient at zero)."""
    sq = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
    if sq.value() <= 0.0:
        return AutoDiffXd(0.0, np.zeros(sq.derivatives().size))
    return sq.sqrt() if hasattr(sq, "sqrt") else np.sqrt(sq)
