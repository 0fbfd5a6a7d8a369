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
