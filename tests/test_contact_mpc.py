"""The contact-implicit MPC (control/contact_mpc.py): DDP on the program in the loop."""

import numpy as np
import pytest

from drake_cito.control import make_controller
from drake_cito.control.contact_mpc import ContactImplicitMpc
from drake_cito.control.mpc import PredictiveSampling
from drake_cito.control.world import make_world, summarize
from drake_cito.engines.base import P_WO, V_ROBOT, V_WO, W_WO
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
    """The MPC, keeping each replan's predicted states over its first control step."""

    def _replan(self, l, x_observed, x):
        super()._replan(l, x_observed, x)
        self.predictions.append(self.ref.copy())


def test_in_its_own_model_the_plan_predicts_the_world(plan_step_case):
    """In the nominal MuJoCo world at the plan's step, without observation noise, the
    planner is the world: where each control step ends is where the plan made at its start
    predicted, positions to 1e-4 (m, rad), the arm's and the cube's linear velocities to
    1e-3, the cube's angular velocity to 5e-3. Measured: 4.4e-5 and 5.8e-4 on one 2-core
    machine; on a 2-core AMD EPYC one the cube's yaw rate 2.3e-3 apart in one control step
    (the rest as before), with the same code and packages. The gaps come from the pose
    filter (it moves the yaw by the vertical angular velocity alone while the carried cube
    rocks) and the contact
    solver's warm start (without the filter 1e-7 and 1e-5), and the rocking cube's
    contacts amplify rounding in its angular velocity. A plan that left out the torque
    clipping, the bias or a step would be off by millimetres (gravity alone moves the arm
    12 mm in 50 ms)."""
    settings = plan_step_case[1]
    mpc = _Recording(task=SIDEWAYS, settings=settings)
    mpc.predictions = []
    world = make_world("mujoco", task=SIDEWAYS, settings=settings, sample=Sample())
    run = world.execute(mpc, _zero_plan(SIDEWAYS))
    m = settings.steps_per_control(SIDEWAYS.control_period_s)
    engine = mpc.planner
    assert len(mpc.predictions) == SIDEWAYS.num_control_steps
    for l, ref in enumerate(mpc.predictions):
        predicted = engine.to_canonical(ref[m])
        x, q = run["x"][(l + 1) * m], P_WO.stop  # positions, then velocities
        np.testing.assert_allclose(x[:q], predicted[:q], atol=1e-4, rtol=0)
        np.testing.assert_allclose(x[V_ROBOT], predicted[V_ROBOT], atol=1e-3, rtol=0)
        np.testing.assert_allclose(x[V_WO], predicted[V_WO], atol=1e-3, rtol=0)
        np.testing.assert_allclose(x[W_WO], predicted[W_WO], atol=5e-3, rtol=0)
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
