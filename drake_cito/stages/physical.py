"""The stages that hand the push from the virtual force to the arm.

Each is a sampling search over u (``search.py``) with the virtual force off
(``objective.ExecutionObjective``), warm-started from the plan before it:

* reach: task cost + w_reach sum phi_l^2 on the search engine, run only when the
  plan it is given never touches the cube when executed;
* polish: the task cost alone on the search engine;
* robust: the worse of both engines' costs, each divided by the square of its
  position tolerance over success_tolerance_m (success_tolerance_m in the solving
  engine, cross_engine_tolerance_m in the other); it stops once its plan is within a
  fraction of those and of orientation_tolerance_rad in both. With
  PhysicalSettings.robust_scenes = n > 0 each engine's cost is the mean over the nominal
  scene and n perturbed ones (``scenes.py``), and it stops only once the plan is within
  that fraction in every scene of both engines.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from drake_cito.settings import ENGINES
from drake_cito.stages.base import Plan, Stage, StageContext, StageRecord
from drake_cito.stages.objective import ExecutionObjective
from drake_cito.stages.scenes import SCENE_SEED, scene_samples
from drake_cito.stages.search import elitist_search
from drake_cito.task import TORQUE_LIMITS_NM


def _tolerances(names: list[str], ctx: StageContext) -> list[tuple[float, float]]:
    """(position [m], orientation [rad]) tolerance of each engine: success_tolerance_m in
    the solving engine, cross_engine_tolerance_m elsewhere; orientation_tolerance_rad."""
    return [ctx.task.tolerances(n, ctx.engine_name) for n in names]


def _evaluate(objective: ExecutionObjective, u: np.ndarray, names: list[str], task) -> dict:
    """One evaluation of the objective at plan u (N, 7): its cost, each engine's nominal
    position and orientation errors (by name) and, with scenes, the StageRecord's scenes
    entry (``scene_record``; else {})."""
    cost = float(objective(np.asarray(u, dtype=float)[None])[0])
    return {"cost": cost,
            "position_error_m": {n: float(v) for n, v in
                                 zip(names, objective.last_position_error_m[:, 0])},
            "orientation_error_rad": {n: float(v) for n, v in
                                      zip(names, objective.last_orientation_error_rad[:, 0])},
            "scenes": scene_record(objective, names, task) if objective.scenes else {}}


def within_tolerances(position_error_m: dict, orientation_error_rad: dict,
                      ctx: StageContext, margin: float) -> bool:
    """Whether every engine's execution errors (by engine name) are within margin times
    its tolerances (``_tolerances``). A non-finite error is never within."""
    names = list(position_error_m)
    for name, (p_tol, o_tol) in zip(names, _tolerances(names, ctx)):
        if not (position_error_m[name] <= margin * p_tol
                and orientation_error_rad[name] <= margin * o_tol):
            return False
    return True


def _target(objective: ExecutionObjective, names: list[str], ctx: StageContext,
            margin: float):
    """stop(j) for the search: sample j of the last batch is ``within_tolerances``.
    None if margin <= 0."""
    if margin <= 0:
        return None

    def stop(j: int) -> bool:
        pos = dict(zip(names, objective.last_position_error_m[:, j]))
        ori = dict(zip(names, objective.last_orientation_error_rad[:, j]))
        if not within_tolerances(pos, ori, ctx, margin):
            return False
        if objective.last_scene_position_error_m is None:
            return True
        sp = objective.last_scene_position_error_m[:, j]
        so = objective.last_scene_orientation_error_rad[:, j]
        return all(within_tolerances(dict(zip(names, sp[:, s])), dict(zip(names, so[:, s])),
                                     ctx, margin) for s in range(sp.shape[1]))
    return stop


def scene_record(objective: ExecutionObjective, names: list[str], task) -> dict:
    """The scenes' entry of a StageRecord for the plan the objective last evaluated alone
    (its scenes are ``scene_samples``' first ones: SCENE_SEED): count, seed and per engine
    the share of scenes within the task's tolerances (success as the robustness test
    counts it), the median and worst position error [m] (a diverged run: infinitely
    far)."""
    pos = np.nan_to_num(objective.last_scene_position_error_m[:, 0], nan=np.inf)
    ori = np.nan_to_num(objective.last_scene_orientation_error_rad[:, 0], nan=np.inf)
    ok = (pos <= task.success_tolerance_m) & (ori <= task.orientation_tolerance_rad)
    return {"count": int(pos.shape[1]), "seed": SCENE_SEED,
            "success_rate": {n: float(np.mean(ok[i])) for i, n in enumerate(names)},
            "median_error_m": {n: float(np.median(pos[i])) for i, n in enumerate(names)},
            "worst_error_m": {n: float(np.max(pos[i])) for i, n in enumerate(names)}}


class SearchStage(Stage):
    """A sampling search on the named engines ("solving" is the solve's own).

    target_margin > 0: the search ends once its best plan executes within that fraction
    of the tolerances (``_target``)."""

    def __init__(self, name: str, *, engines, search, reach_weight: float = 0.0,
                 target_margin: float = 0.0, by_tolerances: bool = False, scenes: int = 0):
        """by_tolerances: each engine's cost divided by (its position tolerance
        (``_tolerances``) / success_tolerance_m)^2 (``objective.py``); False: the
        paper's task cost alike in every engine. scenes: how many perturbed scenes
        (``scenes.scene_samples``) each engine's cost also averages over (0: none)."""
        self.name, self._engines, self.search = name, list(engines), search
        self.reach_weight = float(reach_weight)
        self.by_tolerances = by_tolerances
        self.target_margin = float(target_margin)
        self.scenes = scene_samples(scenes) if scenes else []

    def objective(self, ctx: StageContext, pool=None) -> ExecutionObjective:
        """The stage's cost on its engines (``objective.py``)."""
        names = self.engine_names(ctx)
        return ExecutionObjective(ctx.task, ctx.settings, [ctx.engine(n) for n in names],
                                  reach_weight=self.reach_weight,
                                  tolerances=_tolerances(names, ctx)
                                  if self.by_tolerances else None,
                                  pool=pool, scenes=self.scenes)

    def engine_names(self, ctx: StageContext) -> list[str]:
        names = [ctx.engine_name if e == "solving" else e for e in self._engines]
        return list(dict.fromkeys(names))

    def skip(self, plan: Plan, ctx: StageContext) -> str:
        """A reason to leave the plan as it is, or "" to run."""
        return ""

    def run(self, plan: Plan, ctx: StageContext) -> tuple[Plan, StageRecord]:
        names = self.engine_names(ctx)
        reason = self.skip(plan, ctx)
        if reason:
            return plan, StageRecord(name=self.name, status="skipped", engines=names,
                                     note=reason)
        objective = self.objective(ctx, ctx.pool())

        def progress(it, elapsed, best):
            if it % 10 == 0:
                ctx.say(f"[{self.name} on {'+'.join(names)}] iteration {it:3d}  "
                        f"{elapsed:6.1f} s  best cost {best:10.4f}")

        stop = _target(objective, names, ctx, self.target_margin)
        res = elitist_search(objective, plan.u, TORQUE_LIMITS_NM, settings=self.search,
                             progress=progress, stop=stop)
        ev = _evaluate(objective, res.u, names, ctx.task)
        record = StageRecord(
            name=self.name, status=res.status, time_s=res.time_s, rollouts=res.rollouts,
            iterations=res.iterations, engines=names, cost_before=res.initial_cost,
            cost_after=res.cost, position_error_m=ev["position_error_m"],
            orientation_error_rad=ev["orientation_error_rad"], scenes=ev["scenes"])
        return Plan(u=res.u, p=None, virtual_force=False), record


class Reach(SearchStage):
    """Brings the arm into contact; unless `always`, skipped when the plan already
    touches the cube."""

    always = False

    def skip(self, plan: Plan, ctx: StageContext) -> str:
        if self.always:
            return ""
        name = self.engine_names(ctx)[0]
        engine = ctx.engine(name)
        spc = ctx.settings.steps_per_control(ctx.task.control_period_s)
        if _touches(engine, plan.u, spc):
            return f"the plan already touches the cube in {name}"
        return ""


def _touches(engine, u: np.ndarray, spc: int) -> bool:
    """Whether the arm touches the cube when u is executed on the engine."""
    from drake_cito.contact import NoForce
    from drake_cito.rollout import rollout

    r = rollout(engine, NoForce(), u, steps_per_control=spc)
    if not r.finite:
        return False
    return any(engine.robot_touches_cube(engine.from_canonical(x)) for x in r.x)


def search_stages(settings, seed: int) -> list[SearchStage]:
    """reach and polish with the given sampler seed, on the search engine; in start
    PhysicalSettings.forced_reach_start reach always runs, elsewhere only for a plan that
    never touches."""
    cfg = settings.physical
    search = cfg.search_engine
    reach = Reach("reach", engines=[search], search=replace(cfg.reach, seed=seed),
                  reach_weight=cfg.reach_weight)
    reach.always = seed == cfg.forced_reach_start
    return [reach,
            SearchStage("polish", engines=[search], search=replace(cfg.polish, seed=seed))]


def assess(plan: Plan, ctx: StageContext) -> dict:
    """The robust stage's objective at a plan (with its scenes, if any), with each
    engine's nominal execution errors: the yardstick that picks among the starts and
    that the robust stage's cost is compared with (one rollout per engine and scene)."""
    stage = robust_stage(ctx.settings)
    names = stage.engine_names(ctx)
    objective = stage.objective(ctx, ctx.pool() if stage.scenes else None)
    ev = _evaluate(objective, plan.u, names, ctx.task)
    return {k: ev[k] for k in ("cost", "position_error_m", "orientation_error_rad")}


def robust_stage(settings) -> SearchStage:
    """The worse of both engines' costs, each by its tolerances; averaged over
    PhysicalSettings.robust_scenes perturbed scenes besides the nominal one."""
    n = settings.physical.robust_scenes
    return SearchStage("robust", engines=["solving", *ENGINES],
                       search=settings.physical.robust_search,
                       target_margin=settings.physical.target_margin,
                       by_tolerances=True, scenes=n)
