"""The paper's headline result: VSCM pushes the cube to the goal from zero torques.

_MEASURED_M holds the optimizer's final position error (its own rollout, virtual force on)
of `drake-cito solve --method paper --contact-model vscm --beta B --engine E
--no-robustness` (result.json position_error_m), measured with the code of this test's
commit on a 2-core machine (Drake 1.51.1, MuJoCo 4.1.0, two worker processes). A solve
gives the same plan for any number of workers (tests/test_determinism.py), so the value is
also that of this test's serial solve. The slow tests ask for the paper's success
criterion (0.10 m) and a regression bound of three times the measured value, at least
2 mm. The physical method's slow tests ask for the task's execution targets. Measured
there (one run each, 2 cores, the same for any number of workers), the error in the
solving engine and the other: Drake at beta = 7 / 6 / 5 meets them (0.010 / 0.010 /
0.006 m and 0.007 / 0.008 / 0.013 m), MuJoCo at beta = 7 / 6 too (0.001 / 0.001 m and
0.004 / 0.014 m); MuJoCo at beta = 5 misses them: its plan ends 0.0090 m (MuJoCo) and
0.0059 m (Drake) from the goal, but turned by 0.092 rad in MuJoCo (limit 0.05; Drake 0.046
rad). More robust iterations, restarts of robust and more starts did not meet them either
(docs/alternatives.md).
"""

import pytest

from drake_cito.engines import make_engine
from drake_cito.program import Problem
from drake_cito.settings import Settings
from drake_cito.solve import metrics, solve
from drake_cito.task import Task


def _solve(engine_name, beta, settings=None):
    task = Task(beta=beta, contact_model="vscm")
    settings = settings or Settings()
    problem = Problem(task, settings, make_engine(engine_name, task, settings))
    sol = solve(problem)
    return sol, metrics(problem, sol.evaluation.rollout)


def test_vscm_beta7_on_mujoco_discovers_the_push():
    sol, m = _solve("mujoco", 7.0)
    assert sol.success
    assert m["position_error_m"] < 0.01
    assert m["orientation_error_rad"] < 0.05


def test_scaled_variables_give_the_solver_numbers_of_order_one():
    """SolverSettings.scale_variables: each torque scaled by its limit, k by its bound; the
    scaled solve of the fast case still finds the push (measured: 1e-4 m in 61 evaluations,
    55 unscaled)."""
    import dataclasses

    from drake_cito.task import TORQUE_LIMITS_NM

    base = Settings()
    settings = dataclasses.replace(base, solver=dataclasses.replace(base.solver,
                                                                    scale_variables=True))
    task = Task(beta=7.0, contact_model="vscm")
    problem = Problem(task, settings, make_engine("mujoco", task, settings))
    scaling = problem.prog.GetVariableScaling()
    N = task.num_control_steps
    assert len(scaling) == 8 * N
    for j in range(7):
        index = problem.prog.FindDecisionVariableIndex(problem.u[3, j])
        assert scaling[index] == TORQUE_LIMITS_NM[j]
    assert scaling[problem.prog.FindDecisionVariableIndex(problem.p[0])] == 100.0
    unscaled = Problem(task, base, make_engine("mujoco", task, base))
    assert unscaled.prog.GetVariableScaling() == {}
    sol, m = _solve("mujoco", 7.0, settings)
    assert sol.success and m["position_error_m"] < 0.01


# The optimizer's VSCM position error [m] of the paper's program (module notes): (engine,
# beta) -> value. MuJoCo at beta = 5 stalls at 0.159 m, outside the paper's criterion: a
# known miss. (While each worker's part of a derivative pass started from a reset MuJoCo
# engine, pooled solves of that case happened to find the push, 1e-4 m with 2 workers and
# 1.3e-3 m with 3; a serial one stalled as every solve does now.)
_MEASURED_M = {("mujoco", 7.0): 0.00012, ("mujoco", 6.0): 0.00303, ("mujoco", 5.0): 0.15866,
               ("drake", 7.0): 0.00015, ("drake", 6.0): 0.00659, ("drake", 5.0): 0.00931}


@pytest.mark.slow
@pytest.mark.parametrize("engine, beta", [
    pytest.param(e, b, marks=pytest.mark.xfail(
        strict=True, reason="the paper's program stalls at 0.159 m (module notes)"))
    if (e, b) == ("mujoco", 5.0) else (e, b)
    for e in ("mujoco", "drake") for b in (5.0, 6.0, 7.0)])
def test_vscm_meets_the_papers_success_criterion(engine, beta):
    """The paper's criterion (run.PAPER_SUCCESS_POSITION_ERROR_M, 0.10 m), and a regression
    bound from our own measured value (_MEASURED_M)."""
    from drake_cito.run import PAPER_SUCCESS_POSITION_ERROR_M

    sol, m = _solve(engine, beta)
    assert m["position_error_m"] < PAPER_SUCCESS_POSITION_ERROR_M
    assert m["position_error_m"] < max(3 * _MEASURED_M[(engine, beta)], 0.002)


@pytest.mark.slow
@pytest.mark.parametrize("engine, beta", [
    pytest.param(e, b, marks=pytest.mark.xfail(
        strict=True, reason="a known miss: the cube ends 0.0090 m from the goal but turned "
        "by 0.092 rad (limit 0.05) in MuJoCo, 0.0059 m and 0.046 rad in Drake"))
    if (e, b) == ("mujoco", 5.0) else (e, b)
    for b in (5.0, 6.0, 7.0) for e in ("mujoco", "drake")])
def test_physical_method_pushes_by_contact(tmp_path, engine, beta):
    """The physical method's promise for the six VSCM cases: executed with the virtual
    force off, the cube ends within Task.success_tolerance_m (0.02 m) of the goal in the
    solving engine and within cross_engine_tolerance_m (0.03 m) in the other, turned by
    at most 0.05 rad in both, and the arm touches it before it moves."""
    from drake_cito.execute import contact_before_motion
    from drake_cito.run import run

    task = Task(beta=beta, contact_model="vscm")
    info = run(task=task, settings=Settings(), engine=engine, output=tmp_path,
               method="physical", progress=False)
    ex = info["execution"]
    other = "drake" if engine == "mujoco" else "mujoco"
    assert ex[engine]["execution_error_m"] <= task.success_tolerance_m
    assert ex[other]["execution_error_m"] <= task.cross_engine_tolerance_m
    for e in ex.values():
        assert e["execution_orientation_error_rad"] <= task.orientation_tolerance_rad
        assert contact_before_motion(e)


def _nine(task, final_of, error_of=lambda model: 0.05):
    """Made-up results of the nine cases: each cube ends at final_of(model) (x, y) [m]."""
    from drake_cito.reproduce import BETAS, MODELS

    z = task.object_position_W[2]
    return {(m, b): {"final_object_position_W": [*final_of(m), z],
                     "goal_position_W": list(task.goal_position_W()),
                     "position_error_m": error_of(m), "physical_inaccuracy_Ns": 0.1,
                     "solve_time_s": 1.0} for m in MODELS for b in BETAS}


def test_findings_measure_the_push_along_the_tasks_own_goal():
    """A push is measured from the task's start along its goal offset, not as x against a
    literal 0.25 m: a cube left where it was has not been pushed toward a goal in +y,
    one carried 0.05 m of a 0.15 m offset has not been pushed PUSH_DISCOVERED_M."""
    from drake_cito.reproduce import findings, moved_toward_goal

    start = Task().object_position_W[:2]
    side = Task(goal_offset_m=[0.0, 0.25])
    assert findings(_nine(side, lambda m: start), task=side)[0][1] == "not held"
    goal = side.goal_position_W()[:2]
    assert findings(_nine(side, lambda m: goal), task=side)[0][1] == "held"
    short = Task(goal_offset_m=[0.15, 0.0])
    assert moved_toward_goal(short, [start[0] + 0.05, start[1], 0.1]) == pytest.approx(0.05)
    res = _nine(short, lambda m: (start[0] + 0.05, start[1]))
    assert findings(res, task=short)[0][1] == "not held"


def test_the_position_error_finding_uses_the_named_paper_criterion(monkeypatch):
    import drake_cito.run
    from drake_cito.reproduce import findings

    task = Task()
    res = _nine(task, lambda m: task.goal_position_W()[:2],
                lambda m: 0.07 if m == "vscm" else 0.5)
    claim, verdict, _ = findings(res, task=task)[1]
    assert verdict == "held" and "0.10 m" in claim
    monkeypatch.setattr(drake_cito.run, "PAPER_SUCCESS_POSITION_ERROR_M", 0.05)
    claim, verdict, _ = findings(res, task=task)[1]
    assert verdict == "not held" and "0.05 m" in claim
