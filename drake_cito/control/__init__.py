"""Controllers that execute a plan in a world: open loop, or closed loop.

* "mpc": the sampling MPC (``mpc.py``), replanning the plan's torques;
* "push": the sustained push (``push.py``: a carry within reach, a launch beyond it), no
  planner; it ignores the plan;
* "predictive": for a goal within reach (``reach.py``), the push with its target
  corrected by rollouts of the closed loop on the planner model (``predictive.py``).

Every controller implements ``base.Controller``; ``make_controller`` builds one by name.
"""

from drake_cito.control.base import Controller

CONTROLLERS = ("open-loop", "mpc", "push", "predictive")


def make_controller(name: str, *, task, settings, planner_engine: str = "mujoco",
                    seed: int = 0) -> Controller:
    """The controller called `name` (one of CONTROLLERS); planner_engine and seed are the
    MPC's (its planner model, "mujoco" or "drake", and its sampling seed)."""
    if name == "open-loop":
        from drake_cito.control.open_loop import OpenLoop

        return OpenLoop()
    if name == "predictive":
        from drake_cito.control.predictive import PredictiveCarry
        from drake_cito.control.reach import reach
        from drake_cito.errors import InputError

        regime = reach(task=task, settings=settings)
        if not regime.within_reach:
            raise InputError(f"controller predictive needs a goal within reach; this one is "
                             f"a throw ({regime.reason}): use mpc or push")

        return PredictiveCarry(task=task, settings=settings)
    if name == "mpc":
        from drake_cito.control.mpc import PredictiveSampling

        return PredictiveSampling(task=task, settings=settings, planner_engine=planner_engine,
                                  seed=seed)
    if name == "push":
        from drake_cito.control.push import PushController

        return PushController()
    raise ValueError(f"controller must be one of {', '.join(CONTROLLERS)}, got {name!r}")


__all__ = ["CONTROLLERS", "Controller", "make_controller"]
