"""scripts/bench_robustness.py: its arguments, and a reduced goal set on a real Dask
LocalCluster (one worker) whose numbers are the robustness test's own."""

import dataclasses
import json

import numpy as np
import pytest

from drake_cito.control.reach import reach
from drake_cito.robustness import robustness
from drake_cito.settings import ENGINES, Settings
from drake_cito.task import Task

PNG = b"\x89PNG\r\n\x1a\n"  # a PNG file's first bytes


@pytest.mark.parametrize("args, word", [
    (["--goals", "0.1"], "argument --goals: a goal is x,y or x,y,yaw"),
    (["--goals", "0.1,0,0;0.1,up,0"], "got '0.1,up,0'"),
    (["--goals", "0.1,0,0,0"], "got '0.1,0,0,0'"),
    (["--goals", "0.1,0,nan"], "goal_yaw_rad"),
    (["--betas", "-1"], "beta must be"),
    (["--samples", "0"], "--samples must be an integer >= 1"),
    (["--seeds", "-2"], "--seed must be an integer >= 0"),
    (["--controller", "pull"], "argument --controller"),
    (["--world-time-step", "-0.001"], "--world-time-step: world_time_step_s must be"),
    (["--world-time-step", "0"], "--world-time-step: world_time_step_s must be"),
    (["--figure", "suite.pdf"], "--figure: a .png file, got suite.pdf"),
    (["--from-json", "suite.json"], "give --figure FILE.png with it"),
    (["--figure", "s.png", "--from-json", "no/such.json"], "--from-json: cannot read"),
])
def test_bad_arguments_are_one_line_and_exit_2(args, word, script_error_line):
    """Nothing runs: one line naming the argument on stderr, exit 2."""
    line = script_error_line("bench_robustness", args)
    assert word in line and line.startswith("bench_robustness.py: error: "), line


def test_the_goal_set_and_its_parsing(script_module):
    mod = script_module("bench_robustness")
    assert len(mod.GOALS) == 7 and (0.10, 0.0, 0.15) in mod.GOALS
    assert mod._goals("0.1,0.025;0.05,0,-0.2") == [(0.1, 0.025, 0.0), (0.05, 0.0, -0.2)]
    t = mod.case_task([0.1, -0.025, 0.15], 6)
    assert (t.beta, t.goal_offset_m, t.goal_yaw_rad, t.contact_model) == (
        6.0, [0.1, -0.025], 0.15, "vscm")


def test_the_pooled_rate_weighs_each_case_by_its_samples(script_module):
    pooled = script_module("bench_robustness").pooled
    assert pooled([{"samples": 2, "success_rate": 0.5},
                   {"samples": 1, "success_rate": 1.0}]) == pytest.approx(2 / 3, abs=1e-15)
    assert pooled([]) is None


def test_the_planning_time_is_the_median_over_every_replan(script_module):
    """Replans of 10, 20, 30 ms in one case's executions and 40 ms in another's: 25 ms over
    the replans (the median of the cases' medians would be 30 ms). The robustness test
    keeps each replan's time when asked (``aggregate``), and only then."""
    import argparse

    from drake_cito.robustness import aggregate

    mod = script_module("bench_robustness")
    run = {"final_error_m": 0.01, "finite": True, "success": True, "contact_share": 0.5}
    block = aggregate([{**run, "_planning_time_s": [0.01, 0.03]},
                       {**run, "_planning_time_s": [0.02]}], control_period_s=0.05,
                      keep_times=True)
    assert block["planning_time_s"] == [0.01, 0.03, 0.02]
    assert "planning_time_s" not in aggregate([{**run, "_planning_time_s": [0.01]}],
                                              control_period_s=0.05)
    blocks = {e: {"samples": 1, "success_rate": 1.0} for e in ENGINES}
    rows = [{"goal": [0.1, 0.0, 0.0], "beta": 7.0, "seed": s, "error": None, **blocks,
             "planning_time_s": t} for s, t in ((0, block["planning_time_s"]), (1, [0.04]))]
    args = argparse.Namespace(controller="mpc", samples=1, solve=False, world_time_step=0.003)
    res = mod.report(rows, args)
    assert res["median_step_s"] == pytest.approx(0.025, abs=1e-15)
    # the bound asked for, and the step the worlds took: four of 2.5 ms in the 10 ms step
    assert res["world_time_step_s"] == 0.003 and res["world_physics_step_s"] == 0.0025
    assert res["planner_step_s"] == 0.005  # the contact-implicit MPC's: two in 10 ms
    assert all("planning_time_s" not in c for c in res["cases"])


def test_a_reduced_goal_set_on_a_local_cluster(tmp_path, capsys, monkeypatch, script_module):
    """Three goals at beta = 7, seed 0, one sample, the push, the worlds' physics at 5 ms
    (--world-time-step): the case whose robustness test
    raises (here, the 0.12 m goal) is a row saying why and the others ran. Each case's
    worlds hold exactly what ``robustness`` gives for that task and sample, called here
    (the same numbers to the last bit, and the goal's regime); the pooled rates are the
    mean over the cases that ran (one sample each), the failed one left out; the push
    does not plan (median_step_s None). Each world keeps every sample's final cube
    centre (x, y) and success as ``robustness`` recorded them, and the figure is written."""
    pytest.importorskip("distributed", reason="the [cluster] extra (Dask distributed)")
    mod = script_module("bench_robustness")
    real = mod.robustness

    def failing_far(**kwargs):  # pickled with the case's function onto the worker
        if kwargs["task"].goal_offset_m[0] == 0.12:
            raise RuntimeError("no world for this goal")
        return real(**kwargs)

    monkeypatch.setattr(mod, "robustness", failing_far)
    out = tmp_path / "bench.json"
    assert mod.main(["--samples", "1", "--betas", "7", "--seeds", "0", "--goals",
                     "0.10,0,0;0.10,0,0.15;0.12,0,0", "--workers", "1", "--controller",
                     "push", "--world-time-step", "0.005", "--json", str(out),
                     "--figure", str(tmp_path / "suite.png")]) == 0
    assert (tmp_path / "suite.png").read_bytes()[:8] == PNG
    printed = capsys.readouterr().out
    assert sum(line.startswith("[bench] ") for line in printed.splitlines()) == 3
    res = json.loads(out.read_text())
    cases = res["cases"]
    assert [(c["goal"], c["beta"], c["seed"]) for c in cases] == [
        ([0.1, 0.0, 0.0], 7.0, 0), ([0.1, 0.0, 0.15], 7.0, 0), ([0.12, 0.0, 0.0], 7.0, 0)]
    ran, failed = cases[:2], cases[2]
    assert failed["error"] == "RuntimeError: no world for this goal"
    assert "drake" not in failed and res["failed_cases"] == 1
    assert res["world_time_step_s"] == res["world_physics_step_s"] == 0.005
    settings = dataclasses.replace(Settings(), workers=1, world_time_step_s=0.005)
    for c in ran:
        assert c["error"] is None
        task = Task(beta=7.0, goal_offset_m=c["goal"][:2], goal_yaw_rad=c["goal"][2])
        direct = robustness(task=task, settings=settings,
                            plan_u=np.zeros((task.num_control_steps, 7)),
                            controllers=["push"], samples=1, seed=0)
        regime = reach(task=task, settings=settings).regime
        assert c["goal_position_W"] == direct["goal_position_W"]
        for e in ENGINES:
            ends = [r[e]["push"] for r in direct["per_sample"]]
            assert c[e] == {**direct["summary"][e]["push"], "regime": regime,
                            "final_xy_m": [s["final_object_position_W"][:2] for s in ends],
                            "sample_success": [s["success"] for s in ends]}, (c["goal"], e)
            assert len(c[e]["final_xy_m"][0]) == 2
            assert 0.0 <= c[e]["contact_share"] <= 1.0
    for e in ENGINES:
        rates = [c[e]["success_rate"] for c in ran]
        assert res[e]["success_rate"] == sum(rates) / len(rates)
        assert res[e]["cases_below"] == sum(r < 0.8 for r in rates)
    assert res["median_step_s"] is None and res["machine"]["cores"] >= 1
    # The yaw is the case's: the two goals at 0.10 m end apart.
    assert ran[0]["mujoco"]["median_error_m"] != ran[1]["mujoco"]["median_error_m"]
    assert "| 0.1, 0 | 0.15 | 7 | 0 |" in printed and "pooled success rate" in printed


def test_every_case_failed_exits_1(tmp_path, capsys, monkeypatch, script_module):
    pytest.importorskip("distributed", reason="the [cluster] extra (Dask distributed)")
    mod = script_module("bench_robustness")

    def no_world(**kwargs):
        raise RuntimeError("no world")

    monkeypatch.setattr(mod, "robustness", no_world)
    out = tmp_path / "bench.json"
    assert mod.main(["--samples", "1", "--betas", "7", "--seeds", "0", "--goals", "0.1,0",
                     "--workers", "1", "--json", str(out)]) == 1
    res = json.loads(out.read_text())
    assert [c["error"] for c in res["cases"]] == ["RuntimeError: no world"]
    assert res["drake"]["success_rate"] is None and res["failed_cases"] == 1


def _suite_json(goal_W) -> dict:
    """A suite's JSON of two goals: two cases at (0.10, 0, 0) (three samples per world: in
    Drake one success, a near miss and a miss 1.5 m away; in MuJoCo two successes and a
    diverged sample) and one failed case at (0.05, 0, 0.15)."""
    gx, gy = goal_W[:2]

    def world(xy, ok):
        return {"samples": len(ok), "success_rate": sum(ok) / len(ok), "final_xy_m": xy,
                "sample_success": ok}

    return {"cases": [
        {"goal": [0.1, 0.0, 0.0], "beta": 7.0, "seed": 0, "error": None,
         "drake": world([[gx + 0.005, gy], [gx + 0.03, gy - 0.01]], [True, False]),
         "mujoco": world([[gx, gy + 0.001], None], [True, False])},
        {"goal": [0.1, 0.0, 0.0], "beta": 7.0, "seed": 1, "error": None,
         "drake": world([[gx + 1.5, gy]], [False]),
         "mujoco": world([[gx - 0.004, gy]], [True])},
        {"goal": [0.05, 0.0, 0.15], "beta": 7.0, "seed": 0, "error": "RuntimeError: no world"},
    ]}


def test_the_figure_is_drawn_from_a_stored_json(tmp_path, capsys, monkeypatch, script_module):
    """--figure with --from-json runs no case. One panel per goal: every sample that did
    not diverge is drawn (Drake 3, MuJoCo 2 of 3) about the goal [cm], the far miss on the
    edge, successes told apart; the circle is the Task's tolerance; each title has the goal
    and the pooled success per world (Drake 1 of 3, MuJoCo 2 of 3); the failed goal's
    panel is empty. A JSON without the final positions is bad input."""
    import matplotlib.pyplot as plt
    from matplotlib.image import imread

    from drake_cito import robustness_plot

    mod = script_module("bench_robustness")
    task = mod.case_task([0.1, 0.0, 0.0], 7.0)
    goal = task.goal_position_W()
    res = _suite_json(goal)
    src, png = tmp_path / "suite.json", tmp_path / "suite.png"
    src.write_text(json.dumps(res))
    figures, close = [], plt.close
    monkeypatch.setattr(plt, "close", lambda fig=None: (figures.append(fig), close(fig)))
    monkeypatch.setattr(mod, "run_cases", None)  # calling it would fail the test
    assert mod.main(["--figure", str(png), "--from-json", str(src)]) == 0
    assert png.read_bytes()[:8] == PNG
    assert imread(png).shape[:2] == (round(3.6 * 110), round(3.4 * 2 * 110))  # 2 panels
    (fig,) = figures
    first, second = fig.axes[:2]
    assert first.get_title() == "goal (0.1 m, 0 m, 0 rad)\ndrake 33 %, mujoco 67 %"
    assert second.get_title() == "goal (0.05 m, 0 m, 0.15 rad)\ndrake -, mujoco -"
    (circle,) = first.patches
    assert circle.get_radius() == pytest.approx(100 * task.success_tolerance_m, abs=1e-12)
    assert sum(len(c.get_offsets()) for c in second.collections) == 0

    drawn = robustness_plot.plot_goal_set(mod.figure_panels(res), tmp_path / "again.png")
    d, m = drawn[0]["drake"], drawn[0]["mujoco"]
    samples = sum(len(c[e]["final_xy_m"]) for c in res["cases"][:2] for e in ENGINES)
    assert len(d["xy"]) + len(m["xy"]) + d["diverged"] + m["diverged"] == samples == 6
    assert (len(d["xy"]), d["diverged"], len(m["xy"]), m["diverged"]) == (3, 0, 2, 1)
    assert d["success"].tolist() == [True, False, False]
    assert m["success"].tolist() == [True, True]
    assert d["beyond"].tolist() == [False, False, True]
    np.testing.assert_allclose(d["xy"][:2], [[0.5, 0.0], [3.0, -1.0]], rtol=0, atol=1e-9)
    np.testing.assert_allclose(m["xy"], [[0.0, 0.1], [-0.4, 0.0]], rtol=0, atol=1e-9)
    assert d["xy"][2, 0] > 3.0 and d["xy"][2, 1] == pytest.approx(0.0, abs=1e-9)
    drawn_points = sum(len(c.get_offsets()) for c in first.collections)
    assert drawn_points == 5
    assert [(len(b["xy"]), b["diverged"]) for b in drawn[1].values()] == [(0, 0)] * 2

    del res["cases"][0]["mujoco"]["final_xy_m"]  # a JSON written before they were kept
    src.write_text(json.dumps(res))
    capsys.readouterr()
    with pytest.raises(SystemExit) as e:
        mod.main(["--figure", str(png), "--from-json", str(src)])
    err = capsys.readouterr().err.strip().splitlines()
    assert e.value.code == 2 and len(err) == 1 and "no final positions" in err[0], err
