"""The cost of a plan as a robot would execute it: the virtual force off.

    J(u) = E(u) + (t_c / N) w_E sum_l ||xdot_l||^2
           + w_stray #{l: a stray robot contact at the end of step l}
           + w_reach sum_l phi_l^2

with E the paper's task cost at the horizon (``cost.TaskCost.terminal``: w1, w2 of the
task's contact model),

    E = w1 ||p_err / s||^2 + w2 ||theta_err||^2,   s = Task.position_scale_m(),

and xdot_l the end effector's velocity (w_E = PhysicalSettings.ee_speed_weight). A
stray contact is any robot contact other than the end effector's body on the cube (the
forearm sweeping the cube, the hand dragging on the table: what a robot should not
do, and where the engines' friction differs most), the rollout that of
tau = u + C_hat and the engine's own contacts. w_reach [1/m^2] pulls the arm's
candidate toward the cube's (a stage that must bring the arm into contact uses it;
0 elsewhere). Given a position tolerance p_tol per engine, that engine's J is
divided by (p_tol / t_s)^2 (t_s = Task.success_tolerance_m: J grows like the square
of the errors, so this asks for errors within p_tol there). Over several engines the
worse J counts.

Given perturbed scenes (``scenes.py``: n samples of the robustness test's worlds), an
engine's J is the mean over its nominal scene and the n perturbed ones,

    J = (J_nominal + sum_s E_s) / (1 + n),

E_s the task cost of the cube's final pose in scene s (divided like J_nominal); the
running terms, which say how the arm moves rather than where the cube ends, come from the
nominal scene.
"""

from __future__ import annotations

import numpy as np

from drake_cito.cost import TaskCost
from drake_cito.stages.scenes import SceneSet


class ExecutionObjective:
    """J(u) on one or more engines; callable on a batch U (S, N, 7)."""

    def __init__(self, task, settings, engines, *, reach_weight: float = 0.0,
                 tolerances=None, pool=None, scenes=()):
        """engines: Engine objects; tolerances: (position [m], orientation [rad]) per
        engine, the position one dividing that engine's cost (module notes; default:
        the paper's task cost, alike in every engine);
        pool: a RolloutPool that runs batches in worker processes (default: here);
        scenes: perturbation Samples, each a perturbed scene in every engine (module
        notes; default: the nominal scene only)."""
        cfg = settings.physical
        self.ee_speed_weight = cfg.ee_speed_weight
        self.stray_weight = cfg.stray_contact_weight
        if not engines:
            raise ValueError("engines must name at least one engine")
        self.task, self.engines = task, list(engines)
        self.reach_weight = float(reach_weight)
        if tolerances is not None:
            tolerances = np.asarray(tolerances, dtype=float).reshape(len(self.engines), 2)
            if not np.all(tolerances > 0):
                raise ValueError("tolerances must be positive")
        self.tolerances = tolerances
        self.pool = pool
        self.task_cost = TaskCost(task)
        self.spc = settings.steps_per_control(task.control_period_s)
        self._x0 = [e.initial_state() for e in self.engines]
        self.rollouts = 0
        # Position [m] and orientation [rad] errors of the last batch, (engines, S).
        self.last_position_error_m = self.last_orientation_error_rad = None
        self.scenes = [SceneSet(e.name, list(scenes), task=task, settings=settings,
                                pool=pool) for e in self.engines] if len(scenes) else []
        # The same in the perturbed scenes, (engines, S, n); NaN where not run.
        self.last_scene_position_error_m = self.last_scene_orientation_error_rad = None

    def terms(self, u: np.ndarray, i: int = 0) -> dict:
        """The cost's parts for one plan u (N, 7) on engine i (errors included)."""
        r = self.engines[i].execute(np.asarray(u, dtype=float), steps_per_control=self.spc,
                                    x0=self._x0[i])
        self.rollouts += 1
        return self._terms(r, i)

    def _terms(self, r: dict, i: int) -> dict:
        if not np.all(np.isfinite(r["p_WO"])):
            return {"cost": np.inf, "task_cost": np.inf, "reach": np.nan,
                    "position_error_m": np.nan, "orientation_error_rad": np.nan}
        c = self.task_cost
        pos = float(np.linalg.norm(r["p_WO"] - c.goal))
        rpy = r["rpy_WO"]
        errors = c.terminal(r["p_WO"], rpy)
        divide = 1.0
        if self.tolerances is not None:
            divide = (self.tolerances[i][0] / self.task.success_tolerance_m) ** 2
        task_cost = (errors
                     + c.a * self.ee_speed_weight * np.sum(r["v_WE"] ** 2)
                     + self.stray_weight * np.count_nonzero(r["stray_contacts"]))
        reach = self.reach_weight * float(r["phi"] @ r["phi"])
        task_cost, reach = task_cost / divide, reach / divide
        return {"cost": float(task_cost + reach), "task_cost": float(task_cost),
                "reach": reach,
                "position_error_m": pos,
                "orientation_error_rad": self.task.orientation_residual_rad(rpy)}

    #: ``__call__`` takes `bound` (``search.elitist_search`` passes its best cost).
    supports_bound = True

    def __call__(self, U: np.ndarray, *, bound: float = np.inf) -> np.ndarray:
        """Costs (S,) of a batch of plans U (S, N, 7).

        bound: only costs below it need be exact. The engines run cheapest first
        (``Engine.execute_cost``: MuJoCo's rollouts are several times cheaper than
        Drake's); a plan whose cost on the engines run so far is at least bound is not
        run on the rest, and its cost is that partial maximum (at least bound, at most
        the full one). Its errors in the engines it skipped are NaN in
        ``last_position_error_m``.
        """
        U = np.asarray(U, dtype=float)
        costs = np.full((len(self.engines), len(U)), -np.inf)
        pos, ori = np.full(costs.shape, np.nan), np.full(costs.shape, np.nan)
        n = len(self.scenes[0]) if self.scenes else 0
        scene_pos = np.full((len(self.engines), len(U), n), np.nan)
        scene_ori = np.full(scene_pos.shape, np.nan)
        order = sorted(range(len(self.engines)), key=lambda i: self.engines[i].execute_cost)
        worst = np.full(len(U), -np.inf)
        for i in order:
            engine = self.engines[i]
            run = np.flatnonzero(worst < bound) if np.isfinite(bound) else np.arange(len(U))
            if not len(run):
                break
            if self.pool is not None:
                runs = self.pool.execute(engine.name, U[run], steps_per_control=self.spc)
            else:
                runs = [engine.execute(u, steps_per_control=self.spc, x0=self._x0[i])
                        for u in U[run]]
            self.rollouts += len(run)
            terms = [self._terms(r, i) for r in runs]
            costs[i, run] = [t["cost"] for t in terms]
            pos[i, run] = [t["position_error_m"] for t in terms]
            ori[i, run] = [t["orientation_error_rad"] for t in terms]
            if n:
                p, rpy = self.scenes[i].poses(U[run])
                self.rollouts += p.shape[0] * p.shape[1]
                scene_pos[i, run] = np.linalg.norm(p - self.task_cost.goal, axis=2)
                scene_ori[i, run] = self.task.orientation_residual_rad(rpy)
                costs[i, run] = (costs[i, run]
                                 + self._scene_costs(p, rpy, i).sum(axis=1)) / (1 + n)
            worst = np.max(costs, axis=0)
        self.last_position_error_m, self.last_orientation_error_rad = pos, ori
        self.last_scene_position_error_m = scene_pos if n else None
        self.last_scene_orientation_error_rad = scene_ori if n else None
        return worst

    def _scene_costs(self, p_WO: np.ndarray, rpy: np.ndarray, i: int) -> np.ndarray:
        """E_s (S, n) of final poses p_WO (S, n, 3) m and rpy (S, n, 3) rad in engine i,
        divided as J_nominal is; inf where a run diverged."""
        E = self.task_cost.terminal(p_WO, rpy)
        if self.tolerances is not None:
            E = E / (self.tolerances[i][0] / self.task.success_tolerance_m) ** 2
        return np.where(np.isfinite(E), E, np.inf)
