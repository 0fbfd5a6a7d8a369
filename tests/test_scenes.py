"""The robust stage's perturbed scenes: the robustness test's worlds, scored open loop."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from drake_cito.control.open_loop import OpenLoop
from drake_cito.control.world import make_world, summarize
from drake_cito.engines import make_engine
from drake_cito.perturbation import Perturbations, sample_perturbations
from drake_cito.settings import Settings, load_settings
from drake_cito.stages.base import Plan, StageContext
from drake_cito.stages.objective import ExecutionObjective
from drake_cito.stages.physical import SearchStage
from drake_cito.stages.scenes import SCENE_SEED, scene_samples
from drake_cito.task import Task

DATA = Path(__file__).parent / "data"


def _plan() -> np.ndarray:
    """The physical method's VSCM beta = 7 plan solved on MuJoCo (tests/data/README.md)."""
    return np.array(json.loads((DATA / "vscm_b7_mujoco_u.json").read_text())["u"])


@pytest.fixture(scope="module")
def case():
    return Task(beta=7.0), Settings()


@pytest.mark.parametrize("engine", ["mujoco", "drake"])
def test_final_state_is_the_open_loop_execution_bit_for_bit(case, engine):
    """World.final_state (no records, no noise drawn) ends where execute(OpenLoop()) does,
    to the last bit, in a perturbed world (torque, friction, mass, start all changed)."""
    task, settings = case
    sample = sample_perturbations(Perturbations(), samples=2, seed=3)[1]
    world = make_world(engine, task=task, settings=settings, sample=sample)
    u = _plan()
    full = world.execute(OpenLoop(), u)["x"][-1]
    assert np.all(np.isfinite(full))
    assert np.array_equal(world.final_state(u), full)
    # and a different plan ends elsewhere (the comparison can fail)
    assert not np.array_equal(world.final_state(0.97 * u), full)


def test_scenes_are_drawn_apart_from_the_robustness_tests_seeds():
    scenes = scene_samples(4)
    assert scenes == sample_perturbations(Perturbations(), samples=4, seed=SCENE_SEED)
    assert scenes[:2] == scene_samples(2)  # a smaller ensemble is a prefix
    for seed in (0, 1):
        assert all(s not in sample_perturbations(Perturbations(), samples=32, seed=seed)
                   for s in scenes)


def test_objective_over_scenes_is_the_mean_of_the_robustness_tests_errors(case):
    """The ensemble cost, against an independent computation: each scene executed through
    World.execute and summarize (the robustness test's path), its task cost from the final
    error and orientation, averaged with the nominal cost."""
    task, settings = case
    names = ["mujoco", "drake"]
    engines = [make_engine(n, task, settings) for n in names]
    scenes = scene_samples(2)
    u = _plan()
    U = np.stack([u, 0.98 * u])
    nominal = ExecutionObjective(task, settings, engines)
    ens = ExecutionObjective(task, settings, engines, scenes=scenes)
    got = ens(U)
    w = task.weights()
    p0 = float(np.linalg.norm(task.goal_position_W() - np.asarray(task.object_position_W)))
    for j in range(len(U)):
        per_engine = []
        for i, name in enumerate(names):
            c = nominal.terms(U[j], i)["cost"]
            for s, sample in enumerate(scenes):
                world = make_world(name, task=task, settings=settings, sample=sample)
                r = summarize(world.execute(OpenLoop(), U[j]), task=task)
                c += w.w1 * (r["final_error_m"] / p0) ** 2 + w.w2 * r[
                    "final_orientation_error_rad"] ** 2
                assert ens.last_scene_position_error_m[i, j, s] == pytest.approx(
                    r["final_error_m"], abs=1e-12)
            per_engine.append(c / (1 + len(scenes)))
        assert got[j] == pytest.approx(max(per_engine), rel=1e-10)
    # the scenes change the cost: it is not the nominal one
    assert not np.allclose(got, nominal(U))


def test_the_robust_stage_records_its_plan_in_the_scenes(case):
    """A short robust search on two scenes: its record's success rate and errors are those
    of the plan it returns, executed open loop in the same perturbed worlds."""
    task, settings = case
    ctx = StageContext(task=task, settings=settings, engine="mujoco", progress=False)
    search = replace(settings.physical.robust_search, iterations=2, samples=4)
    stage = SearchStage("robust", engines=["solving", "drake"], search=search,
                        by_tolerances=True, scenes=scene_samples(2))
    try:
        plan, record = stage.run(Plan(u=_plan(), virtual_force=False), ctx)
    finally:
        ctx.close()
    assert record.scenes["count"] == 2 and record.scenes["seed"] == SCENE_SEED
    for name in ("mujoco", "drake"):
        runs = [summarize(make_world(name, task=task, settings=settings, sample=s).execute(
            OpenLoop(), plan.u), task=task) for s in scene_samples(2)]
        assert record.scenes["success_rate"][name] == np.mean([r["success"] for r in runs])
        errs = [r["final_error_m"] for r in runs]
        assert record.scenes["median_error_m"][name] == pytest.approx(np.median(errs))
        assert record.scenes["worst_error_m"][name] == pytest.approx(max(errs))
    assert record.cost_after <= record.cost_before


@pytest.mark.parametrize("value", [-1, 1.5, True])
def test_robust_scenes_must_be_a_count(tmp_path, value):
    path = tmp_path / "settings.yaml"
    path.write_text(f"physical:\n  robust_scenes: {str(value).lower()}\n")
    with pytest.raises(ValueError, match="robust_scenes"):
        load_settings(path)
    path.write_text("physical:\n  robust_scenes: 3\n")
    assert load_settings(path).physical.robust_scenes == 3
