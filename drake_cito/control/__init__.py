"""Controllers that execute a plan in a world: open loop, or closed loop.

* "mpc": the default closed loop. For a goal within reach (``reach.py``) the
  contact-implicit MPC (``contact_mpc.py``: the program re-solved by DDP from each
  observed state, warm-started from the sustained push); for a throw the sampling MPC;
* "sampling": the sampling MPC (``mpc.py``), replanning the plan's torques, for any goal;
* "push": the sustained push (``push.py``: a carry within reach, a launch beyond it), no
  planner; it ignores the plan.

Every controller implements ``base.Controller``; ``make_controller`` builds one by name.
"""

from drake_cito.control.base import Controller

CONTROLLERS = ("open-loop", "mpc", "sampling", "push")


def make_controller(name: str, *, task, settings, planner_engine: str = "mujoco",
                    seed: int = 0) -> Controller:
    """The controller called `name` (one of CONTROLLERS); planner_engine and seed are the
    sampling MPC's (its planner model, "mujoco" or "drake", and its sampling seed; the
    contact-implicit MPC plans on MuJoCo)."""
    if name == "open-loop":
        from drake_cito.control.open_loop import OpenLoop

        return OpenLoop()
    if name == "mpc":
        from drake_cito.control.reach import reach

        if reach(task=task, settings=settings).within_reach:
            from drake_cito.control.contact_mpc import ContactImplicitMpc

            return ContactImplicitMpc(task=task, settings=settings)
        name = "sampling"
    if name == "sampling":
        from drake_cito.control.mpc import PredictiveSampling

        return PredictiveSampling(task=task, settings=settings, planner_engine=planner_engine,
                                  seed=seed)
    if name == "push":
        from drake_cito.control.push import PushController

        return PushController()
    raise ValueError(f"controller must be one of {', '.join(CONTROLLERS)}, got {name!r}")


__all__ = ["CONTROLLERS", "Controller", "make_controller"]
