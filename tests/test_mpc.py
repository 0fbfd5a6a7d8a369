"""The MPC planner's fast paths against the code they replace: the MuJoCo engine's
final_pose against execute's end pose, the vectorised variations against the loop of
np.interp, and a whole MPC execution against one planned through execute and that loop."""

import types

import numpy as np
import pytest

from drake_cito.control.mpc import PredictiveSampling
from drake_cito.control.open_loop import OpenLoop
from drake_cito.control.world import make_world
from drake_cito.engines.base import Engine
from drake_cito.task import TORQUE_LIMITS_NM


@pytest.fixture(scope="module")
def worlds(case, first_samples):
    """The MuJoCo worlds of the first four samples of seed 0 (conftest.first_samples)."""
    task, settings = case
    return [make_world("mujoco", task=task, settings=settings, sample=s)
            for s in first_samples]


def _variations_by_loop(mpc: PredictiveSampling, nominal: np.ndarray) -> np.ndarray:
    """PredictiveSampling.variations as it was written first: np.interp per sample and
    joint (the reference the vectorised one must equal)."""
    M = nominal.shape[0]
    knots = np.arange(0, M + mpc.knot_steps - 1, mpc.knot_steps)
    knots = np.append(knots[knots < M - 1], M - 1) if M > 1 else np.array([0])
    sigma = mpc.noise_fraction * TORQUE_LIMITS_NM
    z = mpc.rng.normal(size=(mpc.samples, len(knots), 7)) * sigma
    steps = np.arange(M)
    dU = np.empty((mpc.samples, M, 7))
    for j in range(7):
        for s in range(mpc.samples):
            dU[s, :, j] = np.interp(steps, knots, z[s, :, j])
    return np.clip(nominal + dU, -TORQUE_LIMITS_NM, TORQUE_LIMITS_NM)


def test_final_pose_is_the_end_pose_of_execute_bit_for_bit(case, worlds, b7_plan):
    """From states the plan reaches in each perturbed world (the arm moving, the cube
    pushed), random remaining plans: final_pose's p_WO and rpy_WO equal execute's to the
    last bit, with a fresh MjData and with one a previous rollout left dirty."""
    import mujoco

    task, settings = case
    u = b7_plan
    spc = settings.steps_per_control(task.control_period_s)
    for world in worlds:
        e = world.engine  # a perturbed model: the planner's physics is not special here
        xs = world.execute(OpenLoop(), u)["x"]
        rng = np.random.default_rng(5)
        data = mujoco.MjData(e.model)
        moved = []
        for l in (0, 4, 9, 15, 19):
            x0 = e.from_canonical(xs[l * spc])
            U = np.clip(u[l:] + rng.normal(size=u[l:].shape) * 0.1 * TORQUE_LIMITS_NM,
                        -TORQUE_LIMITS_NM, TORQUE_LIMITS_NM)
            ref = e.execute(U, steps_per_control=spc, x0=x0)
            for d in (None, data):
                fast = e.final_pose(U, steps_per_control=spc, x0=x0, data=d)
                assert fast.keys() == {"p_WO", "rpy_WO"}
                np.testing.assert_array_equal(fast["p_WO"], ref["p_WO"])
                np.testing.assert_array_equal(fast["rpy_WO"], ref["rpy_WO"])
            moved.append(np.linalg.norm(ref["p_WO"] - xs[l * spc, 11:14]))
        # the cube pushed (measured: 0.21-0.30 m from the first of these states): not trivial
        assert np.isfinite(moved).all() and max(moved) > 0.01


def test_final_pose_of_a_diverging_plan_is_nan_like_execute(engines):
    e = engines["mujoco"]
    U = np.full((4, 7), 1e12)
    ref = e.execute(U, steps_per_control=5)
    fast = e.final_pose(U, steps_per_control=5)
    assert np.isnan(ref["p_WO"]).all() and np.isnan(fast["p_WO"]).all()
    assert np.isnan(fast["rpy_WO"]).all()


@pytest.mark.parametrize("knot_steps", [1, 2, 3, 5])
def test_variations_are_the_loop_of_np_interp_bit_for_bit(case, knot_steps, b7_plan):
    task, settings = case
    a = PredictiveSampling(task=task, settings=settings, knot_steps=knot_steps,
                           noise_fraction=0.3)
    b = PredictiveSampling(task=task, settings=settings, knot_steps=knot_steps,
                           noise_fraction=0.3)
    u = b7_plan
    a.reset(task=task, settings=settings, plan_u=u)
    b.reset(task=task, settings=settings, plan_u=u)
    clipped = 0
    for M in range(1, u.shape[0] + 1):
        fast, ref = a.variations(u[-M:]), _variations_by_loop(b, u[-M:])
        np.testing.assert_array_equal(fast, ref, err_msg=f"M = {M}")
        clipped += int(np.sum(np.abs(ref) == TORQUE_LIMITS_NM))
    assert fast.shape == (a.samples, u.shape[0], 7) and np.ptp(fast[:, :, 0], axis=0).min() > 0
    assert clipped > 0  # large offsets: the clipping is part of what is compared


def test_mpc_execution_is_the_one_planned_through_execute(case, worlds, b7_plan):
    """The whole closed loop with the fast paths against the same controller planning
    through Engine.final_pose's generic form (execute, then its end pose) and the np.interp
    loop, in each world (the MPC seeded i in sample i, as the robustness test seeds it with
    seed 0): the same states to the last bit, and the planner did replace its plan."""
    task, settings = case
    u = b7_plan
    improvements = 0
    for i, world in enumerate(worlds):
        fast = PredictiveSampling(task=task, settings=settings, seed=i)
        a = world.execute(fast, u)
        slow = PredictiveSampling(task=task, settings=settings, seed=i)
        slow.planner.final_pose = types.MethodType(Engine.final_pose, slow.planner)
        slow.variations = types.MethodType(_variations_by_loop, slow)
        b = world.execute(slow, u)
        assert np.array_equal(a["x"], b["x"]) and np.array_equal(a["touching"], b["touching"])
        assert fast.improvements == slow.improvements, i
        improvements += fast.improvements
    assert improvements > 0  # replaced plans are part of what is compared


def test_the_torque_factor_is_estimated_from_the_arm_apart_from_the_cube(plan_step_case,
                                                                          b7_plan):
    """A MuJoCo world whose only perturbation is each joint's torque factor, at the plan's
    step (the planner's arm is the world's): after the control steps the plan spends apart
    from the cube the estimate is within 2e-3 of the world's factors, which lie up to 3e-2
    from 1."""
    from drake_cito.perturbation import Sample

    task, settings = plan_step_case
    f_true = [1.03, 0.97, 1.02, 0.975, 1.01, 0.99, 1.025]
    world = make_world("mujoco", task=task, settings=settings,
                       sample=Sample(torque_factor=f_true))
    mpc = PredictiveSampling(task=task, settings=settings, seed=0)
    world.execute(mpc, b7_plan)
    est = mpc.stats()
    assert est["torque_factor_updates"] >= 2  # the steps before the arm came near the cube
    assert np.max(np.abs(np.array(est["torque_factor_estimate"]) - f_true)) < 2e-3


def test_the_rest_filter_averages_until_the_cube_is_disturbed():
    """Noisy observations of a cube at rest, tipped and turned (roll 0.1, pitch -0.2, yaw
    3.1 rad: the yaw near the wrap-around; the noise's first seed, 0): the raw x, y and yaw
    scatter by their standard deviations, the filtered ones approach the truth as
    1 / sqrt(n), roll and pitch stay; once disturbed, the observations pass unchanged, for
    good."""
    from drake_cito.control.estimation import RestFilter
    from drake_cito.engines.base import quat_to_matrix, rpy_from_matrix
    from drake_cito.perturbation import ObservationNoise, Sample

    def quat(roll, pitch, yaw):  # R = Rz(yaw) Ry(pitch) Rx(roll), as rpy_from_matrix reads
        cr, sr, cp, sp = np.cos(roll / 2), np.sin(roll / 2), np.cos(pitch / 2), np.sin(pitch / 2)
        cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
        return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                         cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])

    x_true = np.zeros(27)
    x_true[7:11] = quat(0.1, -0.2, 3.1)
    x_true[11:14] = [0.979, 0.0, 0.097]
    noise = ObservationNoise(Sample(observation_position_noise_m=1e-3,
                                    observation_orientation_noise_rad=1e-2,
                                    observation_seed=0))
    filt = RestFilter()
    raw = []  # each observation's x, y [m] and yaw [rad] error
    n = 400
    for _ in range(n):
        obs = noise(x_true)
        est = filt.update(obs, is_disturbed=False)
        yaw = rpy_from_matrix(quat_to_matrix(obs[7:11]))[2]
        raw.append([*(obs[11:13] - x_true[11:13]), np.angle(np.exp(1j * (yaw - 3.1)))])
    assert filt.count == n
    # the raw errors' RMS is their standard deviation (within 10 %, three times the RMS's
    # own relative spread 1 / sqrt(2 n)); the mean of n within three standard deviations
    # of a mean, 3 / sqrt(n) of theirs
    sigma = np.array([1e-3, 1e-3, 1e-2])
    np.testing.assert_allclose(np.sqrt(np.mean(np.square(raw), axis=0)), sigma, rtol=0.1)
    bound = 3 / np.sqrt(n)
    assert np.all(np.abs(est[11:13] - x_true[11:13]) < bound * sigma[:2])
    rpy = rpy_from_matrix(quat_to_matrix(est[7:11]))
    np.testing.assert_allclose(rpy[:2], [0.1, -0.2], atol=1e-9)
    assert abs(np.angle(np.exp(1j * (rpy[2] - 3.1)))) < bound * sigma[2]
    np.testing.assert_array_equal(est[13:], obs[13:])  # height and the rest as observed
    assert np.array_equal(filt.update(obs, is_disturbed=True), obs)
    later = noise(x_true)  # disturbed once: for good, whatever it says now
    assert np.array_equal(filt.update(later, is_disturbed=False), later)
    assert not filt.active and filt.count == 400


def test_a_moving_cube_or_a_near_arm_disturbs_the_rest(case):
    from drake_cito.control.estimation import disturbed

    task, settings = case
    planner = PredictiveSampling(task=task, settings=settings).planner
    xc = planner.to_canonical(planner.initial_state())
    assert not disturbed(planner, xc)
    moving = xc.copy()
    moving[24] = 0.01  # 1 cm/s along x
    assert disturbed(planner, moving)


def test_a_repeat_only_mpc_reports_no_estimate(case, worlds, b7_plan):
    task, settings = case
    for world in worlds:
        mpc = PredictiveSampling(task=task, settings=settings, samples=0)
        world.execute(mpc, b7_plan)
        st = mpc.stats()
        assert st["torque_factor_estimate"] is None and st["torque_factor_updates"] == 0
        assert st["rest_observations"] == 0 and st["improvements"] == 0


def test_an_engine_without_torque_factors_refuses_one(engines):
    assert engines["mujoco"].takes_torque_factor and not engines["drake"].takes_torque_factor
    with pytest.raises(ValueError, match="torque_factor"):
        engines["drake"].execute(np.zeros((2, 7)), steps_per_control=5,
                                 torque_factor=np.ones(7))


def test_torque_factor_in_the_planner_is_the_worlds(plan_step_case, b7_plan):
    """MuJoCo's final_pose and final_state with a torque factor end where the perturbed
    world's open-loop execution at the plan's step ends (the same operations), and
    without it elsewhere."""
    from drake_cito.perturbation import Sample

    task, settings = plan_step_case
    f = [1.03, 0.97, 1.02, 0.975, 1.01, 0.99, 1.025]
    world = make_world("mujoco", task=task, settings=settings, sample=Sample(torque_factor=f))
    planner = PredictiveSampling(task=task, settings=settings).planner
    u = b7_plan
    xc = world.execute(OpenLoop(), u)["x"][-1]
    x0 = planner.from_canonical(world.x0)
    end = planner.final_state(u, steps_per_control=5, x0=x0, torque_factor=np.array(f))
    np.testing.assert_array_equal(planner.to_canonical(end), xc)
    pose = planner.final_pose(u, steps_per_control=5, x0=x0, torque_factor=np.array(f))
    np.testing.assert_array_equal(pose["p_WO"], xc[11:14])
    plain = planner.final_pose(u, steps_per_control=5, x0=x0)
    assert np.linalg.norm(plain["p_WO"] - xc[11:14]) > 1e-3


def test_the_robustness_record_holds_the_estimate_of_each_samples_torques(
        plan_step_case, b7_plan, first_samples):
    """robustness.json's MPC row carries the torque factor the controller estimated; in
    the MuJoCo worlds of the first four samples of seed 0 at the plan's step (the planner's
    arm is the world's), with every default perturbation (friction, mass, start,
    observation noise too), it is within 1e-3 of each sample's own
    factors (measured: at most 1.7e-4), which lie up to 3e-2 from 1; the open-loop row has
    no estimate."""
    from drake_cito.robustness import robustness

    task, settings = plan_step_case
    res = robustness(task=task, settings=settings, plan_u=b7_plan,
                     controllers=("open-loop", "mpc"), engines=("mujoco",),
                     samples=len(first_samples), seed=0)
    assert [row["perturbation"] for row in res["per_sample"]] == [
        s.to_json() for s in first_samples]
    for row in res["per_sample"]:
        est = row["mujoco"]["mpc"]["torque_factor_estimate"]
        true = row["perturbation"]["torque_factor"]
        assert len(est) == 7 and np.max(np.abs(np.subtract(est, true))) < 1e-3
        assert np.max(np.abs(np.subtract(true, 1.0))) > 1e-2  # the factors are not 1
        assert "torque_factor_estimate" not in row["mujoco"]["open-loop"]
