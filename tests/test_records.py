"""What result.json records: the reported plan's own numbers, success, Ctrl-C.

Most tests here run a tiny physical solve on MuJoCo (four SNOPT iterations, searches of
four samples and twelve iterations, one worker): the plumbing, not the push; its plans
miss the tolerances by centimetres.
"""

import json
import signal
import subprocess
import sys

import numpy as np
import pytest

from drake_cito.settings import (
    PhysicalSettings,
    SearchSettings,
    Settings,
    SolverSettings,
    validate_settings,
)
from drake_cito.task import Task

TINY_SEARCH = {"samples": 4, "iterations": 12, "stall_iterations": 0}
_FLOW = "{" + ", ".join(f"{k}: {v}" for k, v in TINY_SEARCH.items()) + "}"
TINY_YAML = f"""workers: 1
solver:
  max_iterations: 4
physical:
  starts: 2
  reach: {_FLOW}
  polish: {_FLOW}
  robust_search: {_FLOW}
"""


def _tiny(max_iterations: int = 4, **physical) -> Settings:
    s = SearchSettings(**TINY_SEARCH)
    return Settings(workers=1, solver=SolverSettings(max_iterations=max_iterations),
                    physical=PhysicalSettings(reach=s, polish=s, robust_search=s,
                                              **physical))


@pytest.fixture(scope="module")
def tiny_result(tmp_path_factory):
    """The tiny physical solve through the CLI: (result dir, result.json, exit code)."""
    from drake_cito.cli import main

    d = tmp_path_factory.mktemp("tiny")
    (d / "tiny.yaml").write_text(TINY_YAML)
    code = main(["solve", "--contact-model", "vscm", "--beta", "7", "--engine", "mujoco",
                 "--no-robustness", "--settings", str(d / "tiny.yaml"),
                 "--output", str(d / "out")])
    return d / "out", json.loads((d / "out" / "result.json").read_text()), code


def _reported_discovery_cost(hist: np.ndarray, tolerance: float) -> float:
    """The discovery cost ``solve._choose`` reports, from discovery_cost_history's rows
    (evaluation, elapsed s, cost, violation): the best feasible cost if any evaluation was
    feasible (the final iterate is reported only when no worse), else NaN (then the
    reported iterate is the solver's final one or the initial guess: some row's cost)."""
    feasible = np.isfinite(hist[:, 2]) & (hist[:, 3] <= tolerance)
    return float(hist[feasible, 2].min()) if feasible.any() else float("nan")


def _check_the_arrays_and_discovery(d, info):
    """trajectory.npz's final cube position is the top level's, and discovery's cost is
    the one its history says was reported."""
    from drake_cito.result import load_result

    _, arrays, _, settings = load_result(d)
    np.testing.assert_allclose(arrays["x"][-1, 11:14], info["final_object_position_W"],
                               rtol=0, atol=1e-12)
    hist = arrays["discovery_cost_history"]
    assert hist.shape == (info["discovery"]["evaluations"], 4)
    best = _reported_discovery_cost(hist, settings.solver.feasibility_tolerance)
    cost = info["discovery"]["cost"]
    if np.isfinite(best):
        assert cost == pytest.approx(best, rel=1e-12, abs=0)
    else:
        assert np.any(np.isclose(hist[:, 2], cost, rtol=1e-12, atol=0))


# -- success -----------------------------------------------------------------------

def test_a_stall_is_a_success_only_after_real_progress():
    from drake_cito.solve import PROGRESS_FRACTION, succeeded

    ok = {"violation": 0.0, "initial_cost": 1000.0, "tolerance": 1e-5}
    assert succeeded("stalled", cost=PROGRESS_FRACTION * 1000.0, **ok)
    assert not succeeded("stalled", cost=999.0, **ok)  # the cost hardly moved
    assert succeeded("converged", cost=999.0, **ok)  # the solver's own optimum
    assert not succeeded("converged", cost=1.0, violation=1e-3, initial_cost=1e3,
                         tolerance=1e-5)  # infeasible
    for status in ("iteration_limit", "time_limit", "interrupted", "failed"):
        assert not succeeded(status, cost=1.0, **ok)


def test_a_stall_from_zero_torques_without_a_push_is_not_a_success():
    """CCCM, beta = 5 on MuJoCo: from zero torques the cost stays at 1e4 (the cube does
    not move; measured 10000.0019 to 10000.0019 over 21 evaluations with a stall window of
    5). The stall rule ends the solve; it used to count as success."""
    from drake_cito.engines import make_engine
    from drake_cito.program import Problem
    from drake_cito.solve import solve

    task = Task(beta=5.0, contact_model="cccm")
    settings = Settings(workers=1, solver=SolverSettings(stall_evaluations=2))
    problem = Problem(task, settings, make_engine("mujoco", task, settings))
    sol = solve(problem)
    first = problem.stats.history[0][2]
    assert sol.status == "stalled"
    assert sol.cost > 0.99 * first  # no real progress
    assert sol.success is False


# -- the starts' settings ------------------------------------------------------------

def test_the_forced_reach_and_the_alternative_discovery_are_settings():
    from drake_cito.stages.physical import search_stages

    cfg = PhysicalSettings()
    assert (cfg.forced_reach_start, cfg.alternative_discovery_start) == (1, 2)
    for forced in (-1, 0, 2):
        s = Settings(physical=PhysicalSettings(forced_reach_start=forced))
        assert [search_stages(s, seed)[0].always for seed in range(3)] == [
            seed == forced for seed in range(3)]
    for key in ("forced_reach_start", "alternative_discovery_start"):
        for bad in (-2, 1.5, True, "1"):
            with pytest.raises(ValueError, match=f"physical.{key}"):
                validate_settings(Settings(physical=PhysicalSettings(**{key: bad})))


@pytest.mark.slow
def test_the_alternative_discovery_runs_on_the_solving_engine():
    """search_engine "solving" used to reach make_engine as it is, which raised, and the
    alternative start failed silently. Here it is the only start."""
    from drake_cito.method import run_method

    settings = _tiny(max_iterations=2, search_engine="solving", starts=1,
                     alternative_discovery_start=0, robust=False)
    out = run_method(method="physical", task=Task(beta=7.0), settings=settings,
                     engine="mujoco", say=False)
    alt = out.records[1]
    assert [r.name for r in out.records] == ["discovery", "discovery_alt", "reach", "polish"]
    assert alt.status != "failed", alt.note
    assert alt.engines == ["mujoco"] and alt.start == 0 and "ipopt" in alt.note
    assert out.records[3].start == 0 and out.produced_by == "polish[0]"
    assert not out.failed


# -- the top level is the reported plan's ---------------------------------------------

def test_the_top_level_describes_the_reported_plan(tiny_result):
    d, info, code = tiny_result
    assert code == 0
    rec = [s for s in info["stages"] if s["label"] == info["produced_by"]]
    assert len(rec) == 1 and rec[0]["name"] in ("polish", "robust")
    rec = rec[0]
    assert info["solver"] == "elitist_search"
    assert info["solver_status"] == rec["status"]
    assert info["cost"] == rec["cost_after"]
    assert info["evaluations"] == rec["rollouts"] and info["iterations"] == rec["iterations"]
    assert info["solve_time_s"] == rec["time_s"]
    assert info["max_constraint_violation"] is None and info["time_share"] is None
    # Discovery's solver fields are in a block of their own, and match its stage record.
    disc, first = info["discovery"], info["stages"][0]
    assert first["label"] == "discovery"
    assert disc["solver"] == "snopt" and disc["solver_status"] == first["status"]
    assert disc["cost"] == first["cost_after"] and disc["evaluations"] == first["rollouts"]
    assert disc["cost"] != info["cost"]
    hist = np.load(d / "trajectory.npz")["discovery_cost_history"]
    assert len(hist) == disc["evaluations"]
    # A physical plan: the top level's pose and error are its execution on the solving
    # engine (virtual force off, from that engine's settled state).
    assert info["virtual_force"] is False and info["engine"] == "mujoco"
    own = info["execution"][info["engine"]]
    assert abs(info["position_error_m"] - own["execution_error_m"]) <= 1e-9
    np.testing.assert_allclose(info["final_object_position_W"],
                               own["final_object_position_W"], rtol=0, atol=1e-9)
    _check_the_arrays_and_discovery(d, info)


def _execution(position_m: float, orientation_rad: float = 0.01) -> dict:
    finite = bool(np.isfinite(position_m) and np.isfinite(orientation_rad))
    return {"finite": finite, "execution_error_m": position_m,
            "execution_orientation_error_rad": orientation_rad}


def test_task_criteria_judge_each_engine_on_position_and_orientation():
    """run.task_criteria on made-up executions (MuJoCo the solving engine): the position
    within success_tolerance_m there and cross_engine_tolerance_m in the other engine,
    the orientation within orientation_tolerance_rad in both; NaN meets nothing."""
    from drake_cito.run import task_criteria

    task = Task(beta=7.0)
    assert (task.success_tolerance_m, task.cross_engine_tolerance_m) == (0.02, 0.03)
    assert task.orientation_tolerance_rad < 0.06

    def judge(drake: dict, mujoco: dict) -> tuple[dict, bool]:
        crit = task_criteria(task, "mujoco", {"drake": drake, "mujoco": mujoco})
        return crit, all(c["position_met"] and c["orientation_met"] for c in crit.values())

    crit, met = judge(_execution(0.01), _execution(0.01))
    assert met
    assert crit["mujoco"]["position_tolerance_m"] == task.success_tolerance_m
    assert crit["drake"]["position_tolerance_m"] == task.cross_engine_tolerance_m
    assert all(c["orientation_tolerance_rad"] == task.orientation_tolerance_rad
               for c in crit.values())
    # The position is fine, the cube turned 0.06 rad: not met, in either engine.
    for engine in ("drake", "mujoco"):
        runs = {"drake": _execution(0.01), "mujoco": _execution(0.01)}
        runs[engine] = _execution(0.01, 0.06)
        crit, met = judge(**runs)
        assert crit[engine]["position_met"] and not crit[engine]["orientation_met"]
        assert not met, engine
    # 0.025 m: within the other engine's tolerance, not the solving engine's.
    crit, met = judge(_execution(0.025), _execution(0.01))
    assert crit["drake"]["position_met"] and crit["drake"]["orientation_met"] and met
    crit, met = judge(_execution(0.01), _execution(0.025))
    assert not crit["mujoco"]["position_met"] and crit["mujoco"]["orientation_met"]
    assert not met
    # An execution that blew up (NaN) meets no criterion, wherever it happened.
    for engine in ("drake", "mujoco"):
        runs = {"drake": _execution(0.01), "mujoco": _execution(0.01)}
        runs[engine] = _execution(float("nan"), float("nan"))
        crit, met = judge(**runs)
        assert not crit[engine]["position_met"] and not crit[engine]["orientation_met"]
        assert not met, engine
    crit, met = judge(_execution(float("nan"), 0.01), _execution(0.01))
    assert not crit["drake"]["position_met"] and not crit["drake"]["orientation_met"]
    assert not met


def test_success_uses_every_task_criterion(tiny_result):
    _, info, _ = tiny_result
    task = Task(beta=7.0)
    crit = info["task_criteria"]
    assert set(crit) == {"drake", "mujoco"}
    assert crit["mujoco"]["position_tolerance_m"] == task.success_tolerance_m
    assert crit["drake"]["position_tolerance_m"] == task.cross_engine_tolerance_m
    for name, c in crit.items():
        e = info["execution"][name]
        assert c["position_error_m"] == e["execution_error_m"]
        assert c["orientation_error_rad"] == e["execution_orientation_error_rad"]
        assert c["orientation_tolerance_rad"] == task.orientation_tolerance_rad
        assert c["position_met"] == (e["execution_error_m"] <= c["position_tolerance_m"])
        assert c["orientation_met"] == (
            e["execution_orientation_error_rad"] <= task.orientation_tolerance_rad)
    met = all(c["position_met"] and c["orientation_met"] for c in crit.values())
    assert info["task_success"] is met and info["success"] is met
    # The tiny searches end centimetres off in MuJoCo: a miss, and it says so.
    assert crit["mujoco"]["position_met"] is False
    assert info["status"] == "not_met" and info["success"] is False


def test_the_execution_block_is_a_fresh_execution_in_each_engine(tiny_result, capsys):
    """Each engine is executed from its own settled state, as the stages judged it: the
    block, a fresh execute() of the saved controls, `drake-cito execute` and the errors
    the plan's own stage measured agree to 1e-9 m (they used to differ by 7e-6 m in
    MuJoCo, started from Drake's settled cube)."""
    from drake_cito.cli import main
    from drake_cito.execute import execute
    from drake_cito.result import load_result

    d, info, _ = tiny_result
    _, arrays, task, settings = load_result(d)
    fresh = execute(task=task, settings=settings, u=arrays["u"])
    rec = [s for s in info["stages"] if s["label"] == info["produced_by"]][0]
    capsys.readouterr()
    assert main(["execute", "--result", str(d), "--json"]) == 0
    cli = json.loads(capsys.readouterr().out)
    for name in ("drake", "mujoco"):
        saved = info["execution"][name]["execution_error_m"]
        assert abs(fresh[name]["execution_error_m"] - saved) <= 1e-9, name
        assert abs(cli[name]["execution_error_m"] - saved) <= 1e-9, name
        assert abs(fresh[name]["execution_orientation_error_rad"]
                   - info["execution"][name]["execution_orientation_error_rad"]) <= 1e-9
        if name in rec["position_error_m"]:
            assert abs(rec["position_error_m"][name] - saved) <= 1e-9, name
    assert set(rec["position_error_m"]) == {"drake", "mujoco"}  # robust judged both


def test_compare_engines_executes_a_physical_plan_as_the_result_did(tiny_result, tmp_path):
    """compare-engines on a physical plan (no virtual force) starts each engine from its
    own settled state, as the execution block does: comparison.json's per-engine errors
    and final cube positions are the block's to 1e-9. Both engines used to start from
    the solving engine's settled cube (here MuJoCo's, 8e-5 m off Drake's; Drake's error
    then moved by 6e-11 m only, so the start states are checked too)."""
    from drake_cito.compare import compare
    from drake_cito.execute import settled_states
    from drake_cito.result import load_result

    d, info, _ = tiny_result
    assert info["virtual_force"] is False
    c = compare(d, tmp_path)
    _, _, task, settings = load_result(d)
    z = np.load(tmp_path / "comparison.npz")
    for name, x0 in settled_states(task, settings).items():
        np.testing.assert_allclose(z[f"x_{name}"][0], x0, rtol=0, atol=1e-12, err_msg=name)
    saved = json.loads((tmp_path / "comparison.json").read_text())
    assert saved["execution"] == info["execution"]
    for name in ("drake", "mujoco"):
        ex, got = info["execution"][name], saved["engines"][name]
        assert abs(got["position_error_m"] - ex["execution_error_m"]) <= 1e-9, name
        assert abs(got["orientation_error_rad"]
                   - ex["execution_orientation_error_rad"]) <= 1e-9, name
        np.testing.assert_allclose(got["final_object_position_W"],
                                   ex["final_object_position_W"], rtol=0, atol=1e-9)
        assert got == c["engines"][name]


def test_the_paper_method_reports_its_solve(tmp_path):
    """--method paper --solver ipopt --max-iterations 2: Ipopt's iteration limit, not a
    success; the top level is discovery's block."""
    from drake_cito.cli import main

    (tmp_path / "s.yaml").write_text("workers: 1\n")
    code = main(["solve", "--contact-model", "vscm", "--beta", "7", "--engine", "mujoco",
                 "--method", "paper", "--solver", "ipopt", "--max-iterations", "2",
                 "--no-robustness", "--settings", str(tmp_path / "s.yaml"),
                 "--output", str(tmp_path / "out")])
    info = json.loads((tmp_path / "out" / "result.json").read_text())
    assert code == 0
    assert info["solver_status"] == "iteration_limit" and info["success"] is False
    assert info["status"] == "not_met" and info["produced_by"] == "discovery"
    for key, value in info["discovery"].items():
        if key not in ("success", "unstable_rollouts"):
            assert info[key] == value, key
    # The paper's plan keeps its virtual force: the top level is its optimized rollout's.
    assert info["virtual_force"] is True
    _check_the_arrays_and_discovery(tmp_path / "out", info)


# -- failures and Ctrl-C ---------------------------------------------------------------

def test_failed_stages_show_in_the_status_and_the_exit_code(tmp_path, monkeypatch, capsys):
    """Every physical stage raises: the discovery plan stands, but the run is no success,
    its status says stage_failed, each failure is on stderr and the exit code is 1."""
    from drake_cito.cli import main
    from drake_cito.stages import physical

    def broken(self, plan, ctx):
        raise RuntimeError("the search engine went away")

    monkeypatch.setattr(physical.SearchStage, "run", broken)
    monkeypatch.setattr(physical.Reach, "run", broken)
    (tmp_path / "s.yaml").write_text(TINY_YAML.replace("starts: 2", "starts: 1"))
    code = main(["solve", "--contact-model", "vscm", "--beta", "7", "--engine", "mujoco",
                 "--no-robustness", "--settings", str(tmp_path / "s.yaml"),
                 "--output", str(tmp_path / "out")])
    info = json.loads((tmp_path / "out" / "result.json").read_text())
    err = capsys.readouterr().err
    assert code == 1
    assert info["success"] is False and info["status"] == "stage_failed"
    assert info["produced_by"] == "discovery" and info["virtual_force"] is True
    # reach failed, so its start ended there (polish had no plan of its own to start from).
    assert [f["stage"] for f in info["failed_stages"]] == ["reach[0]"]
    assert "stage reach[0] failed" in err and "went away" in err


def test_an_interrupted_assessment_keeps_the_polished_plan(monkeypatch):
    """Ctrl-C while the first start's plan is executed in both engines: the polished plan
    is the best so far (it used to escape as a KeyboardInterrupt, no result)."""
    from drake_cito import method

    def interrupted(plan, ctx):
        raise KeyboardInterrupt

    monkeypatch.setattr(method, "assess", interrupted)
    out = method.run_method(method="physical", task=Task(beta=7.0), settings=_tiny(),
                            engine="mujoco", say=False)
    assert out.interrupted and out.produced_by == "polish[0]"
    np.testing.assert_array_equal(out.plan.u, out.stage_plans["polish[0]"])
    assert out.plan_record.label == "polish[0]"


def test_ctrl_c_while_the_result_is_made_still_writes_it(tmp_path, monkeypatch, sigint_raises):
    """SIGINT during the final execution: the result is written whole, interrupted, and
    the interrupt surfaces afterwards (exit 130)."""
    from drake_cito import run as run_module
    from drake_cito.cli import main

    real = run_module.execute

    def execute(**kw):
        signal.raise_signal(signal.SIGINT)
        return real(**kw)

    monkeypatch.setattr(run_module, "execute", execute)
    out = tmp_path / "out"
    out.mkdir()
    (out / "result.json").write_text("{}")  # an earlier run's: removed first
    (tmp_path / "s.yaml").write_text("workers: 1\n")
    code = main(["solve", "--contact-model", "vscm", "--beta", "7", "--engine", "mujoco",
                 "--method", "paper", "--max-iterations", "1", "--no-robustness",
                 "--settings", str(tmp_path / "s.yaml"), "--output", str(out)])
    info = json.loads((out / "result.json").read_text())
    assert code == 130
    assert info["interrupted"] is True and info["success"] is False
    assert info["status"] == "interrupted"
    assert set(info["execution"]) == {"drake", "mujoco"}


def test_ctrl_c_at_the_first_evaluation_keeps_the_initial_guess():
    """A Ctrl-C right after the initial guess's evaluation (where the first progress line
    is printed, before the solver starts) used to escape the solve: no plan at all."""
    from drake_cito.engines import make_engine
    from drake_cito.program import Problem
    from drake_cito.solve import solve

    def interrupt(evaluation, *_):
        if evaluation == 1:
            raise KeyboardInterrupt

    task, settings = Task(beta=7.0), Settings(workers=1)
    problem = Problem(task, settings, make_engine("mujoco", task, settings),
                      progress=interrupt)
    sol = solve(problem)
    assert sol.status == "interrupted" and sol.success is False
    assert problem.stats.evaluations == 1
    np.testing.assert_array_equal(sol.evaluation.x, problem.initial_guess)


def _interrupt_after(tmp_path, line: str, *, discovery_iterations: int = 4):
    """Runs the tiny physical solve in a subprocess, sends SIGINT once stdout shows a line
    starting with `line` (the stage's own progress, whatever the machine's speed)."""
    # Searches long enough that the signal always comes before the stage ends.
    text = TINY_YAML.replace(" iterations: 12", " iterations: 400")
    (tmp_path / "s.yaml").write_text(text.replace(
        "max_iterations: 4", f"max_iterations: {discovery_iterations}"))
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "drake_cito.cli", "solve", "--contact-model", "vscm",
         "--beta", "7", "--engine", "mujoco", "--no-robustness",
         "--settings", str(tmp_path / "s.yaml"), "--output", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        # A shell without job control starts background jobs with SIGINT ignored, and
        # Python then never raises KeyboardInterrupt: give the solve the default.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    seen = []
    for text in proc.stdout:
        seen.append(text)
        if text.startswith(line):
            proc.send_signal(signal.SIGINT)
            break
    rest, err = proc.communicate(timeout=300)
    assert any(t.startswith(line) for t in seen), "".join(seen) + rest + err
    assert proc.returncode == 130, err
    info = json.loads((out / "result.json").read_text())
    assert info["interrupted"] is True and info["success"] is False
    assert info["status"] == "interrupted"
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]
    return out, info, err


def test_ctrl_c_during_discovery_writes_its_best_iterate(tmp_path):
    """The signal at discovery's first progress line (the initial guess's evaluation; SNOPT
    may or may not have started by the time it arrives, depending on the machine's speed).
    Either way the numbers are consistent: once SNOPT has written its summary, the print
    file ends with its exit for the interrupt and the iterations reported are the major
    iterations it counts; before, no iteration is reported (-1). The evaluations are those
    of the cost history and the cost is the best of them."""
    import re

    out, info, _ = _interrupt_after(tmp_path, "[vscm beta=7 mujoco] eval",
                                    discovery_iterations=150)
    assert info["produced_by"] == "discovery"
    assert info["solver_status"] == "interrupted"
    log = (out / "solver.log").read_text(errors="replace") \
        if (out / "solver.log").is_file() else ""
    majors = re.findall(r"No\. of major iterations\s+(\d+)", log)
    if majors:  # SNOPT got as far as its summary: it ended for the interrupt
        assert "SNOPTA EXIT  70 -- user requested termination" in log
        assert info["iterations"] == int(majors[0]) >= 0
    else:  # interrupted before SNOPT counted an iteration (or before it started)
        assert info["iterations"] == -1
    hist = np.load(out / "trajectory.npz")["discovery_cost_history"]
    assert info["discovery"]["evaluations"] == hist.shape[0] >= 1
    assert info["cost"] == pytest.approx(np.nanmin(hist[:, 2]))  # the best iterate


def test_ctrl_c_during_polish_writes_the_polished_plan(tmp_path):
    """The interrupted polish of the first start is the best plan so far (it used to be
    thrown away for discovery's); the numbers are its own."""
    out, info, err = _interrupt_after(tmp_path, "[polish on mujoco] iteration")
    assert info["produced_by"] == "polish[0]", err
    rec = [s for s in info["stages"] if s["label"] == "polish[0]"][0]
    assert rec["status"] == "interrupted" and info["solver_status"] == "interrupted"
    assert info["cost"] == rec["cost_after"] and info["virtual_force"] is False
    arrays = np.load(out / "trajectory.npz")
    labels = list(arrays["stage_labels"])
    np.testing.assert_array_equal(arrays["u"], arrays["stage_u"][labels.index("polish[0]")])
    assert abs(info["execution"]["mujoco"]["execution_error_m"]
               - rec["position_error_m"]["mujoco"]) <= 1e-9
