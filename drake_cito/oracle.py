"""The MPC with the exact model: predictive sampling whose planner is each perturbed world.

The robustness test's sampling MPC (``control/mpc.py``) plans on a nominal model and
estimates what it can (``control/estimation.py``). ``OracleSampling`` is the same
controller planning on the perturbed MuJoCo world's own engine (its friction, the cube's
mass, its constants) with the sample's torque factors: from the world's start, the
planner's rollout of the plan ends where the world's execution ends, bit for bit
(``tests/test_oracle.py``); later replans start from the observed state, as the MPC's.
The observations stay as the sample makes them (the cube's x, y and yaw noisy; the rest
filter still averages them). MuJoCo only: a MuJoCo planner is no oracle of the Drake world.

``mujoco_runs`` executes a plan with several controllers in each sample's MuJoCo world
(built once per sample), seeded as the robustness test seeds its MPC;
``oracle_mpc`` is the oracle's summary on the robustness test's samples
(``robustness.py`` shows it beside the rates for a throw; ``scripts/mpc_oracle.py``
prints it beside open loop and the MPC).
"""

from __future__ import annotations

import numpy as np

from drake_cito.control.mpc import PredictiveSampling
from drake_cito.control.world import make_world, summarize
from drake_cito.robustness import aggregate, sample_seed

#: The exact-model MPC's name in the records.
ORACLE = "oracle-mpc"
#: The fields of each sample's row that a summary keeps.
ROW_FIELDS = ("final_error_m", "final_orientation_error_rad", "success")


class OracleSampling(PredictiveSampling):
    """Predictive sampling whose planner is a MuJoCo world's own engine, its rollouts with
    that world's torque factors (7,) [-]; no torque factor is estimated (the rest filter
    stays). Call ``use_world`` before each execution."""

    def use_world(self, world, torque_factor) -> None:
        import mujoco

        self.planner = world.engine
        self.spc = world.physics_steps_per_control   # the world's physics steps
        self._data = mujoco.MjData(world.engine.model)
        self._factor = np.asarray(torque_factor, dtype=float)

    def reset(self, **kwargs) -> None:
        super().reset(**kwargs)
        self.estimator = None

    def planner_torque_factor(self) -> np.ndarray:
        """The world's torque factors (``use_world``), not an estimate."""
        return self._factor


def mujoco_runs(*, task, settings, plan_u: np.ndarray, draws, controllers: dict, seed: int,
                say=None) -> dict:
    """{name: per-sample rows}: plan_u (N, 7) N m executed in each draw's MuJoCo world
    (built once per draw) by each of controllers ({name: Controller}), ``summarize``'s
    record per run. A controller with a seed gets the robustness test's seed of the
    sample (``robustness.sample_seed``); an ``OracleSampling`` the world first."""
    say = say or (lambda _msg: None)
    rows = {name: [] for name in controllers}
    for i, s in enumerate(draws):
        world = make_world("mujoco", task=task, settings=settings, sample=s)
        for name, c in controllers.items():
            if isinstance(c, OracleSampling):
                c.use_world(world, s.torque_factor)
            if hasattr(c, "seed"):
                c.seed = sample_seed(seed, i)
            r = summarize(world.execute(c, plan_u), task=task)
            rows[name].append(r)
            say(f"[oracle] sample {i + 1}/{len(draws)} {name}: {r['final_error_m'] * 100:.1f}"
                f" cm, {r['final_orientation_error_rad']:.3f} rad{' ok' if r['success'] else ''}")
    return rows


def runs_summary(rows: list[dict], *, task) -> dict:
    """success_rate, median_error_m and worst_error_m [m] of the rows (``aggregate``) and
    per_sample: each row's ROW_FIELDS."""
    agg = aggregate(rows, control_period_s=task.control_period_s)
    out = {k: agg[k] for k in ("success_rate", "median_error_m", "worst_error_m")}
    out["per_sample"] = [{k: r[k] for k in ROW_FIELDS} for r in rows]
    return out


def oracle_mpc(*, task, settings, plan_u: np.ndarray, draws, seed: int, say=None) -> dict:
    """The exact-model MPC (``OracleSampling``, the default sampling) executing plan_u
    (N, 7) N m in each draw's MuJoCo world, seeded per sample as the robustness test
    seeds its MPC: ``runs_summary`` of its rows."""
    rows = mujoco_runs(task=task, settings=settings, plan_u=plan_u, draws=draws, seed=seed,
                       controllers={ORACLE: OracleSampling(task=task, settings=settings)},
                       say=say)
    return runs_summary(rows[ORACLE], task=task)
