import json
import subprocess
import sys
from math import pi

import numpy as np
import pytest

from drake_cito.cli import main


@pytest.mark.parametrize("beta,phi0", [(5, 0.30), (6, 0.17), (7, 0.11)])
def test_task_reports_the_papers_initial_distance(capsys, engines, beta, phi0):
    """The paper's q0 = [-pi/12, -pi/b, 0, 3pi/b, -pi/6, -2pi/b, 0] and phi0 (to 0.02 m);
    the cube and its candidate (the centre of its face toward the arm) where the
    task puts them, the goal at start + offset, phi0 the candidates' distance, and the end
    effector's candidate where MuJoCo's kinematics put it at that q0 (the command's numbers
    are Drake's)."""
    from drake_cito.resources import CUBE_URL, collision_box_size
    from drake_cito.settings import Settings
    from drake_cito.task import Task

    assert main(["task", "--beta", str(beta), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    b, task = float(beta), Task()
    half_edge = collision_box_size(CUBE_URL, "cube_box")[0] / 2
    q0 = [-pi / 12, -pi / b, 0.0, 3 * pi / b, -pi / 6, -2 * pi / b, 0.0]
    assert info["beta"] == b and info["contact_model"] == "vscm"
    np.testing.assert_allclose(info["q0"], q0, rtol=0, atol=1e-15)
    start = np.array([0.979, 0.0, 0.097])  # the paper's cube, resting on the table
    np.testing.assert_allclose(info["object_pose_W"]["position"], start, rtol=0, atol=1e-9)
    np.testing.assert_allclose(info["object_pose_W"]["rpy"], 0.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(info["object_candidate_W"], start - [half_edge, 0.0, 0.0],
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(info["goal_position_W"], start + [*task.goal_offset_m, 0.0],
                               rtol=0, atol=1e-15)
    ee = np.array(info["ee_candidate_W"])
    assert info["phi0"] == pytest.approx(np.linalg.norm(ee - info["object_candidate_W"]),
                                         rel=1e-12)
    assert abs(info["phi0"] - phi0) <= 0.02
    e = engines["mujoco"]
    x = e.to_canonical(e.nominal_state())
    x[:7] = q0
    np.testing.assert_allclose(e.observe(e.from_canonical(x)).p_WE, ee, rtol=0, atol=1e-10)
    assert info["robot_base_W"] == [0.0, 0.0, 0.0]
    h = Settings().time_step_s
    assert info["time_step_s"] == {"drake": h, "mujoco": h}
    assert info["control_period_s"] == task.horizon_s / task.num_control_steps == 0.05


def _run(*args):
    p = subprocess.run([sys.executable, "-m", "drake_cito.cli", *args], capture_output=True,
                       text=True, timeout=120)
    return p.returncode, p.stderr


@pytest.mark.parametrize("args,needle", [
    (["task", "--beta", "2"], "outside the limits"),
    (["task", "--beta", "nan"], "finite"),
    (["task", "--contact-model", "lcp"], "contact_model"),
    (["task", "--task", "no/such.yaml"], "does not exist"),
])
def test_bad_input_gives_one_line_and_exit_2(args, needle):
    code, err = _run(*args)
    assert code == 2
    assert needle in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_malformed_task_file(tmp_path):
    f = tmp_path / "t.yaml"
    f.write_text("beta: [7\n")
    code, err = _run("task", "--task", str(f))
    assert code == 2 and "Traceback" not in err
    (line,) = err.strip().splitlines()
    assert line.startswith("drake-cito: error: ") and f"task file {f}" in line


def test_start_in_collision(tmp_path):
    # Raising the table (and the cube with it) into the arm.
    f = tmp_path / "t.yaml"
    f.write_text("table_top_W: [1.0, 0.0, 0.15]\nobject_position_W: [0.979, 0.0, 0.2]\n")
    code, err = _run("task", "--task", str(f))
    assert code == 2 and "collision" in err and "Traceback" not in err


_BAD_FILES = {
    "unknown ee frame": ("task", "ee_candidate:\n  frame: no_such_link\n  p_FC: [0, 0, 0.035]\n",
                         "ee_candidate.frame"),
    "negative stiffness": ("settings", "point_contact_stiffness_N_per_m: -1\n",
                           "point_contact_stiffness_N_per_m"),
    "NaN armature": ("settings", "joint_armature_kg_m2: [.nan, 0.5, 0.3, 0.3, 0.1, 0.1, 0.1]\n",
                     "joint_armature_kg_m2[0]"),
    "short solref": ("settings", "mujoco_solref: [0.02]\n", "mujoco_solref"),
    "short solimp": ("settings", "mujoco_solimp: [0.9, 0.95, 0.001]\n", "mujoco_solimp"),
    "NaN time step": ("settings", "time_step_s: .nan\n", "time_step_s"),
    "world step zero": ("settings", "world_time_step_s: 0\n", "world_time_step_s"),
    "bad search": ("settings", "physical:\n  polish:\n    samples: 1\n", "physical.polish.samples"),
    "NaN weight": ("task", "vscm_weights:\n  w1: .nan\n", "vscm_weights.w1"),
}


@pytest.mark.parametrize("case", sorted(_BAD_FILES))
def test_solve_rejects_bad_fields_with_one_line(tmp_path, capsys, case):
    kind, text, field = _BAD_FILES[case]
    f = tmp_path / f"{kind}.yaml"
    f.write_text(text)
    code = main(["solve", "--engine", "mujoco", f"--{kind}", str(f),
                 "--output", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2
    assert field in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out" / "result.json").exists()


def test_bad_field_from_a_subprocess_has_no_traceback(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("mujoco_solref: [0.02]\n")
    code, err = _run("solve", "--engine", "mujoco", "--settings", str(f), "--output",
                     str(tmp_path / "o"))
    assert code == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("command", ["zero-torque", "solve", "reproduce"])
def test_every_solving_command_checks_the_start(tmp_path, capsys, command):
    f = tmp_path / "t.yaml"
    f.write_text("table_top_W: [1.0, 0.0, 0.15]\nobject_position_W: [0.979, 0.0, 0.2]\n")
    args = [command, "--task", str(f)]
    if command != "zero-torque":
        args += ["--output", str(tmp_path / "out")]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "collision" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("command", ["execute", "compare-engines", "plot", "record", "report"])
def test_every_result_command_rejects_a_directory_without_a_result(tmp_path, capsys, command):
    args = [command, "--from" if command == "report" else "--result", str(tmp_path)]
    if command in ("record", "report"):
        args += ["--output", str(tmp_path / "x.html")]
    code = main(args)
    err = capsys.readouterr().err
    assert code == 2
    (line,) = err.strip().splitlines()
    assert line.startswith("drake-cito: error: ") and f"{tmp_path} holds no result" in line
    assert "Traceback" not in err and not (tmp_path / "x.html").exists()


#: Goals outside the arm's workspace (``control.reach``): behind the cube, towards the arm's
#: base, and 0.30 m to its side; neither is within reach, and no launch throws the cube there.
_OUTSIDE = [(-0.10, 0.0), (0.0, 0.30)]


def _refused(capsys, code) -> str:
    """The one line of a refused goal (exit 2)."""
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    (line,) = err.strip().splitlines()
    assert line.startswith("drake-cito: error: goal_offset_m: the goal at (x, y) = ")
    assert "outside the arm's workspace" in line and "no launch throws it there" in line
    return line


@pytest.mark.parametrize("command", ["solve", "sweep", "reproduce"])
@pytest.mark.parametrize("offset", _OUTSIDE)
def test_solving_commands_refuse_a_goal_outside_the_workspace(tmp_path, capsys, command,
                                                              offset):
    f = tmp_path / "t.yaml"
    f.write_text(f"goal_offset_m: [{offset[0]}, {offset[1]}]\n")
    out = tmp_path / "out"
    args = [command, "--task", str(f), "--output", str(out)]
    line = _refused(capsys, main(args + (["--workers", "1"] if command != "solve" else [])))
    assert f"({0.979 + offset[0]:.4g}, {offset[1]:.4g}) m" in line
    assert not out.exists()


@pytest.mark.parametrize("command", ["execute", "robustness"])
def test_result_commands_refuse_a_goal_outside_the_workspace(tmp_path, capsys, b7_plan,
                                                             result_of_plan, command):
    """A result whose task's goal is outside the workspace (as an older solve could write
    it): refused before anything runs, the directory as it was. (Its plan, without a
    virtual force, is what execute plays.)"""
    from drake_cito.task import Task
    from drake_cito.yaml_io import dump_yaml

    d = result_of_plan(b7_plan)
    (d / "task.yaml").write_text(dump_yaml(Task(beta=7.0, goal_offset_m=list(_OUTSIDE[0]))))
    np.savez(d / "trajectory.npz", u=b7_plan, gamma_sim=np.zeros(len(b7_plan)))
    before = sorted(p.name for p in d.iterdir())
    args = [command, "--result", str(d)]
    if command == "robustness":
        args += ["--samples", "1", "--engine", "mujoco", "--quiet"]
    _refused(capsys, main(args))
    assert sorted(p.name for p in d.iterdir()) == before
