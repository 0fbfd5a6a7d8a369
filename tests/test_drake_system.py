"""The Drake world's controller system (control/drake_system.py): its state is the
Context's, so that a cloned Context runs on as the original does, a reset one starts over,
and the torque a step applies is the one the update stored at the step's start."""

import copy
import pickle

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from drake_cito.control import make_controller
from drake_cito.control.base import Controller
from drake_cito.control.open_loop import OpenLoop
from drake_cito.control.world import make_world
from drake_cito.perturbation import ObservationNoise


@pytest.fixture(scope="module")
def world(case, first_samples):
    """The Drake world of the first sample of seed 0 (noisy observations, torque factors
    off 1)."""
    task, settings = case
    return make_world("drake", task=task, settings=settings, sample=first_samples[0])


def _controller(name, world, plan_u):
    c = make_controller(name, task=world.task, settings=world.settings, seed=0)
    c.reset(task=world.task, settings=world.settings, plan_u=plan_u)
    return c


#: The MPC's wall-clock measurements [s]: no part of what it computes.
CLOCKS = ("planning_time_s", "_between")


def _same_state(a, b) -> bool:
    """Whether a and b hold the same values, attribute by attribute (arrays and random
    generators by value; objects of no attributes, such as MuJoCo's, by their pickles),
    the CLOCKS aside."""
    if a is b:
        return True
    if type(a) is not type(b):
        return False
    if isinstance(a, np.ndarray):
        return a.shape == b.shape and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
    if isinstance(a, np.random.Generator):
        return a.bit_generator.state == b.bit_generator.state
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same_state(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(map(_same_state, a, b))
    if isinstance(a, float):
        return a == b or (np.isnan(a) and np.isnan(b))
    if hasattr(a, "__dict__"):
        return _same_state(*({k: v for k, v in vars(o).items() if k not in CLOCKS}
                             for o in (a, b)))
    if isinstance(a, (int, str, bool, type(None))):
        return a == b
    return pickle.dumps(a) == pickle.dumps(b)


@pytest.mark.parametrize("name", ["mpc", "push"])
def test_a_cloned_context_runs_on_as_the_original(world, b7_plan, name):
    """7 steps (mid the second control step), a clone of the Context, then each on to the
    horizon in its own Simulator (the MPC's replans that replace its plan, at control
    steps 2 to 4 here, and the push's cube observations among them): the same plant
    states to the last bit, the clone's controller another object in the same state
    before and after. With the controller or the noise outside the Context, the
    original's steps would advance what the clone then runs on."""
    controller = _controller(name, world, b7_plan)
    x_n, x, x_clone, (a, b) = _cloned_at(world, controller, 7)
    assert np.array_equal(x, x_clone)
    assert np.linalg.norm(x[11:13] - x_n[11:13]) > 0.1  # the cube was moved: a real test
    assert a is not b and _same_state(a, b)
    assert not _same_state(a, controller)  # it did advance (the one given did not)


def _cloned_at(world, controller, n: int):
    """An execution started with `controller`, n steps, a clone of the Context (its
    controller another object in the same state: asserted), then the original and the
    clone each on to the horizon in its own Simulator. Returns the plant state at the
    clone, both end states and both controllers at the end."""
    pc, sc = world._start(controller, ObservationNoise(world.sample), world.x0)
    world.sim.AdvanceTo(n * world.h)
    x_n = world.plant.GetPositionsAndVelocities(pc)
    clone = world.sim.get_context().Clone()
    sc_clone = world.system.GetMyContextFromRoot(clone)
    a, b = world.system.controller(sc), world.system.controller(sc_clone)
    assert a is not b and _same_state(a, b)
    world.sim.AdvanceTo(world.K * world.h)
    Simulator(world.diagram, clone).AdvanceTo(world.K * world.h)
    x = world.plant.GetPositionsAndVelocities(pc)
    x_clone = world.plant.GetPositionsAndVelocities(world.plant.GetMyContextFromRoot(clone))
    return x_n, x, x_clone, (world.system.controller(sc), world.system.controller(sc_clone))


def _partial(world, controller, noise, steps: int) -> np.ndarray:
    """The plant states (steps + 1, 27) of the first steps of an execution started with
    these objects."""
    pc, _ = world._start(controller, noise, world.x0)
    xs = [world.plant.GetPositionsAndVelocities(pc)]
    for k in range(1, steps + 1):
        world.sim.AdvanceTo(k * world.h)
        xs.append(world.plant.GetPositionsAndVelocities(pc))
    return np.array(xs)


def test_a_reset_context_starts_the_execution_over(world, b7_plan):
    """The MPC (its replans draw from its generator; the noise draws from its own) started
    twice in the reset Context with the same objects, not reset in between: the same 27
    steps twice, the objects given still as they were (the Context ran copies); after
    SetDefaultContext nothing of an execution is left; and two executions are the same."""
    controller = _controller("mpc", world, b7_plan)
    before = copy.deepcopy(controller)
    noise = ObservationNoise(world.sample)
    first = _partial(world, controller, noise, 27)
    assert _same_state(controller, before)
    assert np.array_equal(first, _partial(world, controller, noise, 27))
    assert not np.array_equal(first[-1], first[0])
    ctx = world.sim.get_mutable_context()
    world.diagram.SetDefaultContext(ctx)
    sc = world.system.GetMyContextFromRoot(ctx)
    assert world.system.controller(sc) is None
    assert sc.num_discrete_state_groups() == 2  # u and tau
    assert not any(sc.get_discrete_state(i).value().any() for i in range(2))
    a = world.execute(controller, b7_plan)
    b = world.execute(controller, b7_plan)
    assert np.array_equal(a["x"], b["x"]) and np.array_equal(a["touching"], b["touching"])
    assert a["stats"]["improvements"] == b["stats"]["improvements"] > 0
    assert np.array_equal(a["x"][:28], first)


class _Recorder(Controller):
    """The open loop, recording each call's time [s], observed state (27,) and u (7,)."""

    def reset(self, *, task, settings, plan_u):
        self.inner, self.calls = OpenLoop(), []
        self.inner.reset(task=task, settings=settings, plan_u=plan_u)

    def control(self, *, t, x_observed):
        u = self.inner.control(t=t, x_observed=x_observed)
        self.calls.append((t, np.array(x_observed), np.array(u)))
        return u


def _c_hat(plant, x: np.ndarray) -> np.ndarray:
    """C(q, v) v - tau_g(q) of the actuated joints (nu,) N m at the plant state x."""
    ctx = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(ctx, x)
    bias = plant.CalcBiasTerm(ctx) - plant.CalcGravityGeneralizedForces(ctx)
    return bias[:plant.num_actuated_dofs()]


def test_the_torque_is_the_state_the_step_start_stored(world, b7_plan):
    """After AdvanceTo(j hp), hp the world's physics step (n of them a simulation step h):
    the controller was asked at each simulation step so far, the last at (k - 1) h,
    k = (j - 1) // n + 1, with the noisy state of then; the output "tau" is the discrete
    state "tau", is torque_factor (u + C_hat) of that call's u held and the state at
    (j - 1) hp, and evaluating it again asks nothing and changes nothing. The plant's
    physics step from (j - 1) hp is its discrete update with this torque, not with the one
    the physics step before held."""
    recorder = _Recorder()
    recorder.reset(task=world.task, settings=world.settings, plan_u=b7_plan)
    pc, sc = world._start(recorder, ObservationNoise(world.sample), world.x0)
    tau_port = world.system.GetOutputPort("tau")
    factor = np.asarray(world.sample.torque_factor)
    n, hp = world.substeps, world.settings.world_physics_step_s()
    assert n > 1  # the default world steps its physics finer than the controller
    x_prev, x_call, probe = world.x0, world.x0, 13 * n + 2   # a probe between two calls
    for j in range(1, 20 * n + 1):
        if j == probe:
            before = world.sim.get_context().Clone()
        world.sim.AdvanceTo(j * hp)
        calls = world.system.controller(sc).calls
        k = (j - 1) // n + 1
        assert len(calls) == k and calls[-1][0] == (k - 1) * world.h
        t, x_obs, u = calls[-1]
        # the arm's state exact, the cube's position in the plane noisy
        assert np.array_equal(x_obs[:7], x_call[:7]) and np.array_equal(x_obs[13:], x_call[13:])
        assert np.all(x_obs[11:13] != x_call[11:13])
        tau = tau_port.Eval(sc)
        assert np.array_equal(tau, sc.get_discrete_state(1).value())
        assert np.array_equal(tau, factor * (u + _c_hat(world.plant, x_prev)))
        assert all(np.array_equal(tau_port.Eval(sc), tau) for _ in range(3))
        assert len(world.system.controller(sc).calls) == k
        if j == probe:
            x_j = world.plant.GetPositionsAndVelocities(pc)
            plant_before = world.plant.GetMyContextFromRoot(before)
            stale = world.plant.EvalUniquePeriodicDiscreteUpdate(plant_before).value().copy()
            world.system.GetMyMutableContextFromRoot(before).SetDiscreteState(1, tau)
            step = world.plant.EvalUniquePeriodicDiscreteUpdate(plant_before).value().copy()
            assert np.array_equal(step, x_j) and not np.array_equal(stale, x_j)
        x_prev = world.plant.GetPositionsAndVelocities(pc)
        if j % n == 0:
            x_call = x_prev   # the state the next call observes


@pytest.fixture(scope="module")
def sideways_world(settings, first_samples):
    """The Drake world of the first sample of seed 0 for a goal within reach, off the
    face's normal (the carry's task)."""
    from drake_cito.task import Task

    task = Task(beta=7.0, contact_model="vscm", goal_offset_m=[0.10, 0.025])
    return make_world("drake", task=task, settings=settings, sample=first_samples[0])


@pytest.mark.parametrize("name, n", [("push", 7), ("push", 31), ("push", 31.4), ("mpc", 7),
                                     ("mpc", 60)])
def test_a_cloned_context_carries_on_as_the_original(sideways_world, name, n):
    """The carry (its reference, the cube's resting mean, the plate's place on the face)
    cloned with the Context before contact (7 steps) and during the carry (31, and 31.4:
    between two of the controller's steps, the world's physics mid-way), and the
    contact-implicit MPC (its plan, gains and pose filter) in its second control step (7
    steps, five per control step) and at the start of its thirteenth, before that replan
    (60): the same plant states to the horizon, the controllers apart and in the same
    state."""
    world = sideways_world
    plan = np.zeros((world.task.num_control_steps, 7))
    _, x, x_clone, (a, b) = _cloned_at(world, _controller(name, world, plan), n)
    assert np.array_equal(x, x_clone)
    assert np.linalg.norm(x[11:13] - world.x0[11:13]) > 0.05   # the cube was carried
    assert a is not b and _same_state(a, b)
