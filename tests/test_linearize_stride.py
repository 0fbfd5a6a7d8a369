"""A derivative pass whose linearisations stand for several steps (rollout.linearize_steps'
stride), as the contact-implicit MPC's planner takes it."""

import dataclasses

import numpy as np
import pytest

from drake_cito.contact import NoForce
from drake_cito.engines import make_engine
from drake_cito.rollout import forward_pass, linearize_control_steps, linearize_steps
from drake_cito.settings import Settings
from drake_cito.stages.pool import RolloutPool
from drake_cito.task import Task


@pytest.fixture(scope="module")
def pass_at_5ms():
    """A forward pass of random torques (scale 2 N m, seed 0: the arm does not reach the
    cube) on MuJoCo at a 5 ms step, 10 steps per control step."""
    task = Task(beta=7.0)
    settings = dataclasses.replace(Settings(), time_step_s=0.005)
    engine = make_engine("mujoco", task, settings)
    m = settings.steps_per_control(task.control_period_s)
    U = np.random.default_rng(0).normal(scale=2.0, size=(task.num_control_steps, 7))
    states, warm = forward_pass(engine, NoForce(), U, np.zeros(len(U)), m,
                                engine.initial_state())
    return task, settings, engine, m, U, states, warm


def test_a_strided_pass_is_the_exact_one_at_its_linearised_steps(pass_at_5ms):
    """With stride 2 the steps j = 0, 2, ... of each control step are the exact pass's,
    to the bit, and each step between is a copy of the one before; the pool's workers
    give the same results."""
    task, settings, engine, m, U, states, warm = pass_at_5ms
    p = np.zeros(len(U))
    exact = linearize_steps(engine, NoForce(), states, U, p, warm)
    strided = linearize_steps(engine, NoForce(), states, U, p, warm, stride=2)
    assert len(strided) == len(exact) == len(U) * m
    for k, (a, b) in enumerate(zip(strided, exact)):
        source = exact[k - k % 2]
        assert np.array_equal(a.A, source.A) and np.array_equal(a.B, source.B), k
        assert a.phi == source.phi and a.gamma == source.gamma
        if k % m == m - 1:  # each control step's end carries its observation
            assert np.array_equal(a.observation.p_WO_x, b.observation.p_WO_x)
    assert not np.array_equal(strided[1].A, exact[1].A)
    assert min(r.phi for r in exact) > 0.05  # the plate stays 5 cm or more from the cube
    pool = RolloutPool(task, settings, 2)
    try:
        pooled = pool.linearize("mujoco", NoForce(), states, U, p, warm, local=engine,
                                stride=2)
    finally:
        pool.close()
    assert len(pooled) == len(strided)
    for k, (a, b) in enumerate(zip(pooled, strided)):
        assert np.array_equal(a.A, b.A) and np.array_equal(a.B, b.B), k
        assert a.phi == b.phi and a.gamma == b.gamma
        if k % m == m - 1:
            assert np.array_equal(a.observation.rpy_WO_x, b.observation.rpy_WO_x)


def test_a_strided_pass_approximates_the_control_steps_jacobians(pass_at_5ms):
    """Away from contact the control-step Jacobians of a stride-2 pass are within 5e-3 of
    the exact ones, relative in the Frobenius norm (measured: at most 2.0e-3 for A and
    1.1e-3 for B): each 5 ms Jacobian standing for the next step errs by O(h)."""
    _, _, engine, m, U, states, warm = pass_at_5ms
    exact = linearize_control_steps(engine, NoForce(), states, U, warm_starts=warm,
                                    steps_per_control=m)
    strided = linearize_control_steps(engine, NoForce(), states, U, warm_starts=warm,
                                      steps_per_control=m, stride=2)
    for M, E in ((strided.A, exact.A), (strided.B, exact.B)):
        err = np.linalg.norm(M - E, axis=(1, 2)) / np.linalg.norm(E, axis=(1, 2))
        assert err.max() < 5e-3 and err.min() > 0


@pytest.mark.parametrize("stride", [0, -1, 1.5, True])
def test_a_stride_below_one_or_not_an_integer_is_refused(pass_at_5ms, stride):
    _, _, engine, m, U, states, warm = pass_at_5ms
    with pytest.raises(ValueError, match="stride"):
        linearize_steps(engine, NoForce(), states[:m + 1], U[:1], np.zeros(1), warm[:1],
                        stride=stride)
