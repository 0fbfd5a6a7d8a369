"""Any Controller as a Drake LeafSystem, to sit in a Diagram with the plant.

The system reads the plant's state, shows the controller the state with the cube's pose
made noisy, and outputs tau = torque_factor * (u + C_hat(q, v)) for the arm's actuation
input (C_hat = C(q, v) v - tau_g(q) from the true state, as in ``replay.py``), which the
plant clamps at its actuators' effort limits (``task.TORQUE_LIMITS_NM``). The
controller is asked once per simulation step: the output is held for the step, so the
Simulator evaluating the port more than once in a step changes nothing.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem


class ControllerSystem(LeafSystem):
    """Input "state" (the plant's, canonical for this scene); output "tau" (7,) N m."""

    def __init__(self, plant, time_step_s: float):
        super().__init__()
        self._plant = plant
        self._ctx = plant.CreateDefaultContext()
        self._h = float(time_step_s)
        self._state = self.DeclareVectorInputPort("state", plant.num_multibody_states())
        self.DeclareVectorOutputPort("tau", 7, self._calc_tau)
        self.controller = None
        self.noise = None
        self.torque_factor = np.ones(7)
        self._held = (None, None)

    def start(self, *, controller, noise, torque_factor) -> None:
        """Before an execution: the controller (reset already), the observation noise
        (a callable on canonical states) and the per-joint torque factor (7,)."""
        self.controller, self.noise = controller, noise
        self.torque_factor = np.asarray(torque_factor, dtype=float)
        self._held = (None, None)

    def _calc_tau(self, context, output):
        k = int(round(context.get_time() / self._h))
        if self._held[0] != k:
            x = self._state.Eval(context)
            u = self.controller.control(t=k * self._h, x_observed=self.noise(x))
            plant, ctx = self._plant, self._ctx
            plant.SetPositionsAndVelocities(ctx, x)
            bias = plant.CalcBiasTerm(ctx) - plant.CalcGravityGeneralizedForces(ctx)
            self._held = (k, self.torque_factor * (np.asarray(u, dtype=float) + bias[:7]))
        output.SetFromVector(self._held[1])
