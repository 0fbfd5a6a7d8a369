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


def test_a_bug_in_a_stage_leaves_its_traceback_in_the_result_directory(tmp_path, monkeypatch,
                                                                       capsys):
    """A TypeError in the reach stage (a bug, not bad input): the solve goes on from
    discovery's plan (stage_failed, exit 1, not 2), the one line on stderr names the error
    and <output>/error.log, and error.log holds the stage's label and the traceback down to
    the function that raised."""
    from drake_cito.stages import physical

    def reach_with_a_bug(self, plan, ctx):
        return len(plan.u) + None  # TypeError

    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))
    monkeypatch.setattr(physical.Reach, "run", reach_with_a_bug)
    (tmp_path / "s.yaml").write_text("workers: 1\nsolver:\n  max_iterations: 1\n"
                                     "physical:\n  starts: 1\n  robust: false\n")
    out = tmp_path / "out"
    code = main(["solve", "--contact-model", "vscm", "--beta", "7", "--engine", "mujoco",
                 "--no-robustness", "--settings", str(tmp_path / "s.yaml"),
                 "--output", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    log = out / "error.log"
    assert code == 1
    line = [e for e in err if "stage reach[0] failed (" in e]  # as it happened
    assert len(line) == 1, err
    assert "TypeError: unsupported operand" in line[0] and f"traceback is in {log}" in line[0]
    text = log.read_text()
    assert "stage reach[0] (vscm beta=7 on mujoco)" in text
    assert "Traceback (most recent call last)" in text and "in reach_with_a_bug" in text
    assert text.rstrip().splitlines()[-1].startswith("TypeError: unsupported operand")
    assert not (tmp_path / "state").exists()  # not the internal-error log: the solve went on


@pytest.mark.parametrize("bug", [AttributeError, TypeError, KeyError])
def test_a_bug_in_the_yaml_loader_is_not_bad_input(tmp_path, monkeypatch, capsys, bug):
    """A well-formed task file, and the loader itself breaks: an internal error (exit 1,
    the traceback in the log), where every exception of the loader used to be bad input."""
    import pydrake.common.yaml

    def broken_loader(**kwargs):
        raise bug("the loader's own bug")

    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))
    monkeypatch.setattr(pydrake.common.yaml, "yaml_load_typed", broken_loader)
    f = tmp_path / "t.yaml"
    f.write_text("beta: 6.0\n")
    assert main(["task", "--task", str(f)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"drake-cito: internal error ({bug.__name__}")
    assert "in broken_loader" in (tmp_path / "state" / "drake-cito" / "error.log").read_text()


@pytest.mark.parametrize("option, text, message", [
    ("--task", "beta: [6.0\n", "task file {f}: line 2, column 1: expected ',' or ']'"),
    ("--task", "goal_offset_m: 0.25\n",
     "task file {f}: goal_offset_m: expected a list, got the single value 0.25"),
    ("--task", "ee_candidate: right_hand\n",
     "task file {f}: ee_candidate: expected a mapping of Candidate's fields"),
    ("--task", "goal_offset_m: [{x: 0.25}, 0.0]\n",
     "task file {f}: goal_offset_m[0]: expected a single value, got a mapping"),
    ("--task", "ee_candidate:\n  fram: right_hand\n",
     "task file {f}: unknown key 'ee_candidate.fram' (the keys of Candidate: frame, p_FC)"),
    ("--task", "num_control_steps: 2.5\n", "task file {f}: Expected a <class 'int'> value"),
    ("--task", "beta: six\n", "task file {f}: could not convert string to float: 'six'"),
    ("--task", "", "task file {f}: expected a mapping of Task's fields, got nothing"),
    ("--settings", "physical:\n  polish: 3\n",
     "settings file {f}: physical.polish: expected a mapping of SearchSettings's fields"),
])
def test_what_is_wrong_with_a_file_is_bad_input(tmp_path, capsys, option, text, message):
    """A parse error, an unknown key, a mapping, list or single value where the field
    wants another, a value of the wrong type: one line naming the file and the field, exit
    2 (a scalar for a list was a TypeError inside Drake's loader)."""
    f = tmp_path / "f.yaml"
    f.write_text(text)
    assert main(["task", option, str(f)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("drake-cito: error: " + message.format(f=f)), err
