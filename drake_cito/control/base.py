"""The interface every controller implements (open loop, MPC, a contact-keeping push).

A world executor (``control/world.py``) calls ``reset`` once before an execution and
``control`` at every simulation step (Settings.time_step_s). The world applies

    tau = torque_factor * (u + C_hat(q, v))

with C_hat computed from the arm's true state, and no virtual force. The canonical state
the controller observes is the layout of ``engines/base.py`` (27,); the cube's pose in it
carries the observation noise, the arm's state is exact.
"""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod

import numpy as np


class Controller(ABC):
    """u (7,) N m from the time and the observed state."""

    #: The name ``make_controller`` knows it by.
    name: str = ""

    @abstractmethod
    def reset(self, *, task, settings, plan_u: np.ndarray) -> None:
        """Called once before an execution; plan_u: (N, 7) N m, the plan to follow."""

    @abstractmethod
    def control(self, *, t: float, x_observed: np.ndarray) -> np.ndarray:
        """u (7,) N m at time t [s] from the observed canonical state (27,) (engines/base.py
        layout; the cube's pose carries the observation noise). Called at every simulation
        step (Settings.time_step_s); the world applies tau = torque_factor * (u + C_hat(q, v)),
        no virtual force. A controller that replans at the control period (50 ms) holds u in
        between."""

    def stats(self) -> dict:
        """What the controller measured about itself during the last execution (for the
        MPC: each replan's planning time [s]); empty by default."""
        return {}


def control_index(t: float, control_period_s: float, num_steps: int) -> int:
    """l(t): the control step holding at time t [s] (the last one past the horizon)."""
    return min(int(t / control_period_s + 1e-9), num_steps - 1)


def copy_sharing(obj, memo: dict, shared) -> object:
    """A deep copy of obj, attribute by attribute with ``copy.deepcopy``'s memo, that
    shares with obj the attributes named in `shared` (models, engines and working data a
    controller's every use resets): a controller's ``__deepcopy__``, which a cloned Drake
    Context calls at every step (``drake_system.py``)."""
    for name in shared:
        value = getattr(obj, name, None)
        if value is not None:
            memo[id(value)] = value
    other = object.__new__(type(obj))
    memo[id(obj)] = other
    for key, value in vars(obj).items():
        setattr(other, key, copy.deepcopy(value, memo))
    return other

