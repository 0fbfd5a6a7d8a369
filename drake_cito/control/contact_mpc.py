"""Contact-implicit MPC: the project's program re-solved by DDP in the loop.

For a goal within reach (``reach.py``), at every control step l (Task.control_period_s)
the controller solves the paper's program over the control steps l ... N - 1 left to the
horizon (t = 1 s) from the observed state, on the planner model (MuJoCo's nominal scene),
by DDP (``solvers/program_ddp.py``, ``solvers/receding.py``):

    min  E(x_N) + c_i      subject to MuJoCo's dynamics, |u| <= the torque limits,

E and c_i the task cost (``cost.TaskCost``), with the virtual force off: the plate acts
through MuJoCo's own contacts, which can push sideways and turn the cube, where the
paper's virtual force acts only along one face's normal at its centre.

The planner steps finer than the simulation: n = Settings.planner_substeps() steps of at
most planner_time_step_s per simulation step, since at the plan's own step its contact
bats the cube ahead of the plate as the worlds' did at that step. Its rollouts (the
predictions, the cost, the line search) take every planner step; its derivative pass
linearizes the first planner step of each simulation step and lets that Jacobian stand
for all n (``rollout.linearize_steps``' stride), which cuts a replan's time by about 40 %
at n = 2.
The plan is followed between replans at the simulation step with its DDP gains (the
inner loop):

    u = tau_max * clip(w_0 + K_0 (x - x_ref), -1, 1)

x_ref the plan's own predicted state at that simulation step, x the state the
controller estimates, in the planner's coordinates: the observed one with the cube's x, y
and yaw through ``estimation.PoseFilter`` (time constant the control period), since the
replans and the gains would otherwise chase the observation noise.

The first replan is warm-started from a reference that keeps contact: the sustained
push's closed loop (``push.py``, the carry) rolled out on the planner from the observed
state, its torques averaged over each control step. It runs FIRST_ITERATIONS iterations;
every later replan ITERATIONS, warm-started from the last plan's remaining steps. The
iteration counts are fixed, never a wall-clock budget, so the same inputs give the same
execution. A throw (the goal beyond reach) is not this controller's: ``make_controller``
gives the sampling MPC there.

Measured in docs/robustness.md ("Contact-implicit MPC"), variants in docs/alternatives.md
(more iterations per replan did worse; a planner at the plan's step, or one that
linearizes every planner step, too slow or worse).
"""

from __future__ import annotations

import copy
import dataclasses
import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from drake_cito.contact import NoForce
from drake_cito.control.base import Controller, control_index, copy_sharing
from drake_cito.control.estimation import PoseFilter
from drake_cito.control.push import PushController
from drake_cito.cost import TaskCost
from drake_cito.program import Stats
from drake_cito.solvers.program_ddp import ProgramDdp
from drake_cito.solvers.receding import RecedingHorizon

#: DDP iterations of the first replan (from the push's torques) and of each later one.
#: A later replan costs a rollout, a derivative pass and one to seven rollouts of the
#: steps left (times in docs/benchmarks.md); more iterations did worse in the perturbed
#: worlds (docs/alternatives.md, "The contact-implicit MPC").
FIRST_ITERATIONS, ITERATIONS = 10, 1


@dataclass
class Window:
    """The program over the control steps left, as ``ProgramDdp`` reads a Problem."""

    engine: object          # the planner (MujocoEngine)
    task_cost: TaskCost     # the task's cost
    N: int                  # control steps left [-]
    spc: int                # planner steps per control step [-]
    contact: NoForce = field(default_factory=NoForce)  # the virtual force off
    pool: object = None     # no worker pool: a replan runs in the controller's thread
    progress: object = None  # no progress lines
    stats: Stats = field(default_factory=Stats)
    _t0: float = field(default_factory=time.perf_counter)


class ContactImplicitMpc(Controller):
    """DDP on the program in the loop, for a goal within reach (module notes)."""

    name = "mpc"

    def __init__(self, *, task, settings):
        from drake_cito.engines.mujoco import MujocoEngine

        # The planner steps settings.planner_substeps() times per simulation step.
        self.planner = MujocoEngine(task, dataclasses.replace(
            settings, time_step_s=settings.planner_step_s()))
        self.push = PushController()
        self.task_cost = TaskCost(task)

    def __deepcopy__(self, memo):
        """A copy in the same state sharing the planner (every rollout resets its working
        data); the push shares its model by its own ``__deepcopy__``."""
        return copy_sharing(self, memo, ("planner", "task_cost"))

    def reset(self, *, task, settings, plan_u: np.ndarray) -> None:
        self.push.reset(task=task, settings=settings, plan_u=plan_u)
        if not self.push.within_reach:
            raise ValueError("the contact-implicit MPC needs a goal within reach "
                             "(control/reach.py); a throw is the sampling MPC's")
        self.N, self.tc = task.num_control_steps, task.control_period_s
        # h, m: the simulation step [s] (the inner loop's) and its steps per control step;
        # n: planner steps per simulation step, so n m per control step.
        self.h, self.m = settings.time_step_s, settings.steps_per_control(task.control_period_s)
        self.n = settings.planner_substeps()
        if abs(self.n * self.planner.time_step - self.h) > 1e-12 * self.h:
            raise ValueError("reset with settings whose planner step is not the one the "
                             "MPC was built with")
        self.horizon = RecedingHorizon(first_iterations=FIRST_ITERATIONS,
                                       iterations=ITERATIONS)
        # The cube's pose filtered with the control period as time constant.
        self.filter = PoseFilter(time_step_s=self.h, fraction=1.0 / self.m)
        self._planned = -1
        self.ref = None          # the plan's states over its first control step (n m + 1, nx)
        self.limits = None       # (lo, hi) of the scaled controls; the torque scale (7,)
        self.planning_time_s: list[float] = []
        self.iterations: list[int] = []

    def control(self, *, t: float, x_observed: np.ndarray) -> np.ndarray:
        l = control_index(t, self.tc, self.N)
        x_estimated = self.filter.update(x_observed)
        x = self.planner.from_canonical(x_estimated)
        if l != self._planned:
            self._planned = l
            t0 = time.perf_counter()
            self._replan(l, x_estimated, x)
            self.planning_time_s.append(time.perf_counter() - t0)
        k = min(int(round(t / self.h)) - l * self.m, self.m)
        lo, hi, scale = self.limits
        w = self.horizon.feedback(self.difference, x, self.ref[k * self.n], lo, hi)
        return w[:7] * scale

    def _replan(self, l: int, x_observed: np.ndarray, x: np.ndarray) -> None:
        """The plan from the observed state over the control steps l ... N - 1."""
        adapter = ProgramDdp(Window(engine=self.planner, task_cost=self.task_cost,
                                    N=self.N - l, spc=self.n * self.m), x0=x,
                             stride=self.n)
        warm = None
        if self.horizon.w is None:
            warm = adapter.scaled(self.push_torques(t=l * self.tc, x_observed=x_observed),
                                  None)
        plan = self.horizon.replan(adapter.ddp_problem, warm=warm)
        self.iterations.append(plan.iterations)
        # (a start that diverged: no prediction, the plan's controls held without gains)
        rows = self.n * self.m + 1
        self.ref = (plan.trajectory.data[0][:rows] if plan.trajectory is not None
                    else np.tile(x, (rows, 1)))
        p = adapter.ddp_problem
        self.limits, self.difference = (p.lo, p.hi, adapter.scale), p.difference

    def push_torques(self, *, t: float, x_observed: np.ndarray) -> np.ndarray:
        """The torques u (N - l, 7) N m of the push's closed loop rolled out on the
        planner from the observed canonical state (27,) at time t [s] (the start of
        control step l) to the horizon, averaged over each control step. The push acts
        every simulation step, its u held over the planner's n steps (as in a world)."""
        e, push = self.planner, copy.deepcopy(self.push)
        m, d = e.model, e.data
        mujoco.mj_resetData(m, d)
        x = e.from_canonical(x_observed)
        d.qpos[:], d.qvel[:] = x[:m.nq], x[m.nq:]
        k0, K = int(round(t / self.h)), self.N * self.m
        u = np.zeros((K - k0, 7))
        xc = np.asarray(x_observed, dtype=float)
        for i, k in enumerate(range(k0, K)):
            u[i] = push.control(t=k * self.h, x_observed=xc)
            for _ in range(self.n):
                e._clear_warnings(d)
                mujoco.mj_step1(m, d)
                d.ctrl[:7] = u[i] + d.qfrc_bias[:7]
                mujoco.mj_step2(m, d)
                x_next = e._next_state(d)
                if not np.all(np.isfinite(x_next)):  # the rest at zero torque (DDP's start)
                    u[i:] = 0.0
                    return u.reshape(-1, self.m, 7).mean(axis=1)
            xc = e.to_canonical(x_next)
        return u.reshape(-1, self.m, 7).mean(axis=1)

    def stats(self) -> dict:
        """Each replan's planning time [s] and DDP iterations."""
        return {"planning_time_s": list(self.planning_time_s),
                "iterations": list(self.iterations)}
