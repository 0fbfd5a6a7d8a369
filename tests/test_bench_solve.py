"""scripts/bench_solve.py: its arguments, its rows (the paper's cases and the held-out
ones, each with its own medians and ratio) and the stopping rules it states."""

import dataclasses
import json
from pathlib import Path

import pytest

from drake_cito.reproduce import BETAS
from drake_cito.settings import DdpSettings, SolverSettings
from drake_cito.solve import stopping_rule
from drake_cito.solvers import ddp

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "bench_solve.py"


@pytest.mark.parametrize("args, word", [
    (["--held-out-betas", "6"], "--held-out-betas: 6 is not held out"),
    (["--betas", "6.5", "--held-out-betas", "6.5"], "--held-out-betas: 6.5 is not held out"),
    (["--held-out-betas", "-1"], "--held-out-betas: beta must be"),
])
def test_a_held_out_beta_must_be_valid_and_held_out(args, word, script_error_line):
    """One line naming the argument, exit 2, nothing solved."""
    assert word in script_error_line("bench_solve", args)


def test_the_held_out_betas_are_outside_the_papers(script_module):
    held = script_module("bench_solve").HELD_OUT_BETAS
    assert len(held) == 4 and not set(held) & set(BETAS)
    assert min(BETAS) < min(held) and max(held) < max(BETAS)


def test_each_row_has_its_own_cases_medians_and_ratio(tmp_path, monkeypatch, capsys,
                                                       script_module):
    """With run() replaced by a stand-in whose solve times are known (SNOPT 4 s; DDP 1 s
    on the paper's betas and 2 s on the held-out ones), the bench solves each case of each
    row with each solver, and prints and writes each row's medians and the DDP / SNOPT
    ratio of each: 0.25 on the paper's cases, 0.50 on the held-out ones."""
    mod = script_module("bench_solve")
    solved = []

    def fake_run(*, task, settings, engine, method, output, progress):
        solver = settings.solver.solver
        solved.append((solver, task.contact_model, task.beta))
        t = 4.0 if solver == "snopt" else (1.0 if task.beta in BETAS else 2.0)
        ex = {"execution_error_m": 0.0, "execution_orientation_error_rad": 0.0,
              "first_contact_time_s": None, "cube_moved_time_s": None}
        return {"contact_model": task.contact_model, "beta": task.beta, "method": method,
                "total_time_s": t + 1, "stages": [{"name": "discovery", "time_s": t}],
                "paper_success": True, "position_error_m": 0.0, "task_success": True,
                "success": True, "status": "met", "execution": {"drake": ex, "mujoco": ex},
                "discovery": {"solve_time_s": t, "evaluations": 10, "ms_per_evaluation": 1.0,
                              "iterations": 5, "derivative_passes": 5, "plain_rollouts": 0,
                              "cost": 1.0, "solver_status": "stalled",
                              "time_share": {"simulation": 0.5, "derivatives": 0.4,
                                             "solver_and_python": 0.1}}}

    monkeypatch.setattr(mod, "run", fake_run)
    out = tmp_path / "bench.json"
    assert mod.main(["--engines", "mujoco", "--solvers", "snopt", "ddp", "--betas", "7",
                     "--held-out-betas", "6.75", "5.25", "--output", str(tmp_path / "r"),
                     "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    cases = [(m, b) for b in (7.0, 6.75, 5.25) for m in ("scm", "vscm")]  # no CCCM: DDP
    assert solved == [(s, m, b) for (m, b) in cases for s in ("snopt", "ddp")]
    assert "mujoco: median solve time ddp / snopt: 0.25 (paper), 0.50 (held-out)" in printed
    data = json.loads(out.read_text())["paper"]
    assert data["stopping_rules"] == {s: stopping_rule(dataclasses.replace(
        SolverSettings(), solver=s)) for s in ("snopt", "ddp")}
    for rule in data["stopping_rules"].values():
        assert rule in printed
    block = data["mujoco"]["ddp"]
    assert block["median_solve_s"] == 1.0 and block["held_out"]["median_solve_s"] == 2.0
    assert block["held_out"]["betas"] == [6.75, 5.25]
    assert [c["beta"] for c in block["cases"]] == [7.0, 7.0]
    assert [c["beta"] for c in block["held_out"]["cases"]] == [6.75, 6.75, 5.25, 5.25]


def test_the_stopping_rules_come_from_the_values_the_solves_use(monkeypatch):
    """Every number in a rule follows the settings and the solvers' constants: changed,
    the text changes with them."""
    cfg = SolverSettings(solver="snopt", stall_evaluations=17, stall_tolerance=0.03,
                         max_iterations=77, optimality_tolerance=2e-5)
    rule = stopping_rule(cfg)
    assert all(v in rule for v in ("17 evaluations", "0.03 x", "(77)", "2e-05"))
    assert "no stall rule" in stopping_rule(dataclasses.replace(cfg, stall_evaluations=0))
    monkeypatch.setattr(ddp, "WINDOW", 9)
    monkeypatch.setattr(ddp, "MU_START", 3.0)
    rule = stopping_rule(dataclasses.replace(cfg, solver="ddp",
                                             ddp=DdpSettings(cost_tolerance=0.004)))
    assert all(v in rule for v in ("9 accepted", "0.004 x", "starts at 3,", "(77)",
                                   "at most 2e-05", f"up to {len(ddp.STEP_SIZES)}"))
