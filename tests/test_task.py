import dataclasses
import math

import numpy as np
import pytest

from drake_cito.task import Task, dump_yaml, initial_configuration, load_task


def test_defaults_are_the_papers():
    t = Task()
    assert t.horizon_s == 1.0 and t.num_control_steps == 20
    assert math.isclose(t.control_period_s, 0.05)
    assert t.goal_offset_m == [0.25, 0.0]
    assert (t.stiffness_N, t.curvature_c) == (100.0, 5e3)
    assert dataclasses.astuple(t.cccm_weights) == (1e4, 1e4, 0.2, 0.2, 1e3)
    assert dataclasses.astuple(t.scm_weights)[:4] == (1e3, 1e3, 0.2, 0.02)
    assert t.vscm_weights == t.scm_weights


def test_q0_formula():
    b = 6.0
    expected = [-math.pi / 12, -math.pi / b, 0, 3 * math.pi / b, -math.pi / 6,
                -2 * math.pi / b, 0]
    np.testing.assert_allclose(initial_configuration(b), expected)


def test_yaml_overrides_and_round_trip(tmp_path):
    f = tmp_path / "t.yaml"
    f.write_text("beta: 5.0\ncontact_model: scm\n")
    t = load_task(f)
    assert t.beta == 5.0 and t.contact_model == "scm" and t.horizon_s == 1.0
    g = tmp_path / "dump.yaml"
    g.write_text(dump_yaml(t))
    assert load_task(g) == t


@pytest.mark.parametrize("text,needle", [
    ("betaa: 3\n", "betaa"), ("beta: [3\n", "task file"), ("beta: 1.0\n", "outside the limits"),
    ("contact_model: lcp\n", "contact_model")])
def test_bad_files_fail_with_a_message(tmp_path, text, needle):
    f = tmp_path / "t.yaml"
    f.write_text(text)
    with pytest.raises(ValueError, match=needle):
        load_task(f)


def test_missing_file():
    with pytest.raises(ValueError, match="does not exist"):
        load_task("no/such/task.yaml")


def test_goal_position():
    np.testing.assert_allclose(Task().goal_position_W(), [1.229, 0.0, 0.097])


@pytest.mark.parametrize("text, field", [
    ("goal_offset_m: [1.0e9, 0.0]\n", "goal_offset_m"),  # no scene can serve it
    ("goal_offset_m: [0.0, 0.40]\n", "goal_offset_m"),   # the cube would hang off the side
    ("object_position_W: [0.979, 0.0, 0.5]\n", "object_position_W"),  # a 40 cm drop
    ("object_position_W: [0.979, 0.0, 0.090]\n", "object_position_W"),  # 7 mm in the table
    ("object_position_W: [0.5, 0.0, 0.097]\n", "object_position_W"),  # beside the table
])
def test_a_cube_or_goal_off_the_table_is_bad_input(tmp_path, capsys, text, field):
    from drake_cito.cli import main

    f = tmp_path / "t.yaml"
    f.write_text(text)
    assert main(["task", "--task", str(f)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"drake-cito: error: {field}")


def test_the_table_check_uses_the_models_extent():
    """The table (0.9 m x 0.8 m about its top's centre) and the cube (edge 0.1 m) come
    from table.urdf and cube.urdf: a goal whose cube just fits on the table passes, one
    a millimetre further does not; a table moved with its cube still holds it."""
    from drake_cito.errors import InputError
    from drake_cito.resources import CUBE_URL, TABLE_URL, collision_box_size
    from drake_cito.task import validate_task

    assert collision_box_size(TABLE_URL, "table_box") == (0.9, 0.8, 0.05)
    assert collision_box_size(CUBE_URL, "cube_box") == (0.1, 0.1, 0.1)
    edge_x = 1.0 + 0.45 - 0.05 - 0.979  # the goal offset that puts the cube at the far edge
    validate_task(Task(goal_offset_m=[edge_x, 0.0]))
    with pytest.raises(InputError, match="goal_offset_m"):
        validate_task(Task(goal_offset_m=[edge_x + 1e-3, 0.0]))
    validate_task(Task(goal_offset_m=[0.2, 0.35]))
    with pytest.raises(InputError, match="goal_offset_m"):
        validate_task(Task(goal_offset_m=[0.2, 0.351]))
    validate_task(Task(object_position_W=[0.979, 0.0, 0.0975]))  # 0.5 mm: within 1 mm
    raised = Task(table_top_W=[1.0, 0.0, 0.15], object_position_W=[0.979, 0.0, 0.2])
    from drake_cito.task import _check_on_table

    _check_on_table(raised)  # rests (it starts in collision with the arm: describe says so)


@pytest.mark.parametrize("offset, distance_mm", [([0.0, 0.0], "0.0"), ([0.01, 0.0], "10.0"),
                                                 ([0.012, -0.016], "20.0")])
@pytest.mark.parametrize("command", [
    ["task"],
    ["solve", "--engine", "mujoco", "--method", "paper", "--max-iterations", "1",
     "--no-robustness"]])
def test_a_goal_the_start_already_meets_is_bad_input(tmp_path, capsys, offset, distance_mm,
                                                     command):
    """A goal no farther from the cube's start than success_tolerance_m (20 mm) asks for
    nothing (and [0, 0] divided the cost by zero): one line naming the field, the distance
    and the tolerance, exit 2, before any solve (no output directory)."""
    from drake_cito.cli import main

    f = tmp_path / "t.yaml"
    f.write_text(f"goal_offset_m: [{offset[0]}, {offset[1]}]\n")
    out = tmp_path / "out"
    args = [*command, "--task", str(f)] + (["--output", str(out)] if command[0] == "solve"
                                           else [])
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("drake-cito: error: goal_offset_m: ")
    assert f"is {distance_mm} mm from the cube's start" in err[0]
    assert "success_tolerance_m (20 mm)" in err[0] and "nothing to push" in err[0]
    assert not out.exists()


def test_the_nearest_goal_follows_the_success_tolerance():
    """The rule is the execution's success criterion applied to the start: a goal just
    beyond success_tolerance_m passes, one at it does not, whatever the tolerance."""
    from drake_cito.errors import InputError
    from drake_cito.task import validate_task

    for tol in (0.02, 0.06):
        validate_task(Task(goal_offset_m=[0.0, tol + 1e-4], success_tolerance_m=tol))
        with pytest.raises(InputError, match="nothing to push"):
            validate_task(Task(goal_offset_m=[0.0, tol], success_tolerance_m=tol))
    with pytest.raises(InputError, match="nothing to push"):  # 250 mm, the paper's goal
        validate_task(Task(success_tolerance_m=0.25))


def test_a_sweep_refuses_a_goal_the_start_already_meets(tmp_path, capsys):
    """--goal-offsets 0,0 among good offsets: one line, exit 2, before any case runs."""
    from drake_cito.cli import main

    code = main(["sweep", "--goal-offsets", "0.25,0", "0,0", "--betas", "7", "--method",
                 "paper", "--max-iterations", "1", "--workers", "1",
                 "--output", str(tmp_path / "sweep")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith("drake-cito: error: goal_offset_m: the goal is 0.0 mm")
    assert not (tmp_path / "sweep").exists()
