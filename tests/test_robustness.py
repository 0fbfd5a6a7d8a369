"""Perturbed worlds, the controllers that execute a plan in them, and the robustness test."""

import json

import numpy as np
import pytest

from drake_cito.cli import main
from drake_cito.control import make_controller
from drake_cito.control.mpc import PredictiveSampling
from drake_cito.control.open_loop import OpenLoop
from drake_cito.control.world import contact_share, make_world, summarize
from drake_cito.engines.base import object_pose_series
from drake_cito.execute import execute, settled_states
from drake_cito.perturbation import (
    NOMINAL,
    Perturbations,
    load_perturbations,
    sample_perturbations,
)
from drake_cito.settings import Settings
from drake_cito.task import Task


def test_samples_are_seeded_independent_and_within_their_ranges():
    p = Perturbations()
    a = sample_perturbations(p, samples=64, seed=0)
    assert a == sample_perturbations(p, samples=64, seed=0)
    assert a != sample_perturbations(p, samples=64, seed=1)
    shift = np.array([s.cube_shift_W for s in a])
    yaw = np.array([s.cube_yaw_rad for s in a])
    fric = np.array([s.friction_factor for s in a])
    mass = np.array([s.cube_mass_factor for s in a])
    torque = np.array([s.torque_factor for s in a])
    assert np.abs(shift).max() <= 0.005 and np.abs(shift).max() > 0.004
    assert np.abs(yaw).max() <= 0.05 and np.abs(fric - 1).max() <= 0.2
    assert np.abs(mass - 1).max() <= 0.2 and np.abs(torque - 1).max() <= 0.03
    assert fric.shape == (64, 3) and torque.shape == (64, 7)
    # independent draws: the friction factors of different bodies are uncorrelated
    assert abs(np.corrcoef(fric[:, 0], fric[:, 1])[0, 1]) < 0.4
    # scaling the ranges scales the same draws
    half = sample_perturbations(p.scaled(0.5), samples=64, seed=0)
    assert np.allclose(np.array([s.cube_shift_W for s in half]), 0.5 * shift)
    assert all(s.torque_factor == [1.0] * 7 for s in
               sample_perturbations(p.scaled(0.0), samples=3, seed=0))


def test_a_world_moves_the_cube_but_not_the_goal(case):
    task, settings = case
    (s,) = sample_perturbations(Perturbations(), samples=1, seed=0)
    nominal = make_world("mujoco", task=task, settings=settings, sample=NOMINAL)
    moved = make_world("mujoco", task=task, settings=settings, sample=s)
    d = moved.x0[11:13] - nominal.x0[11:13]
    assert np.allclose(d, s.cube_shift_W, atol=2e-6)  # settling differs by microns at most
    yaw = object_pose_series(moved.x0[None])["rpy_WO"][0, 2]
    assert yaw == pytest.approx(s.cube_yaw_rad, abs=1e-6)
    assert np.allclose(task.goal_position_W(), [0.979 + 0.25, 0.0, 0.097])
    # the sample's mass and friction reach the compiled model
    m0, m1 = nominal.engine.model, moved.engine.model
    cube = moved.engine.cube_body
    assert m1.body_mass[cube] == pytest.approx(m0.body_mass[cube] * s.cube_mass_factor)
    f = s.friction_factor
    mu = 2 * (0.5 * f[1]) * (0.5 * f[2]) / (0.5 * f[1] + 0.5 * f[2])  # cube on table
    assert np.isclose(m1.pair_friction[:, 0], mu).any()
    drake = make_world("drake", task=task, settings=settings, sample=s)
    cube_d, M = drake._inertia
    assert M.get_mass() == pytest.approx(0.1 * s.cube_mass_factor)


def test_contact_share_is_the_touched_part_of_the_path():
    x = np.zeros((5, 27))
    x[:, 11] = [0.0, 0.01, 0.03, 0.03, 0.07]  # steps of 1, 2, 0, 4 cm
    touching = np.array([True, True, False, False])
    assert contact_share(p_WO=x[:, 11:14], touching=touching) == pytest.approx(0.3 / 0.7)
    assert contact_share(p_WO=np.zeros((3, 3)), touching=np.array([True, True])) == 0.0


@pytest.mark.parametrize("engine", ["mujoco", "drake"])
def test_open_loop_world_is_the_execution_of_execute_py(plan_step_case, engine, b7_plan):
    """The world executor against the established execution (execute.py), nominal world
    at the plan's step: the same start (execute's settled state of that engine, exactly)
    and the same physics by two code paths."""
    task, settings = plan_step_case
    u = b7_plan
    world = make_world(engine, task=task, settings=settings, sample=NOMINAL)
    run = world.execute(OpenLoop(), u)
    x0 = settled_states(task, settings, engines=(engine,))[engine]
    assert np.array_equal(world.x0, x0) and np.array_equal(run["x"][0], x0)
    ref = execute(task=task, settings=settings, u=u, engines=(engine,))[engine]
    s = summarize(run, task=task)
    assert abs(s["final_error_m"] - ref["execution_error_m"]) < 1e-9
    assert s["first_contact_time_s"] == pytest.approx(ref["first_contact_time_s"], abs=0.011)
    assert s["contact_time_s"] > 0


@pytest.mark.parametrize("engine", ["mujoco", "drake"])
def test_repeat_only_planner_is_open_loop_bit_for_bit(case, engine, b7_plan, first_samples):
    task, settings = case
    u = b7_plan
    for s in first_samples:
        world = make_world(engine, task=task, settings=settings, sample=s)
        a = world.execute(OpenLoop(), u)
        b = world.execute(PredictiveSampling(task=task, settings=settings, samples=0), u)
        assert np.array_equal(a["x"], b["x"]) and np.array_equal(a["touching"], b["touching"])
        assert a["touching"].any()  # the plan reaches the cube: not a trivial equality
        assert len(b["stats"]["planning_time_s"]) == task.num_control_steps


def test_robustness_command_writes_json_and_figure(tmp_path, capsys, monkeypatch, b7_plan,
                                                  result_of_plan, first_samples):
    """Two samples of seed 0, open loop in MuJoCo, scales 1 and 0.5: the records are the
    first two samples' worlds executing the plan, the summary and the figure are what those
    records say (the figure read back from its matplotlib objects)."""
    import matplotlib.pyplot as plt

    figures = []
    close = plt.close
    monkeypatch.setattr(plt, "close", lambda fig=None: (figures.append(fig), close(fig)))
    d = result_of_plan(b7_plan)
    code = main(["robustness", "--result", str(d), "--samples", "2", "--engine", "mujoco",
                 "--scales", "1", "0.5", "--quiet", "--json"])
    out = capsys.readouterr().out.strip().splitlines()
    assert code == 0
    task = Task(beta=7.0)
    goal = np.array(task.object_position_W) + [*task.goal_offset_m, 0.0]  # start + offset
    res = json.loads((d / "robustness.json").read_text())
    assert res["world_physics_step_s"] == Settings().world_physics_step_s() == 0.002
    assert res["planner_step_s"] == Settings().planner_step_s() == 0.005
    rows = res["per_sample"]
    assert [r["perturbation"] for r in rows] == [s.to_json() for s in first_samples[:2]]
    ends = np.array([r["mujoco"]["open-loop"]["final_object_position_W"] for r in rows])
    world = make_world("mujoco", task=task, settings=Settings(), sample=first_samples[0])
    assert np.array_equal(ends[0], world.execute(OpenLoop(), b7_plan)["x"][-1, 11:14])
    errors = np.linalg.norm(ends - goal, axis=1)
    ok = []
    for r, err in zip(rows, errors):
        rec = r["mujoco"]["open-loop"]
        assert rec["final_error_m"] == pytest.approx(err, rel=0, abs=1e-15)
        ok.append(err <= task.success_tolerance_m
                  and rec["final_orientation_error_rad"] <= task.orientation_tolerance_rad)
        assert rec["success"] == ok[-1]
    line = json.loads(out[-1])
    assert line["controller"] == "open-loop" and line["samples"] == 2 and line["seed"] == 0
    assert line["mujoco"] == {"success_rate": np.mean(ok), "median_error_m": np.median(errors),
                              "worst_error_m": errors.max()}
    assert res["summary"]["mujoco"]["open-loop"]["success_rate"] == np.mean(ok)
    assert [c["scale"] for c in res["scale_curve"]] == [1.0, 0.5]
    assert res["scale_curve"][0]["mujoco"]["open-loop"] == np.mean(ok)  # scale 1: the test
    # The figure: a panel of the ends about the goal [cm] with the 2 cm circle, its title
    # the success rate; a panel of the success rate [%] over the scale.
    (fig,) = figures
    panel, curve = fig.axes
    assert panel.get_title() == f"mujoco, open-loop: {100 * np.mean(ok):.0f} %"
    (circle,) = panel.patches
    assert circle.get_radius() == pytest.approx(100 * task.success_tolerance_m)
    drawn = np.vstack([c.get_offsets() for c in panel.collections if len(c.get_offsets())])
    np.testing.assert_allclose(np.sort(drawn, axis=0), np.sort(100 * (ends - goal)[:, :2],
                                                               axis=0), rtol=0, atol=1e-9)
    (line_curve,) = curve.get_lines()
    np.testing.assert_array_equal(line_curve.get_xdata(), [0.5, 1.0])
    np.testing.assert_array_equal(line_curve.get_ydata(), [
        100 * c["mujoco"]["open-loop"] for c in res["scale_curve"][::-1]])
    assert curve.get_title() == "2 samples, seed 0"
    from matplotlib.image import imread

    pixels = imread(d / "robustness.png")[..., :3]  # robustness_plot: 3.4 x 3.6 in a panel
    panels = len(res["engines"]) * len(res["controllers"]) + 1  # and the scale curve
    assert pixels.shape[:2] == (round(3.6 * 110), round(3.4 * panels * 110))  # at 110 dpi
    # the report shows the table and the figure
    from drake_cito.report import build_report

    rob = tmp_path / "rob"
    rob.mkdir()
    for name in ("robustness.json", "robustness.png"):
        (rob / name).write_bytes((d / name).read_bytes())
    page = build_report(rob, tmp_path / "report.html").read_text()
    assert "Robustness: each plan executed in perturbed worlds" in page
    assert f"{100 * line['mujoco']['success_rate']:.0f} %" in page and "robustness.png" in page


_BAD = {
    "unknown perturbation field": (["--perturbations", "P"], "cube_shiftt_m: 0.01\n",
                                   "cube_shiftt_m"),
    "negative range": (["--perturbations", "P"], "cube_yaw_rad: -0.1\n", "cube_yaw_rad"),
    "factor range of 1": (["--perturbations", "P"], "torque_factor_range: 1.0\n",
                          "torque_factor_range"),
    "zero samples": (["--samples", "0"], None, "--samples"),
    "unknown controller": (["--controller", "pid"], None, "--controller"),
    "unknown planner": (["--controller", "mpc", "--planner-engine", "bullet"], None,
                        "--planner-engine"),
}


def _exit_code(argv) -> int:
    """main's exit code, also where argparse exits (SystemExit) before main returns."""
    try:
        return main(argv)
    except SystemExit as e:
        return e.code


@pytest.mark.parametrize("case_name", sorted(_BAD))
def test_robustness_rejects_bad_input_with_one_line(tmp_path, capsys, case_name, b7_plan,
                                                    result_of_plan):
    args, text, word = _BAD[case_name]
    d = result_of_plan(b7_plan)
    if text is not None:
        (tmp_path / "p.yaml").write_text(text)
        args = [str(tmp_path / "p.yaml") if a == "P" else a for a in args]
    assert _exit_code(["robustness", "--result", str(d), *args]) == 2
    err = capsys.readouterr().err
    assert word in err and len(err.strip().splitlines()) == 1
    assert not (d / "robustness.json").exists()


def test_bad_perturbations_and_controllers_in_python():
    with pytest.raises(ValueError, match="friction_factor_range"):
        load_perturbations(friction_factor_range=float("nan"))
    with pytest.raises(ValueError, match="samples"):
        sample_perturbations(Perturbations(), samples=0, seed=0)
    with pytest.raises(ValueError, match="controller"):
        make_controller("pid", task=Task(beta=7.0), settings=Settings())
    with pytest.raises(ValueError, match="planner engine"):
        make_controller("mpc", task=Task(beta=7.0), settings=Settings(), planner_engine="x")


@pytest.mark.parametrize("flag", [[], ["--no-robustness"]])
def test_solve_runs_a_small_robustness_set_unless_told_not_to(tmp_path, monkeypatch, flag, b7_plan,
                                                              result_of_plan):
    """cmd_solve's hook on its result (the solve itself replaced by a stored plan)."""
    import drake_cito.robustness
    import drake_cito.run

    def fake_run(*, task, settings, engine, output, method):
        result_of_plan(b7_plan)
        return {"status": "met", "success": True, "solver_status": "target_met",
                "produced_by": "polish[0]", "cost": 0.0,
                "discovery": {"solver_status": "converged"}, "failed_stages": [],
                "total_time_s": 0.0, "position_error_m": 0.0, "physical_inaccuracy_Ns": 0.0,
                "execution": {}, "interrupted": False}

    monkeypatch.setattr(drake_cito.run, "run", fake_run)
    monkeypatch.setattr(drake_cito.robustness, "SOLVE_SAMPLES", 1)
    out = tmp_path / "result"
    assert main(["solve", "--beta", "7", "--engine", "mujoco", "--output", str(out),
                 *flag]) == 0
    if flag:
        assert not (out / "robustness.json").exists()
    else:
        res = json.loads((out / "robustness.json").read_text())
        assert res["samples"] == 1 and res["controllers"] == ["open-loop"]
        assert set(res["summary"]) == {"drake", "mujoco"}


def test_an_mpc_whose_model_is_the_world_ends_no_worse_than_open_loop(plan_step_case, b7_plan,
                                                                      first_samples,
                                                                      task_cost):
    """In worlds whose only perturbation is the start (each of the first four samples of
    seed 0's cube shift and yaw, observed without noise; friction, mass and torques
    nominal, the worlds at the plan's step) the MPC's planner is the world's model: its
    torque factor estimate stays 1,
    its first replan scores the plan as open loop executes it, and each replan keeps the
    cheapest, so in every world the task cost at the end is no higher than open loop's.
    Measured: open loop 0.6-3.8 cm and 0.05-0.27 rad from the goal, missing in three; the
    MPC within 0.9 cm and 0.03 rad in all four."""
    from drake_cito.perturbation import Sample

    task, settings = plan_step_case
    for i, s in enumerate(first_samples):
        start = Sample(cube_shift_W=s.cube_shift_W, cube_yaw_rad=s.cube_yaw_rad)
        world = make_world("mujoco", task=task, settings=settings, sample=start)
        a = summarize(world.execute(OpenLoop(), b7_plan), task=task)
        mpc = PredictiveSampling(task=task, settings=settings, seed=i)
        b = summarize(world.execute(mpc, b7_plan), task=task)
        np.testing.assert_allclose(mpc.stats()["torque_factor_estimate"], np.ones(7),
                                   rtol=0, atol=1e-9)
        assert task_cost(task, b) <= task_cost(task, a) + 1e-9, (i, a, b)
        assert b["success"], (i, b)  # the measured outcome (docstring)


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="the robustness targets need plans that keep contact; "
                   "measured on the strikes: open loop 6-9 %, MPC 9-31 % (README)")
@pytest.mark.parametrize("engine", ["mujoco", "drake"])
@pytest.mark.parametrize("beta", [5, 6, 7])
def test_the_six_physical_cases_meet_the_robustness_targets(tmp_path, engine, beta):
    """VSCM at beta = 5, 6, 7 solved on each engine, then the standard set (32 samples,
    seed 0) in both worlds: open loop >= 50 % and MPC >= 90 % success (the README's
    robustness targets)."""
    from drake_cito.result import load_result
    from drake_cito.robustness import robustness

    assert main(["solve", "--contact-model", "vscm", "--beta", str(beta), "--engine", engine,
                 "--no-robustness", "--output", str(tmp_path)]) == 0
    _, arrays, task, settings = load_result(tmp_path)
    res = robustness(task=task, settings=settings, plan_u=arrays["u"],
                     controllers=["open-loop", "mpc"], samples=32, seed=0)
    for world in ("drake", "mujoco"):
        assert res["summary"][world]["open-loop"]["success_rate"] >= 0.5, world
        assert res["summary"][world]["mpc"]["success_rate"] >= 0.9, world


def test_the_figure_keeps_far_misses_on_its_panels():
    """robustness_plot.placed: nine points near the goal and one miss 1.5 m away. The
    axes follow the near ones (the 90th percentile), the far miss is flagged and drawn
    on the edge, and every drawn point lies inside the axes."""
    from drake_cito.robustness_plot import placed

    rng = np.random.default_rng(3)
    xy = np.vstack([rng.uniform(-3.0, 3.0, size=(9, 2)), [[150.0, -20.0]]])
    shown, out, lim = placed(xy, 2.0)
    assert out.tolist() == [False] * 9 + [True]
    assert 6.0 <= lim < 20.0
    assert np.abs(shown).max() < lim
    np.testing.assert_array_equal(shown[:9], xy[:9])
    # on the edge, in its own direction (150, -20) from the goal
    np.testing.assert_allclose(shown[9], 0.97 * lim * np.array([1.0, -20.0 / 150.0]))
    # a point just inside the axes stays where it is
    near = np.vstack([xy[:9], [[0.99 * lim, 0.0]]])
    shown2, out2, lim2 = placed(near, 2.0)
    assert not out2.any() and lim2 == lim
    np.testing.assert_array_equal(shown2, near)
