"""Bad input against internal errors at the command line (exit 2 against exit 1 and a log)."""

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drake_cito.cli import log_path, main
from drake_cito.errors import InputError, checking_input


def test_an_internal_value_error_is_not_bad_input(tmp_path, monkeypatch, capsys):
    """numpy's own ValueError from inside a command (here a singular matrix in the rollout
    of zero-torque, after its input was checked) is a bug: one line pointing at the log,
    exit 1, the traceback in the log."""
    import drake_cito.rollout

    def broken(*args, **kwargs):
        return np.linalg.inv(np.zeros((2, 2)))  # LinAlgError, a ValueError

    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))
    monkeypatch.setattr(drake_cito.rollout, "rollout", broken)
    code = main(["zero-torque", "--beta", "7"])
    err = capsys.readouterr().err.strip().splitlines()
    log = tmp_path / "state" / "drake-cito" / "error.log"
    assert code == 1
    assert len(err) == 1 and "internal error" in err[0] and str(log) in err[0]
    assert "bad input" not in err[0] and "Traceback" not in err[0]
    text = log.read_text()
    assert "drake-cito zero-torque --beta 7" in text and "LinAlgError" in text
    assert "Traceback (most recent call last)" in text and "in broken" in text


def test_the_log_follows_xdg_state_home(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path))
    assert log_path() == tmp_path / "drake-cito" / "error.log"
    monkeypatch.delenv("XDG_STATE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert log_path() == tmp_path / "home" / ".local" / "state" / "drake-cito" / "error.log"


def test_validation_raises_input_errors(tmp_path):
    from drake_cito.settings import load_settings
    from drake_cito.task import Task, load_task, validate_task

    with pytest.raises(InputError, match="beta"):
        validate_task(dataclasses.replace(Task(), beta=float("nan")))
    with pytest.raises(InputError, match="does not exist"):
        load_task(tmp_path / "none.yaml")
    bad = tmp_path / "s.yaml"
    bad.write_text("no_such_setting: 1\n")
    with pytest.raises(InputError, match="s.yaml"):
        load_settings(bad)


def test_checking_input_converts_only_value_errors():
    with pytest.raises(InputError, match="x must be"):
        with checking_input():
            raise ValueError("x must be positive")
    with pytest.raises(KeyError):
        with checking_input():
            raise KeyError("a bug stays a bug")


def test_bad_input_still_exits_2_without_a_log(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path))
    f = tmp_path / "t.yaml"
    f.write_text("goal_offset_m: [.nan, 0.0]\n")
    assert main(["task", "--task", str(f)]) == 2
    assert "goal_offset_m" in capsys.readouterr().err
    assert not (tmp_path / "drake-cito" / "error.log").exists()


def _zero_torque_result(out):
    """A complete result directory of the default task with the zero-torque plan."""
    from drake_cito.result import RESULT_KEYS, write_result
    from drake_cito.settings import Settings
    from drake_cito.task import Task

    task = Task()
    summary = {k: 0 for k in RESULT_KEYS if k != "engine"}
    summary.update(contact_model=task.contact_model, beta=task.beta)
    write_result(out, task=task, settings=Settings(), engine="mujoco", summary=summary,
                 arrays={"u": np.zeros((task.num_control_steps, 7))})
    return out


@pytest.mark.parametrize("script, flag, args, word", [
    ("robustness_table.py", "--results", ["--samples", "0"], "--samples"),
    ("robustness_table.py", "--results", ["--seed", "-1"], "--seed"),
    ("bench_mpc.py", "--result", ["--samples", "0"], "--samples"),
])
def test_developer_scripts_refuse_bad_sampling(tmp_path, script, flag, args, word):
    """The robustness table's and the MPC bench's sampling arguments, on a complete
    result: one line naming the argument, exit 2, and nothing run (each was a traceback
    from the worlds' sampling before)."""
    path = Path(__file__).resolve().parents[1] / "scripts" / script
    res = _zero_torque_result(tmp_path / "res")
    r = subprocess.run([sys.executable, str(path), flag, str(res), *args],
                       capture_output=True, text=True, timeout=300)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and word in lines[0], r.stderr
    assert r.stdout == ""


def test_an_output_file_must_be_a_file_in_an_existing_folder(tmp_path):
    """result.check_output_file, which the scripts' --json runs before any work: a
    directory, or a file in a folder that does not exist, is refused naming the flag."""
    from drake_cito.result import check_output_file

    check_output_file(tmp_path / "new.json", name="--json")  # a new file: accepted
    with pytest.raises(ValueError, match="^--json: .* is a directory"):
        check_output_file(tmp_path, name="--json")
    with pytest.raises(ValueError, match="^--json: no directory"):
        check_output_file(tmp_path / "missing" / "a.json", name="--json")
