"""The goal yaw: the cube's orientation error up to its quarter-turn symmetry, in the task
cost, the checks of a task and the records of an execution."""

import subprocess
import sys
from math import pi

import numpy as np
import pytest

from drake_cito.cost import TaskCost
from drake_cito.errors import InputError
from drake_cito.settings import Settings
from drake_cito.task import Task, dump_yaml, load_task, validate_task


def test_the_yaw_error_is_reduced_by_the_quarter_turn_symmetry():
    """Roll and pitch pass as they are; the yaw's difference to the goal is taken to the
    nearest of the cube's quarter turns (its square base, from cube.urdf)."""
    assert Task().yaw_symmetry_rad() == pi / 2
    e = Task().orientation_error_rpy([0.1, -0.2, pi / 2 + 0.01])
    assert e[0] == 0.1 and e[1] == -0.2
    assert e[2] == pytest.approx(0.01, abs=1e-15)
    assert Task(goal_yaw_rad=0.15).orientation_error_rpy([0.0, 0.0, 0.1])[2] == \
        pytest.approx(-0.05, abs=1e-15)
    assert Task().orientation_error_rpy([0.0, 0.0, -pi / 2 - 0.01])[2] == \
        pytest.approx(-0.01, abs=1e-15)
    # every quarter turn from the goal is the goal; a half-way turn is P/2 from it
    for k in range(-4, 5):
        yaw = 0.3 + k * pi / 2
        assert abs(Task(goal_yaw_rad=0.3).orientation_error_rpy([0, 0, yaw])[2]) < 1e-14
    assert abs(Task().orientation_error_rpy([0, 0, pi / 4])[2]) == pytest.approx(pi / 4)
    # shapes: (..., 3) in, (..., 3) out; NaN stays NaN
    rpy = np.zeros((4, 5, 3))
    rpy[..., 2] = np.linspace(-3.0, 3.0, 20).reshape(4, 5)
    e = Task(goal_yaw_rad=0.2).orientation_error_rpy(rpy)
    assert e.shape == (4, 5, 3) and np.all(np.abs(e[..., 2]) <= pi / 4 + 1e-15)
    np.testing.assert_allclose(np.cos(4 * e[..., 2]), np.cos(4 * (rpy[..., 2] - 0.2)),
                               rtol=0, atol=1e-12)
    assert np.all(np.isnan(Task().orientation_error_rpy([0.0, 0.0, np.nan])[2]))


def test_without_a_goal_yaw_the_error_is_the_old_roll_pitch_yaw_bit_for_bit():
    """goal_yaw_rad = 0 and |yaw| < pi/4: the error vector is rpy, its norm the old
    norm and the task cost the old one, to the last bit (plans do not change)."""
    rng = np.random.default_rng(0)
    rpy = np.column_stack([rng.uniform(-0.1, 0.1, 200), rng.uniform(-0.1, 0.1, 200),
                           rng.uniform(-pi / 4, pi / 4, 200)])
    rpy[0, 2], rpy[1, 2] = -0.0, 0.0
    task = Task()
    e = task.orientation_error_rpy(rpy)
    assert np.array_equal(e, rpy) and np.array_equal(np.signbit(e), np.signbit(rpy))
    assert all(task.orientation_error_rad(r) == float(np.linalg.norm(r)) for r in rpy)
    batch = rpy.reshape(20, 10, 3)
    assert np.array_equal(task.orientation_error_rad(batch), np.linalg.norm(batch, axis=2))
    c, w = TaskCost(task), task.weights()
    p = task.goal_position_W() + rng.normal(0.0, 0.02, (200, 3))
    err = (p - task.goal_position_W()) / task.position_scale_m()
    old = np.vecdot(w.w1 * err, err) + np.vecdot(w.w2 * rpy, rpy)
    assert np.array_equal(c.terminal(p, rpy), old)
    dp, drpy = rng.normal(size=(3, 9)), rng.normal(size=(3, 9))
    old_grad = 2 * w.w1 * (err[5] @ dp) / task.position_scale_m() + 2 * w.w2 * (rpy[5] @ drpy)
    assert np.array_equal(c.terminal_gradient(p[5], rpy[5], dp, drpy), old_grad)


@pytest.mark.parametrize("yaw", [0.1, 0.3 + pi / 2 + 0.05, -2.0])
def test_task_cost_with_a_goal_yaw_against_finite_differences(yaw):
    """E = w1 ||(p - p_goal) / s||^2 + w2 (roll^2 + pitch^2 + (yaw - goal yaw)^2): its
    value, its gradient against central differences, and its Gauss-Newton Hessian, exact
    for this E. The cost's yaw term is not reduced by the cube's symmetry (a quarter turn
    past the goal costs a quarter turn: Task.orientation_residual_rpy)."""
    task = Task(goal_yaw_rad=0.3)
    c, w, s = TaskCost(task), task.weights(), task.position_scale_m()
    z0 = np.concatenate([task.goal_position_W() + [0.01, -0.02, 0.003], [0.02, -0.03, yaw]])
    e_yaw = yaw - 0.3
    expected = (w.w1 * np.sum(((z0[:3] - task.goal_position_W()) / s) ** 2)
                + w.w2 * (0.02 ** 2 + 0.03 ** 2 + e_yaw ** 2))
    assert c.terminal(z0[:3], z0[3:]) == pytest.approx(expected, rel=1e-12)
    dp, drpy = np.eye(6)[:3], np.eye(6)[3:]

    def grad(z):
        return c.terminal_gradient(z[:3], z[3:], dp, drpy)

    h = 1e-6
    def cost(z):
        return c.terminal(z[:3], z[3:])

    fd = np.array([(cost(z0 + h * d) - cost(z0 - h * d)) / (2 * h) for d in np.eye(6)])
    np.testing.assert_allclose(grad(z0), fd, rtol=1e-6, atol=1e-6)
    assert grad(z0)[5] == pytest.approx(2 * w.w2 * e_yaw, rel=1e-12)
    fd2 = np.array([(grad(z0 + h * d) - grad(z0 - h * d)) / (2 * h) for d in np.eye(6)])
    np.testing.assert_allclose(c.terminal_hessian(dp, drpy), fd2, rtol=1e-6, atol=1e-3)


def test_the_goal_yaw_round_trips_through_yaml(tmp_path):
    f = tmp_path / "t.yaml"
    f.write_text("goal_yaw_rad: 0.3\n")
    task = load_task(f)
    assert task.goal_yaw_rad == 0.3
    g = tmp_path / "again.yaml"
    g.write_text(dump_yaml(task))
    assert "goal_yaw_rad: 0.3" in g.read_text() and load_task(g) == task
    f.write_text("beta: 6\n")  # a file without it: the goal keeps the start's yaw
    assert load_task(f).goal_yaw_rad == 0.0


def _run(*args):
    p = subprocess.run([sys.executable, "-m", "drake_cito.cli", *args], capture_output=True,
                       text=True, timeout=120)
    return p.returncode, p.stderr


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "north"])
def test_a_bad_goal_yaw_flag_is_one_line_and_exit_2(value):
    code, err = _run("task", f"--goal-yaw={value}")
    assert code == 2 and "Traceback" not in err
    (line,) = err.strip().splitlines()
    assert line.startswith("drake-cito: error: argument --goal-yaw: goal yaw must be")


@pytest.mark.parametrize("text,needle", [
    (".nan", "goal_yaw_rad must be a finite number"),
    (".inf", "goal_yaw_rad must be a finite number"),
    ("north", "could not convert string to float: 'north'")])  # Drake's loader's words
def test_a_bad_goal_yaw_in_a_task_file_is_one_line_and_exit_2(tmp_path, capsys, text,
                                                               needle):
    from drake_cito.cli import main

    f = tmp_path / "t.yaml"
    f.write_text(f"goal_yaw_rad: {text}\n")
    assert main(["task", "--task", str(f)]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith("drake-cito: error: ") and needle in line


def test_the_flag_sets_the_goal_yaw(capsys):
    import json

    from drake_cito.cli import main

    assert main(["task", "--goal-yaw", "-0.4", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["goal_yaw_rad"] == -0.4


def test_a_goal_that_only_turns_is_accepted_one_that_neither_moves_nor_turns_is_not():
    """The start meets a goal when it is within success_tolerance_m of its position and
    orientation_tolerance_rad (0.05) of its yaw, up to quarter turns."""
    turn = validate_task(Task(goal_offset_m=[0.0, 0.0], goal_yaw_rad=0.3))
    assert turn.position_scale_m() == turn.success_tolerance_m
    for yaw in (0.0, 0.04, -0.05, pi / 2, -pi / 2 + 0.03):
        with pytest.raises(InputError, match="nothing to push"):
            validate_task(Task(goal_offset_m=[0.0, 0.0], goal_yaw_rad=yaw))
    validate_task(Task(goal_offset_m=[0.0, 0.0], goal_yaw_rad=pi / 2 + 0.06))


def test_an_execution_of_a_cube_at_rest_is_the_goal_yaw_off():
    """u = 0 (the arm holds still, the cube rests where it settled): the execution's
    orientation error is the goal yaw, 0.2 rad, in both engines."""
    from drake_cito.execute import execute

    task = Task(goal_yaw_rad=0.2)
    out = execute(task=task, settings=Settings(), u=np.zeros((task.num_control_steps, 7)))
    for name, ex in out.items():
        assert ex["finite"] and ex["cube_moved_time_s"] is None, name
        assert np.max(np.abs(ex["final_object_rpy"])) < 1e-4, name
        assert ex["execution_orientation_error_rad"] == pytest.approx(0.2, abs=1e-4), name
        assert ex["execution_orientation_error_rad"] == task.orientation_error_rad(
            ex["final_object_rpy"])


def test_robustness_success_and_the_objective_use_the_goal_yaw(engines):
    """A cube at the goal's position: a robustness run succeeds when it is turned by the
    goal yaw or a quarter turn more, not when unturned (the symmetric error); the physical
    method's execution objective judges by the residual to the goal yaw, so a quarter turn
    more costs a quarter turn there (its searches and stage decisions stay those of the
    paper's Euler-angle cost)."""
    from drake_cito.control.world import summarize
    from drake_cito.perturbation import yaw_quat
    from drake_cito.stages.objective import ExecutionObjective

    task = Task(goal_offset_m=[0.0, 0.0], goal_yaw_rad=0.2)
    K = 5

    def run(yaw):
        x = np.zeros((K + 1, 27))
        x[:, 7:11] = yaw_quat(yaw)
        x[:, 11:14] = task.goal_position_W()
        return {"x": x, "t": np.arange(K + 1) * 0.01, "touching": np.zeros(K, dtype=bool),
                "first_contact_time_s": None, "clipped_steps": 0}

    at_rest = summarize(run(0.0), task=task)
    assert at_rest["final_orientation_error_rad"] == pytest.approx(0.2, abs=1e-12)
    assert not at_rest["success"]
    for yaw in (0.2, 0.2 + pi / 2, 0.2 - pi):
        turned = summarize(run(yaw), task=task)
        assert turned["final_orientation_error_rad"] < 1e-12 and turned["success"], yaw
    objective = ExecutionObjective(task, Settings(), [engines["mujoco"]])
    N = task.num_control_steps

    def terms(yaw):
        return objective._terms({
            "p_WO": task.goal_position_W(), "rpy_WO": np.array([0.0, 0.0, yaw]),
            "v_WE": np.zeros((N, 3)), "phi": np.zeros(N),
            "stray_contacts": np.zeros(N, dtype=int)}, 0)

    assert terms(0.0)["orientation_error_rad"] == pytest.approx(0.2, abs=1e-15)
    assert terms(0.0)["cost"] == pytest.approx(task.weights().w2 * 0.2 ** 2, rel=1e-12)
    assert terms(0.2)["cost"] < 1e-20
    assert terms(0.2 + pi / 2)["orientation_error_rad"] == pytest.approx(pi / 2, abs=1e-15)
    assert terms(0.2 + pi / 2)["cost"] == pytest.approx(task.weights().w2 * (pi / 2) ** 2,
                                                         rel=1e-12)
