"""Physics engines behind one interface (``Engine``): Drake and MuJoCo."""

from __future__ import annotations

from drake_cito.engines.base import Engine, Observation, StepResult

__all__ = ["Engine", "Observation", "StepResult", "make_engine"]


def make_engine(name: str, task, settings) -> Engine:
    """The engine called ``name`` ("drake" or "mujoco") holding the task's scene.

    The scene is built from the task and settings, which users write: an error the
    engine raises while building it comes back as one ValueError line.
    """
    if name == "drake":
        from drake_cito.engines.drake import DrakeEngine as cls
    elif name == "mujoco":
        from drake_cito.engines.mujoco import MujocoEngine as cls
    else:
        raise ValueError(f"engine must be drake or mujoco, got {name!r}")
    try:
        return cls(task, settings)
    except (RuntimeError, ValueError, TypeError) as e:
        first = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise ValueError(f"building the {name} scene from the task and settings failed: "
                         f"{first}") from None
