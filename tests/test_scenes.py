"""The robust stage's perturbed scenes: the robustness test's worlds, scored open loop."""

from dataclasses import replace

import numpy as np
import pytest

from drake_cito.control.open_loop import OpenLoop
from drake_cito.control.world import make_world, summarize
from drake_cito.engines import make_engine
from drake_cito.perturbation import Perturbations, sample_perturbations
from drake_cito.settings import load_settings
from drake_cito.stages.base import Plan, StageContext
from drake_cito.stages.objective import ExecutionObjective
from drake_cito.stages.physical import _target, assess, robust_stage
from drake_cito.stages.scenes import SCENE_SEED, scene_samples


@pytest.mark.parametrize("engine", ["mujoco", "drake"])
def test_final_state_is_the_open_loop_execution_bit_for_bit(case, engine, b7_plan):
    """World.final_state (no records, no noise drawn) ends where execute(OpenLoop()) does,
    to the last bit, in a perturbed world (torque, friction, mass, start all changed)."""
    task, settings = case
    sample = sample_perturbations(Perturbations(), samples=2, seed=3)[1]
    world = make_world(engine, task=task, settings=settings, sample=sample)
    u = b7_plan
    full = world.execute(OpenLoop(), u)["x"][-1]
    assert np.all(np.isfinite(full))
    assert np.array_equal(world.final_state(u), full)
    # and a different plan ends elsewhere (the comparison can fail)
    assert not np.array_equal(world.final_state(0.97 * u), full)


def test_scenes_are_drawn_apart_from_the_robustness_tests_seeds():
    """The scenes are none of the robustness test's default or held-out samples, and a
    smaller ensemble is a prefix of a larger one."""
    scenes = scene_samples(4)
    assert SCENE_SEED not in (0, 1) and scenes[:2] == scene_samples(2)
    for seed in (0, 1):
        assert all(s not in sample_perturbations(Perturbations(), samples=32, seed=seed)
                   for s in scenes)


def test_objective_over_scenes_is_the_mean_of_the_robustness_tests_errors(case, plan_step_case,
                                                                         b7_plan):
    """The ensemble cost, against an independent computation: each scene executed through
    World.execute and summarize (the robustness test's path) in the world at the plan's
    step, whatever the settings' world_time_step_s (the scenes are the planning model's;
    in the default, finer world the costs differ), its task cost from the final error and
    orientation, averaged with the nominal cost."""
    task, settings = case
    plan_step = plan_step_case[1]
    names = ["mujoco", "drake"]
    engines = [make_engine(n, task, settings) for n in names]
    scenes = scene_samples(2)
    u = b7_plan
    U = np.stack([u, 0.98 * u])
    # the robust stage's tolerances: each engine's costs divided by (p_tol / 0.02 m)^2
    tol = [(0.02, 0.05), (0.03, 0.05)]
    nominal = ExecutionObjective(task, settings, engines, tolerances=tol)
    ens = ExecutionObjective(task, settings, engines, scenes=scenes, tolerances=tol)
    got = ens(U)
    w = task.weights()
    p0 = float(np.linalg.norm(task.goal_position_W() - np.asarray(task.object_position_W)))
    for j in range(len(U)):
        per_engine = []
        for i, name in enumerate(names):
            c = nominal.terms(U[j], i)["cost"]
            for s, sample in enumerate(scenes):
                world = make_world(name, task=task, settings=plan_step, sample=sample)
                r = summarize(world.execute(OpenLoop(), U[j]), task=task)
                fine = make_world(name, task=task, settings=settings, sample=sample)
                assert not np.array_equal(fine.final_state(U[j]), world.final_state(U[j]))
                c += (w.w1 * (r["final_error_m"] / p0) ** 2 + w.w2 * r[
                    "final_orientation_error_rad"] ** 2) / (tol[i][0] / 0.02) ** 2
                assert ens.last_scene_position_error_m[i, j, s] == pytest.approx(
                    r["final_error_m"], abs=1e-12)
            per_engine.append(c / (1 + len(scenes)))
        assert got[j] == pytest.approx(max(per_engine), rel=1e-10)
    # the scenes change the cost: it is not the nominal one
    assert not np.allclose(got, nominal(U))


def test_the_robust_stage_records_its_plan_in_the_scenes(case, plan_step_case, b7_plan):
    """A short robust search on two scenes (the settings' robust_scenes): it moves the plan,
    its cost before is the starts' yardstick (assess) at the plan it was given, and its
    record's success rate and errors are those of the plan it returns, executed open loop
    in the same perturbed worlds (at the plan's step) through the robustness test's path."""
    task, settings = case
    plan_step = plan_step_case[1]
    ph = settings.physical
    settings = replace(settings, physical=replace(
        ph, robust_scenes=2, robust_search=replace(ph.robust_search, iterations=4, samples=8,
                                                   sigma_fraction=0.01)))
    ctx = StageContext(task=task, settings=settings, engine="mujoco", progress=False)
    start = Plan(u=b7_plan, virtual_force=False)
    try:
        plan, record = robust_stage(settings).run(start, ctx)
        yardstick = assess(start, ctx)["cost"]
    finally:
        ctx.close()
    assert not np.array_equal(plan.u, start.u) and record.cost_after < record.cost_before
    assert record.cost_before == pytest.approx(yardstick, rel=1e-12)
    assert record.scenes["count"] == 2 and record.scenes["seed"] == SCENE_SEED
    for name in ("mujoco", "drake"):
        runs = [summarize(make_world(name, task=task, settings=plan_step, sample=s).execute(
            OpenLoop(), plan.u), task=task) for s in scene_samples(2)]
        assert record.scenes["success_rate"][name] == np.mean([r["success"] for r in runs])
        errs = [r["final_error_m"] for r in runs]
        assert record.scenes["median_error_m"][name] == pytest.approx(np.median(errs))
        assert record.scenes["worst_error_m"][name] == pytest.approx(max(errs))


def test_with_scenes_the_search_stops_only_when_every_scene_is_within(case, b7_plan):
    """The stop rule: a margin that the nominal executions meet but a scene misses does not
    stop; one that every scene meets does."""
    task, settings = case
    ctx = StageContext(task=task, settings=settings, engine="mujoco", progress=False)
    names = ["mujoco", "drake"]
    objective = ExecutionObjective(task, settings, [ctx.engine(n) for n in names],
                                   scenes=scene_samples(2))
    objective(b7_plan[None])
    tol = np.array([task.tolerances(n, "mujoco") for n in names])  # (engines, 2)
    ratio = lambda p, o: max(np.max(p / tol[:, :1]), np.max(o / tol[:, 1:]))  # noqa: E731
    nominal = ratio(objective.last_position_error_m, objective.last_orientation_error_rad)
    scenes = ratio(objective.last_scene_position_error_m[:, 0],
                   objective.last_scene_orientation_error_rad[:, 0])
    assert scenes > nominal  # the perturbed scenes miss by more: the case to tell apart
    margin = (nominal + scenes) / 2
    assert not _target(objective, names, ctx, margin)(0)
    assert _target(objective, names, ctx, 1.01 * scenes)(0)
    objective.last_scene_position_error_m = None  # the same margin without scenes: stops
    assert _target(objective, names, ctx, margin)(0)


@pytest.mark.parametrize("value", [-1, 1.5, True])
def test_robust_scenes_must_be_a_count(tmp_path, value):
    path = tmp_path / "settings.yaml"
    path.write_text(f"physical:\n  robust_scenes: {str(value).lower()}\n")
    with pytest.raises(ValueError, match="robust_scenes"):
        load_settings(path)
    path.write_text("physical:\n  robust_scenes: 3\n")
    assert load_settings(path).physical.robust_scenes == 3
    path.write_text("physical:\n  robust_scenes: 3\n  robust: false\n")
    with pytest.raises(ValueError, match="robust_scenes"):
        load_settings(path)
