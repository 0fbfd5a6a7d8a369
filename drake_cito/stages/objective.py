"""The cost of a plan as a robot would execute it: the virtual force off.

    J(u) = w1 ||p_err / ||p_err,0|| ||^2 + w2 ||theta_err||^2
           + (t_c / N) (w_E sum_l ||xdot_l||^2 + w_O sum_l ||v_WO,l||^2)
           + w_stray #{l: a stray robot contact at the end of step l}
           + w_reach sum_l phi_l^2

with the paper's w1, w2 of the task's contact model, the end effector's and the
cube's speeds weighed by PhysicalSettings (a push that strikes the cube and flings
the arm away is what engines disagree on most), a stray contact being any robot
contact other than the end effector's body on the cube (the forearm sweeping the
cube, the hand dragging on the table: what a robot should not do, and where the
engines' friction differs most), the rollout that of
tau = u + C_hat and the engine's own contacts. w_reach [1/m^2] pulls the arm's
candidate toward the cube's (a stage that must bring the arm into contact
uses it; 0 elsewhere). Over several engines the worse of them counts, each
engine's J divided by its tolerance weight (J grows like the square of the
errors, so a weight (t_e / t_solving)^2 asks for errors within t_e there).
"""

from __future__ import annotations

import numpy as np


class ExecutionObjective:
    """J(u) on one or more engines; callable on a batch U (S, N, 7)."""

    def __init__(self, task, settings, engines, *, reach_weight: float = 0.0,
                 tolerance_weights=None, pool=None):
        """engines: Engine objects; tolerance_weights: one per engine (default 1);
        pool: a RolloutPool that runs batches in worker processes (default: here)."""
        cfg = settings.physical
        self.ee_speed_weight = cfg.ee_speed_weight
        self.cube_speed_weight = cfg.cube_speed_weight
        self.stray_weight = cfg.stray_contact_weight
        if not engines:
            raise ValueError("engines must name at least one engine")
        self.task, self.engines = task, list(engines)
        self.reach_weight = float(reach_weight)
        self.tolerance_weights = np.ones(len(self.engines)) if tolerance_weights is None \
            else np.asarray(tolerance_weights, dtype=float)
        self.pool = pool
        self.w = task.weights()
        self.spc = settings.steps_per_control(task.control_period_s)
        self.goal = task.goal_position_W()
        self.p0_norm = float(np.linalg.norm(self.goal - np.asarray(task.object_position_W)))
        self._x0 = [e.initial_state() for e in self.engines]
        self.rollouts = 0

    def terms(self, u: np.ndarray, i: int = 0) -> dict:
        """The cost's parts for one plan u (N, 7) on engine i (errors included)."""
        r = self.engines[i].execute(np.asarray(u, dtype=float), steps_per_control=self.spc,
                                    x0=self._x0[i])
        self.rollouts += 1
        return self._terms(r)

    def _terms(self, r: dict) -> dict:
        if not np.all(np.isfinite(r["p_WO"])):
            return {"cost": np.inf, "task_cost": np.inf, "reach": np.nan,
                    "position_error_m": np.nan, "orientation_error_rad": np.nan}
        w, a = self.w, self.task.control_period_s / self.task.num_control_steps
        e = (r["p_WO"] - self.goal) / self.p0_norm
        rpy = r["rpy_WO"]
        task_cost = (w.w1 * e @ e + w.w2 * rpy @ rpy
                     + a * self.ee_speed_weight * np.sum(r["v_WE"] ** 2)
                     + a * self.cube_speed_weight * np.sum(r["v_WO"] ** 2)
                     + self.stray_weight * np.count_nonzero(r["stray_contacts"]))
        reach = self.reach_weight * float(r["phi"] @ r["phi"])
        return {"cost": float(task_cost + reach), "task_cost": float(task_cost),
                "reach": reach,
                "position_error_m": float(np.linalg.norm(r["p_WO"] - self.goal)),
                "orientation_error_rad": float(np.linalg.norm(rpy))}

    def __call__(self, U: np.ndarray) -> np.ndarray:
        """Costs (S,) of a batch of plans U (S, N, 7)."""
        U = np.asarray(U, dtype=float)
        costs = np.full((len(self.engines), len(U)), -np.inf)
        for i, engine in enumerate(self.engines):
            if self.pool is not None:
                runs = self.pool.execute(engine.name, U, steps_per_control=self.spc)
            else:
                runs = [engine.execute(u, steps_per_control=self.spc, x0=self._x0[i])
                        for u in U]
            self.rollouts += len(U)
            costs[i] = [self._terms(r)["cost"] for r in runs]
        return np.max(costs / self.tolerance_weights[:, None], axis=0)
