"""The paper's headline result: VSCM pushes the cube to the goal from zero torques.

Regression values come from `python scripts/bench_solve.py` on the development machine
(2 cores, Drake 1.51.1, MuJoCo 4.0.1): VSCM final position error 3.1e-5 / 1.2e-4 / 5.7e-5 m
on MuJoCo and 2.1e-3 / 5.0e-5 / 2.6e-5 m on Drake for beta = 7 / 6 / 5. The tests ask for the
paper's success criterion (0.10 m) or, for the fast case, a tenth of it.
"""

import pytest

from drake_cito.engines import make_engine
from drake_cito.program import Problem
from drake_cito.settings import Settings
from drake_cito.solve import metrics, solve
from drake_cito.task import Task


def _solve(engine_name, beta):
    task = Task(beta=beta, contact_model="vscm")
    settings = Settings()
    problem = Problem(task, settings, make_engine(engine_name, task, settings))
    sol = solve(problem)
    return sol, metrics(problem, sol.evaluation.rollout)


def test_vscm_beta7_on_mujoco_discovers_the_push():
    sol, m = _solve("mujoco", 7.0)
    assert sol.success
    assert m["position_error_m"] < 0.01
    assert m["orientation_error_rad"] < 0.05


@pytest.mark.slow
@pytest.mark.parametrize("engine", ["mujoco", "drake"])
@pytest.mark.parametrize("beta", [5.0, 6.0, 7.0])
def test_vscm_meets_the_papers_success_criterion(engine, beta):
    sol, m = _solve(engine, beta)
    assert m["position_error_m"] < 0.10
