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
