"""The feedback-controller interface shared by the world executors."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np


class Controller(ABC):
    """A feedback law that a world engine calls at every simulation step."""

    @abstractmethod
    def reset(self, *, task, settings, plan_u: np.ndarray) -> None:
        """Prepares an execution of the plan u (N, 7) [N m] of ``task`` under ``settings``."""

    @abstractmethod
    def control(self, *, t: float, x_observed: np.ndarray) -> np.ndarray:
        """u (7,) N m from the observed canonical state (27,), called every simulation step;
        the world applies tau = torque_factor * (u + C_hat(q, v)), no virtual force."""
