"""Open loop: the plan's torques, whatever the world does."""

from __future__ import annotations

import numpy as np

from drake_cito.control.base import Controller, control_index


class OpenLoop(Controller):
    """u(t) = plan_u[l(t)], l(t) the control step holding at t."""

    name = "open-loop"

    def reset(self, *, task, settings, plan_u: np.ndarray) -> None:
        plan_u = np.asarray(plan_u, dtype=float)
        if plan_u.shape != (task.num_control_steps, 7):
            raise ValueError(f"plan_u must have shape ({task.num_control_steps}, 7), "
                             f"got {plan_u.shape}")
        self._u, self._tc = plan_u, task.control_period_s

    def control(self, *, t: float, x_observed: np.ndarray) -> np.ndarray:
        return self._u[control_index(t, self._tc, self._u.shape[0])]
