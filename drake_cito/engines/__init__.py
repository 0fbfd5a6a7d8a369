"""Physics engines behind one interface (``Engine``): Drake and MuJoCo."""

from __future__ import annotations

from drake_cito.engines.base import Engine, Observation, StepResult

__all__ = ["Engine", "Observation", "StepResult", "make_engine"]


def make_engine(name: str, task, settings) -> Engine:
    """The engine called ``name`` ("drake" or "mujoco") holding the task's scene."""
    if name == "drake":
        from drake_cito.engines.drake import DrakeEngine

        return DrakeEngine(task, settings)
    if name == "mujoco":
        from drake_cito.engines.mujoco import MujocoEngine

        return MujocoEngine(task, settings)
    raise ValueError(f"engine must be drake or mujoco, got {name!r}")
