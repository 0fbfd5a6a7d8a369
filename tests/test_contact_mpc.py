"""The contact-implicit MPC (control/contact_mpc.py): DDP on the program in the loop."""

import dataclasses

import numpy as np
import pytest

from drake_cito.control import make_controller
from drake_cito.control.contact_mpc import ContactImplicitMpc
from drake_cito.control.estimation import PoseFilter
from drake_cito.control.mpc import PredictiveSampling
from drake_cito.control.world import make_world, summarize
from drake_cito.engines.base import P_WO
from drake_cito.perturbation import Sample
from drake_cito.task import Task

#: The first sideways goal of the closed loop's goal set: 14 degrees off the face's normal.
SIDEWAYS = Task(beta=7.0, goal_offset_m=[0.10, 0.025])


def _zero_plan(task):
    return np.zeros((task.num_control_steps, 7))


def test_mpc_is_the_contact_implicit_mpc_within_reach_and_sampling_for_a_throw(settings):
    assert isinstance(make_controller("mpc", task=SIDEWAYS, settings=settings),
                      ContactImplicitMpc)
    assert isinstance(make_controller("mpc", task=Task(beta=7.0), settings=settings),
                      PredictiveSampling)
    assert isinstance(make_controller("sampling", task=SIDEWAYS, settings=settings),
                      PredictiveSampling)
    with pytest.raises(ValueError, match="within reach"):
        ContactImplicitMpc(task=Task(beta=7.0), settings=settings).reset(
            task=Task(beta=7.0), settings=settings, plan_u=_zero_plan(SIDEWAYS))


class _Recording(ContactImplicitMpc):
    """The MPC, keeping each replan's predicted states over its first control step, its
    pose filter passing the observations through (fraction 1)."""

    def reset(self, **kwargs):
        super().reset(**kwargs)
        self.filter = PoseFilter(time_step_s=self.h, fraction=1.0)

    def _replan(self, l, x_observed, x):
        super()._replan(l, x_observed, x)
        self.predictions.append(self.ref.copy())


def test_in_its_own_model_the_plan_predicts_the_world(settings):
    """In the nominal MuJoCo world stepping its physics at the planner's step, without
    observation noise or the pose filter, the planner is the world: where each control
    step ends is where the plan made at its start predicted, to 1e-7 in positions (m, rad)
    and 1e-6 in velocities (measured: 3.5e-10 and 2.4e-8, from the contact solver's warm
    start, which a replan resets). So the planner steps as the world does, u held over its
    planner steps and the bias at each. With the filter (time constant the control
    period, updated every 10 ms while the cube moves through two physics steps) the cube's
    velocities end up to 1 m/s or rad/s from the prediction once the plate pushes it; a
    planner at the simulation step (10 ms) is 4-10 mm off in this world (measured)."""
    settings = dataclasses.replace(settings, world_time_step_s=settings.planner_time_step_s)
    mpc = _Recording(task=SIDEWAYS, settings=settings)
    mpc.predictions = []
    world = make_world("mujoco", task=SIDEWAYS, settings=settings, sample=Sample())
    run = world.execute(mpc, _zero_plan(SIDEWAYS))
    m = settings.steps_per_control(SIDEWAYS.control_period_s)
    n = settings.planner_substeps()
    assert n == settings.world_substeps() > 1
    engine = mpc.planner
    assert engine.time_step == pytest.approx(settings.time_step_s / n, rel=1e-12)
    assert len(mpc.predictions) == SIDEWAYS.num_control_steps
    for l, ref in enumerate(mpc.predictions):
        assert len(ref) == n * m + 1
        predicted = engine.to_canonical(ref[n * m])
        x, q = run["x"][(l + 1) * m], P_WO.stop  # positions, then velocities
        np.testing.assert_allclose(x[:q], predicted[:q], atol=1e-7, rtol=0)
        np.testing.assert_allclose(x[q:], predicted[q:], atol=1e-6, rtol=0)
    s = summarize(run, task=SIDEWAYS)
    assert s["success"], s


def test_the_same_inputs_give_the_same_execution(settings, first_samples):
    """Fixed iteration counts, no clock: two executions in one perturbed world agree to
    the bit."""
    world = make_world("mujoco", task=SIDEWAYS, settings=settings, sample=first_samples[0])
    mpc = make_controller("mpc", task=SIDEWAYS, settings=settings)
    a = world.execute(mpc, _zero_plan(SIDEWAYS))
    b = world.execute(mpc, _zero_plan(SIDEWAYS))
    assert np.array_equal(a["x"], b["x"])
    assert a["stats"]["iterations"] == b["stats"]["iterations"]


@pytest.mark.parametrize("world", ["mujoco", "drake"])
def test_the_mpc_reaches_a_sideways_goal_where_open_loop_does_not(settings, first_samples,
                                                                  world):
    """At the goal set's first sideways goal (0.10, 0.025) m, on the first four samples of
    seed 0, the MPC succeeds in more worlds than the open loop (zero torques: the MPC
    starts from the push, not from the plan). Regression: it succeeded in 4 (MuJoCo) and
    2 (Drake) of the four when this test was written (the push, on the same samples, in 4
    and 3; the open loop in none)."""
    def successes(name):
        n = 0
        for sample in first_samples:
            w = make_world(world, task=SIDEWAYS, settings=settings, sample=sample)
            run = w.execute(make_controller(name, task=SIDEWAYS, settings=settings),
                            _zero_plan(SIDEWAYS))
            n += summarize(run, task=SIDEWAYS)["success"]
        return n

    mpc = successes("mpc")
    assert mpc > successes("open-loop")
    assert mpc >= {"mujoco": 4, "drake": 2}[world]


def test_a_reset_with_another_planner_step_is_refused(settings):
    """The planner's step is fixed when the MPC is built; settings with another one at reset
    would index its predictions at the wrong times."""
    mpc = ContactImplicitMpc(task=SIDEWAYS, settings=settings)
    other = dataclasses.replace(settings, planner_time_step_s=settings.planner_step_s() / 2)
    with pytest.raises(ValueError, match="planner step"):
        mpc.reset(task=SIDEWAYS, settings=other, plan_u=_zero_plan(SIDEWAYS))
    mpc.reset(task=SIDEWAYS, settings=settings, plan_u=_zero_plan(SIDEWAYS))
    assert mpc.n * mpc.planner.time_step == pytest.approx(settings.time_step_s, rel=1e-12)
