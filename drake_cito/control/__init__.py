"""Controllers that execute a plan in a world: open loop, or closed loop (the MPC, or the
sustained push of ``push.py``, which ignores the plan).

Every controller implements ``base.Controller``; ``make_controller`` builds one by name.
"""

from drake_cito.control.base import Controller

CONTROLLERS = ("open-loop", "mpc", "push")


def make_controller(name: str, *, task, settings, planner_engine: str = "mujoco",
                    seed: int = 0) -> Controller:
    """The controller called `name` (one of CONTROLLERS); planner_engine and seed are the
    MPC's (its planner model, "mujoco" or "drake", and its sampling seed)."""
    if name == "open-loop":
        from drake_cito.control.open_loop import OpenLoop

        return OpenLoop()
    if name == "mpc":
        from drake_cito.control.mpc import PredictiveSampling

        return PredictiveSampling(task=task, settings=settings, planner_engine=planner_engine,
                                  seed=seed)
    if name == "push":
        from drake_cito.control.push import PushController

        return PushController()
    raise ValueError(f"controller must be one of {', '.join(CONTROLLERS)}, got {name!r}")


__all__ = ["CONTROLLERS", "Controller", "make_controller"]
