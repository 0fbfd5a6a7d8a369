"""scripts/mpc_oracle.py: the MPC with each perturbed MuJoCo world's own engine as its
planner (an oracle of the model), against which the README measures the MPC's estimates."""

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drake_cito.control.open_loop import OpenLoop
from drake_cito.control.world import make_world, summarize

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "mpc_oracle.py"


def test_the_oracles_rollout_is_the_worlds_own_future(case, b7_plan, first_samples):
    """The premise of the oracle: from the world's true start, the planner's rollout of the
    plan (the world's engine at its physics step, the sample's torque factors as motor
    gains) ends where the world's own open-loop execution ends, to the last bit, in each
    world."""
    import mujoco

    task, settings = case
    for s in first_samples:
        world = make_world("mujoco", task=task, settings=settings, sample=s)
        e = world.engine
        spc = settings.steps_per_control(task.control_period_s) * settings.world_substeps()
        assert world.physics_steps_per_control == spc
        pose = e.final_pose(b7_plan, steps_per_control=spc, x0=e.from_canonical(world.x0),
            data=mujoco.MjData(e.model), torque_factor=s.torque_factor)
        end = world.execute(OpenLoop(), b7_plan)["x"][-1]
        assert np.array_equal(pose["p_WO"], end[11:14])


def test_without_noise_the_oracle_mpc_ends_no_worse_than_open_loop(case, b7_plan,
                                                                  first_samples, task_cost,
                                                                  script_module):
    """The first four samples of seed 0 without observation noise: the oracle plans on each
    world's own engine (at the world's 2 ms physics step) from its true state, so its first
    replan scores the plan as open loop executes it and each replan keeps the cheapest: the
    task cost at the end is no higher than open loop's in every world. Measured (the commit
    after 51302ae): open loop in none of the four (1.9-6.5 cm, the cube turned over by a
    quarter or half turn), the oracle in the second (0.8 cm, 0.013 rad; the others
    2.9-3.5 cm, within 0.03 rad); with the worlds at 10 ms open loop met the tolerances in
    one and the oracle in all four. The oracle leaves the world as it was: its motor gains
    back at 1, and the world's open-loop execution the same to the last bit."""
    task, settings = case
    oracle = script_module("mpc_oracle").OracleSampling(task=task, settings=settings)
    for i, drawn in enumerate(first_samples):
        s = dataclasses.replace(drawn, observation_position_noise_m=0.0,
                                observation_orientation_noise_rad=0.0)
        world = make_world("mujoco", task=task, settings=settings, sample=s)
        before = world.execute(OpenLoop(), b7_plan)["x"]
        a = summarize(world.execute(OpenLoop(), b7_plan), task=task)
        oracle.use_world(world, s.torque_factor)
        assert oracle.planner is world.engine
        assert oracle.spc == world.physics_steps_per_control
        oracle.seed = i  # as oracle_test seeds it with seed 0
        r = summarize(world.execute(oracle, b7_plan), task=task)
        assert task_cost(task, r) <= task_cost(task, a) + 1e-9, (i, a, r)
        assert r["success"] == (i == 1), (i, r)  # the measured outcome (docstring)
        assert oracle.estimator is None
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


def test_script_json_on_one_sample(result_dir, tmp_path, first_samples):
    """One sample (the first of seed 0): the open-loop row is that sample's world executing
    the result's plan; each row's success is its errors against the task's tolerances and
    its rate, median and worst error are those of its rows, as the table prints them."""
    from drake_cito.engines.base import object_pose_series
    from drake_cito.result import load_result

    out = tmp_path / "oracle.json"
    r = subprocess.run([sys.executable, str(SCRIPT), "--result", str(result_dir),
                        "--samples", "1", "--quiet", "--json", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    res = json.loads(out.read_text())
    assert res["samples"] == 1 and res["seed"] == 0 and res["noise"] == 1.0
    _, arrays, task, settings = load_result(result_dir)
    world = make_world("mujoco", task=task, settings=settings, sample=first_samples[0])
    end = world.execute(OpenLoop(), arrays["u"])["x"][-1:]
    goal = np.array(task.object_position_W) + [*task.goal_offset_m, 0.0]  # start + offset
    (row,) = res["open-loop"]["per_sample"]
    assert row["final_error_m"] == np.linalg.norm(end[0, 11:14] - goal)
    assert row["final_orientation_error_rad"] == np.linalg.norm(
        object_pose_series(end)["rpy_WO"][0])
    for c in ("open-loop", "mpc", "oracle-mpc"):
        (row,) = res[c]["per_sample"]
        assert row["success"] == (row["final_error_m"] <= task.success_tolerance_m and
                                  row["final_orientation_error_rad"]
                                  <= task.orientation_tolerance_rad), c
        assert res[c]["success_rate"] == float(row["success"])
        assert res[c]["median_error_m"] == res[c]["worst_error_m"] == row["final_error_m"]
        assert (f"| {c} | {100 * res[c]['success_rate']:.0f} % "
                f"| {100 * row['final_error_m']:.1f} cm |") in r.stdout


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
