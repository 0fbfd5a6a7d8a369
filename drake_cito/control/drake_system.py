"""Any Controller as a Drake LeafSystem, to sit in a Diagram with the plant.

The system reads the plant's state, shows the controller the state with the cube's pose
made noisy, and outputs tau = torque_factor * (u + C_hat(q, v)) for the arm's actuation
input (C_hat = C(q, v) v - tau_g(q) from the true state, as in ``replay.py``), which the
plant clamps at its actuators' effort limits (``task.TORQUE_LIMITS_NM``).

Everything an execution depends on is in the Context, so that a cloned Context runs on
as the original does and a reset one starts over:

- abstract state "controller": the controller object (a clone of the Context deep-copies
  it; so does every update, Drake copying the state it updates);
- abstract state "noise": the observation noise, a callable on canonical states whose
  generator advances with each observation;
- discrete state "u" (nu,) N m: the controller's last answer, held between its steps;
- discrete state "tau" (nu,) N m: the torque applied during the present physics step,
  what the output port "tau" reads;
- numeric parameter "torque_factor" (nu,) [-].

A periodic unrestricted update at the plant's physics step hp (offset 0) stores
tau_j = torque_factor * (u + C_hat(x_j)) from the plant's state x_j at t = j hp; at every
simulation step h = n hp (j a multiple of n) it first asks the controller for u at
t = j hp with the noisy observation of x_j. Drake handles unrestricted updates before
discrete ones at the same time, so the plant's discrete step from j hp reads tau_j, the
torque of its own step's state: the controller is asked once per simulation step, and
the output is constant between physics steps. After ``Simulator.AdvanceTo(j hp)`` the
discrete state holds tau_(j-1), the torque that physics step j - 1 applied (the update
at j hp is still pending).
"""

from __future__ import annotations

import copy

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem


class ControllerSystem(LeafSystem):
    """Input "state" (the plant's, canonical for this scene); output "tau" (nu,) N m, nu
    the plant's actuation input size (module notes for the state)."""

    def __init__(self, plant, *, time_step_s: float, physics_step_s: float):
        """time_step_s: the controller's step h [s]; physics_step_s: the plant's, hp [s],
        which divides h."""
        super().__init__()
        self._plant = plant
        # Working memory for C_hat: every use sets its whole state first (not state).
        self._work = plant.CreateDefaultContext()
        self._h, self._hp = float(time_step_s), float(physics_step_s)
        self._n = int(round(self._h / self._hp))
        nu = plant.get_actuation_input_port().size()
        self._state = self.DeclareVectorInputPort("state", plant.num_multibody_states())
        self._controller = self.DeclareAbstractState(AbstractValue.Make(None))
        self._noise = self.DeclareAbstractState(AbstractValue.Make(None))
        self._u = self.DeclareDiscreteState(nu)
        self._tau = self.DeclareDiscreteState(nu)
        self._factor = self.DeclareNumericParameter(BasicVector(np.ones(nu)))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_sec=self._hp, offset_sec=0.0,
                                                    update=self._update)
        self.DeclareStateOutputPort("tau", self._tau)

    def start(self, context, *, controller, noise, torque_factor) -> None:
        """Sets up an execution in `context` (this system's): copies of the controller
        (reset already) and of the observation noise (a callable on canonical states),
        the per-joint torque factor (nu,) [-] and tau = 0 until the first update. The
        objects given are not changed by what the Context goes through."""
        context.get_mutable_abstract_state(self._controller).set_value(
            copy.deepcopy(controller))
        context.get_mutable_abstract_state(self._noise).set_value(copy.deepcopy(noise))
        context.get_mutable_numeric_parameter(self._factor).SetFromVector(
            np.asarray(torque_factor, dtype=float))
        context.get_mutable_discrete_state(self._u).SetZero()
        context.get_mutable_discrete_state(self._tau).SetZero()

    def controller(self, context):
        """The controller in `context` (this system's), in the state the updates so far
        left it in."""
        return context.get_abstract_state(self._controller).get_value()

    def _update(self, context, state) -> None:
        """tau_j, and u at a simulation step (module notes), into `state`, which holds
        copies of context's state."""
        j = int(round(context.get_time() / self._hp))
        x = self._state.Eval(context)
        held = state.get_mutable_discrete_state(self._u)
        if j % self._n == 0:
            controller = state.get_mutable_abstract_state(self._controller).get_value()
            if controller is None:
                raise RuntimeError("ControllerSystem: start() sets up a Context before it "
                                   "runs")
            noise = state.get_mutable_abstract_state(self._noise).get_value()
            u = controller.control(t=(j // self._n) * self._h, x_observed=noise(x))
            held.SetFromVector(np.asarray(u, dtype=float))
        u = held.CopyToVector()
        plant, ctx = self._plant, self._work
        plant.SetPositionsAndVelocities(ctx, x)
        bias = plant.CalcBiasTerm(ctx) - plant.CalcGravityGeneralizedForces(ctx)
        factor = context.get_numeric_parameter(self._factor).CopyToVector()
        nu = factor.shape[0]  # the actuated joints, the plant's first velocities
        state.get_mutable_discrete_state(self._tau).SetFromVector(
            factor * (u + bias[:nu]))
