"""scripts/mpc_oracle.py: the MPC with each perturbed MuJoCo world's own engine as its
planner (an oracle of the model), against which the README measures the MPC's estimates."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drake_cito.control.open_loop import OpenLoop
from drake_cito.control.world import make_world, summarize
from drake_cito.perturbation import Perturbations, sample_perturbations

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "mpc_oracle.py"


def _module():
    spec = importlib.util.spec_from_file_location("mpc_oracle", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_oracles_rollout_is_the_worlds_own_future(case, b7_plan):
    """The premise of the oracle: from the world's true start, the planner's rollout of the
    plan (the world's engine, the sample's torque factors as motor gains) ends where the
    world's own open-loop execution ends, to the last bit."""
    import mujoco

    task, settings = case
    (s,) = sample_perturbations(Perturbations(), samples=1, seed=3)
    world = make_world("mujoco", task=task, settings=settings, sample=s)
    e = world.engine
    pose = e.final_pose(b7_plan, steps_per_control=settings.steps_per_control(
        task.control_period_s), x0=e.from_canonical(world.x0), data=mujoco.MjData(e.model),
        torque_factor=s.torque_factor)
    end = world.execute(OpenLoop(), b7_plan)["x"][-1]
    assert np.array_equal(pose["p_WO"], end[11:14])


def test_without_noise_the_oracle_mpc_reaches_a_goal_the_plan_and_the_mpc_miss(case, b7_plan):
    """Sample 0 of seed 0 (the standard perturbations, no observation noise): open loop and
    with the MPC (nominal planner, its estimates) the strike ends outside the tolerances,
    with the oracle MPC within them (README, "What a perfect model, and a perfect launch,
    would give"). The oracle plans on the world's own engine and leaves it as it was: its
    motor gains back at 1, and the world's open-loop execution the same to the last bit."""
    from drake_cito.control.mpc import PredictiveSampling

    task, settings = case
    p = Perturbations(observation_position_noise_m=0.0, observation_orientation_noise_rad=0.0)
    (s,) = sample_perturbations(p, samples=1, seed=0)
    world = make_world("mujoco", task=task, settings=settings, sample=s)
    before = world.execute(OpenLoop(), b7_plan)["x"]
    assert not summarize(world.execute(OpenLoop(), b7_plan), task=task)["success"]
    mpc = PredictiveSampling(task=task, settings=settings)
    mpc.seed = 0
    assert not summarize(world.execute(mpc, b7_plan), task=task)["success"]
    oracle = _module().OracleSampling(task=task, settings=settings)
    oracle.use_world(world, s.torque_factor)
    assert oracle.planner is world.engine
    oracle.seed = 0
    r = summarize(world.execute(oracle, b7_plan), task=task)
    assert r["success"], r
    assert oracle.estimator is None and oracle.improvements > 0
    assert np.all(world.engine.model.actuator_gainprm[:7, 0] == 1.0)
    assert np.array_equal(world.execute(OpenLoop(), b7_plan)["x"], before, equal_nan=True)


@pytest.fixture(scope="module")
def result_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("oracle") / "res"
    r = subprocess.run([sys.executable, "-m", "drake_cito.cli", "solve", "--contact-model",
                        "vscm", "--beta", "7", "--engine", "mujoco", "--method", "paper",
                        "--solver", "ddp", "--max-iterations", "2", "--no-robustness",
                        "--output", str(d)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return d


def test_script_json_on_one_sample(result_dir, tmp_path):
    out = tmp_path / "oracle.json"
    r = subprocess.run([sys.executable, str(SCRIPT), "--result", str(result_dir),
                        "--samples", "1", "--quiet", "--json", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    res = json.loads(out.read_text())
    assert res["samples"] == 1 and res["seed"] == 0 and res["noise"] == 1.0
    for c in ("open-loop", "mpc", "oracle-mpc"):
        assert 0.0 <= res[c]["success_rate"] <= 1.0 and len(res[c]["per_sample"]) == 1
        assert f"| {c} |" in r.stdout


@pytest.mark.parametrize("args, word", [
    (["--samples", "0"], "samples"),
    (["--seed", "-1"], "seed"),
    (["--noise", "-1"], "noise"),
    (["--json", "."], "directory"),
])
def test_script_bad_input_is_one_line_and_exit_2(result_dir, args, word):
    r = subprocess.run([sys.executable, str(SCRIPT), "--result", str(result_dir), *args],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and word in lines[0], r.stderr
    assert r.stdout == ""


def test_script_without_a_result_is_one_line_and_exit_2(tmp_path):
    r = subprocess.run([sys.executable, str(SCRIPT), "--result", str(tmp_path)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
