"""A throw's ceilings beside the robustness test's rates (drake_cito/ceilings.py): the
release ceiling from where the push lets go, and in MuJoCo the MPC with the exact model,
both on the test's own samples; nothing for a goal within reach."""

import json

import numpy as np
import pytest

from drake_cito.ceilings import throw_ceiling
from drake_cito.cli import main
from drake_cito.control.push_path import BRAKING_REACH_M
from drake_cito.control.reach import reach
from drake_cito.control.world import make_world, summarize
from drake_cito.oracle import OracleSampling
from drake_cito.perturbation import Perturbations, sample_perturbations
from drake_cito.release import ceiling
from drake_cito.resources import CUBE_URL, collision_box_size
from drake_cito.robustness import ceiling_line, robustness, sample_seed, table
from drake_cito.settings import Settings
from drake_cito.task import Task

#: The paper's goal at beta = 7: 0.25 m along x from the cube's start, a throw.
TASK = Task(beta=7.0)


def _release_m(task) -> float:
    """The braking limit's release along x: the goal's face (the goal's x minus half the
    cube's edge, from its URDF) minus BRAKING_REACH_M; the arm's base at the world's
    origin."""
    half = collision_box_size(CUBE_URL, "cube_box")[0] / 2
    return float(task.goal_position_W()[0] - half - BRAKING_REACH_M)


@pytest.fixture(scope="module")
def throw_result():
    """Three samples of seed 1, scales 0.5 then 1 (the main test: scale 0.5), open loop in
    both engines, on the stored beta = 7 plan (tests/data/README.md), and its ceilings."""
    from pathlib import Path

    u = np.array(json.loads((Path(__file__).parent / "data" / "vscm_b7_mujoco_u.json")
                            .read_text())["u"])
    res = robustness(task=TASK, settings=Settings(), plan_u=u, samples=3, seed=1,
                     scales=(0.5, 1.0))
    res["ceiling"] = throw_ceiling(res, task=TASK, settings=Settings(), plan_u=u)
    draws = sample_perturbations(Perturbations().scaled(0.5), samples=3, seed=1)
    return res, u, draws


def test_a_throws_release_ceiling_is_release_ceiling_on_the_same_samples(throw_result):
    """The paper's goal is a throw; the release distance is the braking limit's (0.179 m
    before the goal, where docs/robustness.md measured the ceiling); per engine the rate
    and each sample's end are release.ceiling's (nominal launch) on the main test's draws
    (seed 1, scaled by 0.5, not the standard set), and each of them is the robustness
    test's sample."""
    res, _, draws = throw_result
    assert not reach(task=TASK, settings=Settings()).within_reach
    assert res["per_sample"][0]["perturbation"] == draws[0].to_json()
    release = res["ceiling"]["release"]
    assert release["release_m"] == pytest.approx(_release_m(TASK), abs=1e-12)
    assert release["release_m"] == pytest.approx(0.179, abs=1e-9)
    assert release["launch"] == "nominal" and release["braking_reach_m"] == BRAKING_REACH_M
    (row,) = ceiling(task=TASK, settings=Settings(), samples=draws,
                     releases=(release["release_m"],))["rows"]
    for e in ("drake", "mujoco"):
        assert release[e]["success_rate"] == row[e]["success_rate"], e
        assert [s["final_error_m"] for s in release[e]["per_sample"]] == \
            [s["final_error_m"] for s in row[e]["per_sample"]], e
        assert release[e]["launch_speed_m_s"] == row[e]["launch_speed_m_s"], e
    assert release["coulomb"] == row["coulomb"]


def test_the_exact_model_mpc_runs_in_each_mujoco_world_of_the_samples(throw_result):
    """The oracle's rows are OracleSampling executing the plan in each sample's MuJoCo
    world, seeded as the test seeds its MPC; its rate is the share of those within the
    tolerances. There is no Drake oracle."""
    res, u, draws = throw_result
    oracle = res["ceiling"]["oracle_mpc"]
    assert set(oracle) == {"mujoco"}
    rows = oracle["mujoco"]["per_sample"]
    c = OracleSampling(task=TASK, settings=Settings())
    for i, s in enumerate(draws):
        world = make_world("mujoco", task=TASK, settings=Settings(), sample=s)
        c.use_world(world, s.torque_factor)
        c.seed = sample_seed(1, i)
        r = summarize(world.execute(c, u), task=TASK)
        assert rows[i]["final_error_m"] == r["final_error_m"], i
        assert rows[i]["success"] == (r["final_error_m"] <= TASK.success_tolerance_m and
                                      r["final_orientation_error_rad"]
                                      <= TASK.orientation_tolerance_rad), i
    assert oracle["mujoco"]["success_rate"] == np.mean([r["success"] for r in rows])


def test_the_table_shows_the_ceilings_beside_each_engines_rates(throw_result):
    """One line per ceiling after the engine's controllers: the release ceiling in both
    worlds, the exact-model MPC in MuJoCo only, each with its rate and errors."""
    res, _, _ = throw_result
    lines = table(res).splitlines()
    rel, ora = res["ceiling"]["release"], res["ceiling"]["oracle_mpc"]["mujoco"]

    def line(engine, label, s):
        return (f"| {engine} | {label} | {s['success_rate'] * 100:.0f} % | "
                f"{s['median_error_m'] * 100:.1f} cm | {s['worst_error_m'] * 100:.1f} cm "
                f"| - | - |")

    label = "release ceiling (nominal launch), D = 0.179 m"
    assert lines[2].startswith("| drake | open-loop |")
    assert lines[3] == line("drake", label, rel["drake"])
    assert lines[4].startswith("| mujoco | open-loop |")
    assert lines[5] == line("mujoco", label, rel["mujoco"])
    assert lines[6] == line("mujoco", "MPC, exact model", ora)
    assert len(lines) == 7
    assert "0.179 m" in ceiling_line(res) and "1 m from" in ceiling_line(res)


def test_a_goal_within_reach_gets_no_ceiling(tmp_path, capsys, result_of_plan):
    """The 0.08 m goal is within reach: drake-cito robustness (one sample, MuJoCo) records
    no ceiling, and its table and robustness.md show none."""
    from drake_cito.yaml_io import dump_yaml

    task = Task(beta=7.0, goal_offset_m=[0.08, 0.0])
    assert reach(task=task, settings=Settings()).within_reach
    d = result_of_plan(np.zeros((task.num_control_steps, 7)))
    (d / "task.yaml").write_text(dump_yaml(task))
    assert main(["robustness", "--result", str(d), "--samples", "1", "--engine", "mujoco",
                 "--quiet"]) == 0
    out = capsys.readouterr().out
    res = json.loads((d / "robustness.json").read_text())
    assert res["regime"]["within_reach"] and res["goal_position_W"][0] == pytest.approx(
        task.goal_position_W()[0])
    assert "ceiling" not in res and ceiling_line(res) == ""
    for text in (out, (d / "robustness.md").read_text()):
        assert "| mujoco | open-loop |" in text
        assert "ceiling" not in text.lower() and "exact model" not in text
    assert throw_ceiling(res, task=task, settings=Settings(),
                         plan_u=np.zeros((task.num_control_steps, 7))) is None


def test_the_robustness_command_prints_and_writes_the_ceilings(tmp_path, capsys, b7_plan,
                                                              result_of_plan, first_samples):
    """drake-cito robustness on the paper's goal (two samples of seed 0, MuJoCo): the
    release ceiling's rate is release.ceiling's on those samples, and the printed table,
    robustness.md and the report show it and the exact-model MPC's."""
    from drake_cito.report import build_report

    d = result_of_plan(b7_plan)
    assert main(["robustness", "--result", str(d), "--samples", "2", "--engine", "mujoco",
                 "--quiet"]) == 0
    out = capsys.readouterr().out
    res = json.loads((d / "robustness.json").read_text())
    (row,) = ceiling(task=TASK, settings=Settings(), samples=first_samples[:2],
                     engines=("mujoco",), releases=(_release_m(TASK),))["rows"]
    rel = res["ceiling"]["release"]["mujoco"]
    assert rel["success_rate"] == row["mujoco"]["success_rate"]
    ora = res["ceiling"]["oracle_mpc"]["mujoco"]
    release_line = (f"| mujoco | release ceiling (nominal launch), D = 0.179 m | "
                    f"{rel['success_rate'] * 100:.0f} % | {rel['median_error_m'] * 100:.1f} cm")
    oracle_line = (f"| mujoco | MPC, exact model | {ora['success_rate'] * 100:.0f} % | "
                   f"{ora['median_error_m'] * 100:.1f} cm")
    md = (d / "robustness.md").read_text()
    for text in (out, md):
        assert release_line in text and oracle_line in text
        assert ceiling_line(res) in text
    rob = tmp_path / "rob"  # the file alone (beside the result it would need its plan_id)
    rob.mkdir()
    (rob / "robustness.json").write_bytes((d / "robustness.json").read_bytes())
    page = build_report(rob, tmp_path / "report.html").read_text()
    assert "release ceiling (nominal launch), D = 0.179 m" in page
    assert "MPC, exact model" in page
    assert f"<td>{100 * ora['success_rate']:.0f} %</td><td>{ora['median_error_m']:.4f}" in page
