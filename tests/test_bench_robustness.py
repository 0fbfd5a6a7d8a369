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


@pytest.mark.parametrize("args, word", [
    (["--goals", "0.1"], "argument --goals: a goal is x,y or x,y,yaw"),
    (["--goals", "0.1,0,0;0.1,up,0"], "got '0.1,up,0'"),
    (["--goals", "0.1,0,0,0"], "got '0.1,0,0,0'"),
    (["--goals", "0.1,0,nan"], "goal_yaw_rad"),
    (["--betas", "-1"], "beta must be"),
    (["--samples", "0"], "--samples must be an integer >= 1"),
    (["--seeds", "-2"], "--seed must be an integer >= 0"),
    (["--controller", "pull"], "argument --controller"),
])
def test_bad_arguments_are_one_line_and_exit_2(args, word, capsys, script_module):
    """Nothing runs: one line naming the argument on stderr, exit 2."""
    with pytest.raises(SystemExit) as e:
        script_module("bench_robustness").main(args)
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert e.value.code == 2 and len(lines) == 1 and word in lines[0], cap.err
    assert lines[0].startswith("bench_robustness.py: error: ") and cap.out == ""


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
    args = argparse.Namespace(controller="mpc", samples=1, solve=False)
    res = mod.report(rows, args)
    assert res["median_step_s"] == pytest.approx(0.025, abs=1e-15)
    assert all("planning_time_s" not in c for c in res["cases"])


def test_a_reduced_goal_set_on_a_local_cluster(tmp_path, capsys, monkeypatch, script_module):
    """Three goals at beta = 7, seed 0, one sample, the push: the case whose robustness test
    raises (here, the 0.12 m goal) is a row saying why and the others ran. Each case's
    worlds hold exactly what ``robustness`` gives for that task and sample, called here
    (the same numbers to the last bit, and the goal's regime); the pooled rates are the
    mean over the cases that ran (one sample each), the failed one left out; the push
    does not plan (median_step_s None)."""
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
                     "0.10,0,0;0.10,0,0.15;0.12,0,0", "--workers", "1",
                     "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert sum(line.startswith("[bench] ") for line in printed.splitlines()) == 3
    res = json.loads(out.read_text())
    cases = res["cases"]
    assert [(c["goal"], c["beta"], c["seed"]) for c in cases] == [
        ([0.1, 0.0, 0.0], 7.0, 0), ([0.1, 0.0, 0.15], 7.0, 0), ([0.12, 0.0, 0.0], 7.0, 0)]
    ran, failed = cases[:2], cases[2]
    assert failed["error"] == "RuntimeError: no world for this goal"
    assert "drake" not in failed and res["failed_cases"] == 1
    settings = dataclasses.replace(Settings(), workers=1)
    for c in ran:
        assert c["error"] is None
        task = Task(beta=7.0, goal_offset_m=c["goal"][:2], goal_yaw_rad=c["goal"][2])
        direct = robustness(task=task, settings=settings,
                            plan_u=np.zeros((task.num_control_steps, 7)),
                            controllers=["push"], samples=1, seed=0)
        regime = reach(task=task, settings=settings).regime
        for e in ENGINES:
            assert c[e] == {**direct["summary"][e]["push"], "regime": regime}, (c["goal"], e)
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
