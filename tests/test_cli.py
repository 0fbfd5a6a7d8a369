import json
import subprocess
import sys

import pytest

from drake_cito.cli import main


@pytest.mark.parametrize("beta,phi0", [(5, 0.30), (6, 0.17), (7, 0.11)])
def test_task_reports_the_papers_initial_distance(capsys, beta, phi0):
    assert main(["task", "--beta", str(beta), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert abs(info["phi0"] - phi0) <= 0.02
    for key in ("beta", "q0", "ee_candidate_W", "object_candidate_W", "phi0", "object_pose_W",
                "goal_position_W", "robot_base_W", "time_step_s"):
        assert key in info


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
    assert code == 2 and len(err.strip().splitlines()) == 1
