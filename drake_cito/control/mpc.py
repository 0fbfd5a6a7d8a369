"""Model-predictive control by predictive sampling (as in MuJoCo MPC).

At every control step l (every Task.control_period_s, 50 ms) the controller replans the
remaining controls u[l:] (N - l, 7) N m from the observed state:

1. the nominal is its last plan's remaining steps (the warm start: the plan itself at the
   first step);
2. it draws `samples` smooth variations of it: Gaussian offsets at knots every
   `knot_steps` control steps (standard deviation noise_fraction times each joint's torque
   limit), linearly interpolated between knots and clipped to the limits;
3. it rolls each out on the planner model (a nominal engine, MuJoCo by default) from the
   observed state with the virtual force off (Engine.final_pose(..., x0=...): the end
   pose of Engine.execute, which starts anywhere, without its per-step records; the
   rollout covers the remaining steps and ends at t = horizon);
4. it keeps the cheapest; the nominal is replaced only by a strictly cheaper sample.

Before planning, the observed state passes through the estimates of
``control/estimation.py``: the cube's pose averaged while it still rests where it settled
(``RestFilter``), and, on a planner whose rollouts take one (MuJoCo), each joint's torque
factor estimated from the control steps the arm spends apart from the cube
(``TorqueFactorEstimator``); the planner's rollouts then apply it. Without them (measured
in docs/robustness.md, "MPC with estimates") the replans chase the observation noise, and the
torque error of the world goes uncorrected.

The cost is the paper's task cost at the end of the horizon (``cost.TaskCost.terminal``,
as in ``stages/objective.py``): w1 ||p_err / s||^2 + w2 ||theta_err||^2 with the task's
weights, p_err the cube centre to the goal, s = Task.position_scale_m() and theta_err
its orientation residual (``Task.orientation_residual_rpy``). The torque of a step is held
between replans. With samples = 0 the controller only repeats the plan and its execution
is the open-loop execution, bit for bit.
"""

from __future__ import annotations

import time

import numpy as np

from drake_cito.control.base import Controller, control_index, copy_sharing
from drake_cito.control.estimation import RestFilter, TorqueFactorEstimator, disturbed
from drake_cito.cost import TaskCost
from drake_cito.settings import ENGINES
from drake_cito.task import TORQUE_LIMITS_NM

#: Samples per replan besides the nominal.
SAMPLES = 16
#: Standard deviation of a knot's offset, as a fraction of each joint's torque limit [-].
NOISE_FRACTION = 0.02
#: Control steps between two knots of a variation.
KNOT_STEPS = 2


class PredictiveSampling(Controller):
    """Replans the remaining controls at every control step on a nominal planner model."""

    name = "sampling"

    def __init__(self, *, task, settings, planner_engine: str = "mujoco", seed: int = 0,
                 samples: int = SAMPLES, noise_fraction: float = NOISE_FRACTION,
                 knot_steps: int = KNOT_STEPS):
        """planner_engine: "mujoco" or "drake" (the nominal scene); seed: of the sampling
        (the same seed, the same executions); samples >= 0; noise_fraction >= 0 [-];
        knot_steps >= 1."""
        from drake_cito.engines import make_engine

        if planner_engine not in ENGINES:
            raise ValueError(f"planner engine must be mujoco or drake, got {planner_engine!r}")
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 0:
            raise ValueError(f"samples must be an integer >= 0, got {samples!r}")
        if not (np.isfinite(noise_fraction) and noise_fraction >= 0):
            raise ValueError(f"noise_fraction must be >= 0, got {noise_fraction!r}")
        if isinstance(knot_steps, bool) or not isinstance(knot_steps, int) or knot_steps < 1:
            raise ValueError(f"knot_steps must be an integer >= 1, got {knot_steps!r}")
        self.planner = make_engine(planner_engine, task, settings)
        self.planner_engine = planner_engine
        # MuJoCo's execute works in the MjData it is given (a new one costs about as much
        # as a short rollout); Drake's ignores it.
        self._data = None
        if planner_engine == "mujoco":
            import mujoco

            self._data = mujoco.MjData(self.planner.model)
        self.seed, self.samples = int(seed), samples
        self.noise_fraction, self.knot_steps = float(noise_fraction), knot_steps
        self.spc = settings.steps_per_control(task.control_period_s)
        self.task_cost = TaskCost(task)

    def __deepcopy__(self, memo):
        """A copy in the same state (what a cloned Drake Context holds) that shares the
        planner engine and the rollouts' working data, which every rollout starts from a
        reset (and a Drake engine cannot be copied): the rest is deep-copied."""
        return copy_sharing(self, memo, ("planner", "_data"))

    def reset(self, *, task, settings, plan_u: np.ndarray) -> None:
        plan_u = np.asarray(plan_u, dtype=float)
        if plan_u.shape != (task.num_control_steps, 7):
            raise ValueError(f"plan_u must have shape ({task.num_control_steps}, 7), "
                             f"got {plan_u.shape}")
        self.plan = plan_u.copy()
        self.tc, self.h = task.control_period_s, settings.time_step_s
        self.rng = np.random.default_rng(self.seed)
        self._planned = -1
        self.planning_time_s: list[float] = []
        self.improvements = 0
        self.filter = RestFilter()
        self.estimator = (TorqueFactorEstimator(self.planner, steps_per_control=self.spc,
                                                data=self._data)
                          if self.planner.takes_torque_factor else None)
        self._last = None  # (estimated state, u) at the last replan
        self._between = 0.0  # time spent estimating since the last replan [s]

    def control(self, *, t: float, x_observed: np.ndarray) -> np.ndarray:
        N = self.plan.shape[0]
        l = control_index(t, self.tc, N)
        t0 = time.perf_counter()
        estimating = self.samples > 0  # (the plan as it is: nothing to estimate for)
        x = self.filter.update(x_observed, is_disturbed=self.filter.active and disturbed(
            self.planner, x_observed)) if estimating else x_observed
        if l != self._planned:
            # A control step spent wholly apart from the cube (the filter still active
            # at its end): what the arm did tells the torque factor.
            if (estimating and self.estimator is not None and self._last is not None
                    and self.filter.active):
                self.estimator.update(self._last[0], self._last[1], x)
            self._planned = l
            self._replan(l, x)
            self.planning_time_s.append(time.perf_counter() - t0 + self._between)
            self._between = 0.0
            self._last = (x, self.plan[l].copy())
        else:
            self._between += time.perf_counter() - t0
        return self.plan[l]

    def stats(self) -> dict:
        """Each replan's planning time [s] (with the estimates' time since the one
        before), the replans that changed the plan, the torque factor estimated (7,) [-]
        and the control steps it was estimated from (None and 0: nothing estimated, the
        planner takes no factor or the plan is only repeated) and the observations the
        rest filter averaged."""
        est = self.estimator
        updates = est.updates if est is not None and self.samples else 0
        return {"planning_time_s": list(self.planning_time_s),
                "improvements": self.improvements,
                "torque_factor_estimate": [float(v) for v in est.f] if updates else None,
                "torque_factor_updates": updates,
                "rest_observations": self.filter.count if self.samples else 0}

    def cost(self, r: dict) -> float:
        """The paper's task cost of a rollout's end state (module notes); inf if it
        diverged."""
        if not np.all(np.isfinite(r["p_WO"])):
            return float("inf")
        return self.task_cost.terminal(r["p_WO"], r["rpy_WO"])

    def variations(self, nominal: np.ndarray) -> np.ndarray:
        """`samples` smooth variations of nominal (M, 7): (samples, M, 7) N m."""
        M = nominal.shape[0]
        knots = np.arange(0, M + self.knot_steps - 1, self.knot_steps)
        knots = np.append(knots[knots < M - 1], M - 1) if M > 1 else np.array([0])
        sigma = self.noise_fraction * TORQUE_LIMITS_NM
        z = self.rng.normal(size=(self.samples, len(knots), 7)) * sigma
        return np.clip(nominal + _interp_knots(knots, z, M), -TORQUE_LIMITS_NM,
                       TORQUE_LIMITS_NM)

    def planner_torque_factor(self) -> np.ndarray | None:
        """The torque factor (7,) [-] the planner's rollouts apply: the estimate (None
        without an estimator: the engine's own tau = u + C_hat)."""
        return None if self.estimator is None else self.estimator.f

    def _replan(self, l: int, x_observed: np.ndarray) -> None:
        nominal = self.plan[l:]
        if self.samples == 0:
            return
        x0 = self.planner.from_canonical(x_observed)
        final_pose = self.planner.final_pose  # execute's end pose, all the cost reads
        f = self.planner_torque_factor()

        def run(U):
            return final_pose(U, steps_per_control=self.spc, x0=x0, data=self._data,
                              torque_factor=f)

        best_cost = self.cost(run(nominal))
        best = None
        for U in self.variations(nominal):
            c = self.cost(run(U))
            if c < best_cost:
                best_cost, best = c, U
        if best is not None:
            self.plan[l:] = best
            self.improvements += 1


def _interp_knots(knots: np.ndarray, z: np.ndarray, M: int) -> np.ndarray:
    """z (S, K, 7) at the K knots (increasing, the first 0, the last M - 1) linearly
    interpolated at the steps 0 ... M - 1: (S, M, 7), np.interp(steps, knots, z[s, :, j])
    for every s and j to the last bit (its slope (z[k + 1] - z[k]) / (knots[k + 1] -
    knots[k]) times the step's offset from knot k, plus z[k]; the last knot's value at the
    last step), in one pass."""
    if len(knots) == 1:
        return np.repeat(z[:, :1], M, axis=1)
    steps = np.arange(M)
    k = np.minimum(np.searchsorted(knots, steps, side="right") - 1, len(knots) - 2)
    slope = np.diff(z, axis=1) / np.diff(knots).astype(float)[None, :, None]
    out = slope[:, k] * (steps - knots[k]).astype(float)[None, :, None] + z[:, k]
    out[:, -1] = z[:, -1]
    return out
