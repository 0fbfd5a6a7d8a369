"""The predictive carry (control/predictive.py): its planner's rollouts against the world,
its replan rule, and the default closed loop it makes for a goal within reach."""

import numpy as np
import pytest

from drake_cito.control import make_controller
from drake_cito.control.mpc import PredictiveSampling
from drake_cito.control.predictive import PredictiveCarry
from drake_cito.control.world import make_world, summarize
from drake_cito.perturbation import Sample
from drake_cito.task import Task

SIDEWAYS = Task(beta=7.0, goal_offset_m=[0.10, 0.025])


def _run(controller, task, settings, sample=None):
    w = make_world("mujoco", task=task, settings=settings, sample=sample or Sample())
    c = make_controller(controller, task=task, settings=settings)
    run = w.execute(c, np.zeros((task.num_control_steps, 7)))
    return c, run, summarize(run, task=task)


def test_it_is_built_by_name_for_a_goal_within_reach_only(settings):
    from drake_cito.errors import InputError

    assert isinstance(make_controller("predictive", task=SIDEWAYS, settings=settings),
                      PredictiveCarry)
    assert isinstance(make_controller("mpc", task=SIDEWAYS, settings=settings),
                      PredictiveSampling)
    with pytest.raises(InputError, match="throw"):
        make_controller("predictive", task=Task(beta=7.0), settings=settings)


class _Linear(PredictiveCarry):
    """The predictive carry on a linear model of its end error: e = A offset + b."""

    A = np.array([[0.9, 0.0, -0.05], [0.2, 0.4, 0.1], [0.5, 0.8, 1.5]])
    b = np.array([0.004, -0.006, 0.03])

    def predict_error(self, *, t, x_observed, record=True):
        return self.A @ self.inner.carry.offset + self.b


def test_one_replan_solves_a_linear_model_exactly(settings):
    """On a linear model of the end error, the first replan's difference Jacobian is A
    and its Newton step lands on the exact solution offset = -A^-1 b; the next replan
    then leaves it where it is."""
    c = _Linear(task=SIDEWAYS, settings=settings)
    w = make_world("mujoco", task=SIDEWAYS, settings=settings, sample=Sample())
    c.reset(task=SIDEWAYS, settings=settings, plan_u=np.zeros((20, 7)))
    c.inner.control(t=0.0, x_observed=w.x0)   # the first observation lays out the carry
    c.control(t=0.0, x_observed=w.x0)
    np.testing.assert_allclose(c.J, c.A, atol=1e-12)
    assert np.all(np.abs(-np.linalg.solve(c.A, c.b)) < c.bounds)   # inside the bounds
    exact = -np.linalg.solve(c.A, c.b)
    np.testing.assert_allclose(c.offset, exact, atol=1e-12)
    c.control(t=SIDEWAYS.control_period_s, x_observed=w.x0)
    np.testing.assert_allclose(c.offset, exact, atol=1e-12)


@pytest.mark.xfail(strict=True, reason="a known weakness: the Jacobian measured by "
                   "differences through the contact does not make this first step a descent "
                   "step (0.16 of the tolerance before, 0.23 after, when written)")
def test_a_replan_corrects_the_predicted_position(settings):
    """In the nominal world at the start, the first replan's Newton step takes the
    planner's predicted end position error below what it was and below a tenth of the
    tolerance (0.16 of it before when written)."""
    c = make_controller("predictive", task=SIDEWAYS, settings=settings)
    w = make_world("mujoco", task=SIDEWAYS, settings=settings, sample=Sample())
    c.reset(task=SIDEWAYS, settings=settings, plan_u=np.zeros((20, 7)))
    c.inner.control(t=0.0, x_observed=w.x0)   # the first observation lays out the carry
    c.control(t=0.0, x_observed=w.x0)
    before = np.array(c.predicted_error[0]) / c.steps
    after = c.predict_error(t=0.0, x_observed=w.x0) / c.steps
    assert np.linalg.norm(after[:2]) < min(np.linalg.norm(before[:2]), 0.1)


def test_it_replans_once_per_control_step_until_the_carry_ends(settings):
    c, run, _ = _run("predictive", SIDEWAYS, settings)
    t_end = c.inner.carry.t_end
    expected = int(np.ceil(t_end / SIDEWAYS.control_period_s - 1e-9))
    assert len(c.stats()["planning_time_s"]) == len(c.predicted_error) == expected


@pytest.mark.parametrize("world", ["mujoco", "drake"])
def test_the_closed_loop_beats_open_loop_at_a_sideways_goal(settings, first_samples, world):
    """The goal set's first sideways goal, on the first four samples of seed 0: the
    predictive carry succeeds in more worlds than the open loop (zero torques: the
    predictive carry needs no plan). Regression: it succeeded in 2 (MuJoCo) and 2 (Drake) of
    the four when this test was written."""
    def successes(name):
        n = 0
        for sample in first_samples:
            w = make_world(world, task=SIDEWAYS, settings=settings, sample=sample)
            c = make_controller(name, task=SIDEWAYS, settings=settings)
            n += summarize(w.execute(c, np.zeros((20, 7))), task=SIDEWAYS)["success"]
        return n

    predictive = successes("predictive")
    assert predictive > successes("open-loop")
    assert predictive >= {"mujoco": 2, "drake": 2}[world]
