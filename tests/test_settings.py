"""Settings files: the knobs that were measured and removed are unknown keys now."""

from dataclasses import fields, is_dataclass, replace

import pytest

from drake_cito.settings import (
    PhysicalSettings,
    SearchSettings,
    Settings,
    load_settings,
    validate_settings,
)
from drake_cito.yaml_io import dump_yaml

# Each removed setting, as a settings file would set it, and the key the error must name.
# Their measurements are in docs/alternatives.md.
REMOVED = {
    "restarts": "physical:\n  polish:\n    restarts: 2\n",
    "restart_shrink": "physical:\n  reach:\n    restart_shrink: 3.0\n",
    "update": "physical:\n  robust_search:\n    update: cem\n",
    "elites": "physical:\n  polish:\n    elites: 8\n",
    "smoothing": "physical:\n  polish:\n    smoothing: 0.3\n",
    "cube_speed_weight": "physical:\n  cube_speed_weight: 50.0\n",
    "cube_spin_weight": "physical:\n  cube_spin_weight: 25.0\n",
    "polish_target_margin": "physical:\n  polish_target_margin: 0.5\n",
    "robust_cost": "physical:\n  robust_cost: errors\n",
}


@pytest.mark.parametrize("key", sorted(REMOVED))
def test_a_removed_knob_is_an_unknown_key(key, tmp_path):
    path = tmp_path / "settings.yaml"
    path.write_text(REMOVED[key])
    with pytest.raises(ValueError, match=key):
        load_settings(path)
    fields = set(SearchSettings.__dataclass_fields__) | set(PhysicalSettings.__dataclass_fields__)
    assert key not in fields


def test_a_kept_search_knob_still_loads(tmp_path):
    """The same file shape with a setting that stays: loading works and the value lands
    (so the test above fails for the key, not for the file), and nothing else moves: the
    polish stage keeps its own defaults (100 iterations, a stall of 25), not a plain
    SearchSettings' (60 and 20)."""
    path = tmp_path / "settings.yaml"
    path.write_text("physical:\n  polish:\n    stall_iterations: 7\n  ee_speed_weight: 0.5\n")
    s = load_settings(path)
    d = Settings()
    expected = replace(d, physical=replace(
        d.physical, ee_speed_weight=0.5,
        polish=replace(d.physical.polish, stall_iterations=7)))
    assert s == expected
    # the stage's own defaults differ from a plain SearchSettings': a reset would show
    assert (d.physical.polish.iterations, SearchSettings().iterations) == (100, 60)


def _leaves(obj, prefix=""):
    """(dotted name, value) of every field of a settings dataclass, nested ones opened."""
    for f in fields(obj):
        value = getattr(obj, f.name)
        if is_dataclass(value):
            yield from _leaves(value, f"{prefix}{f.name}.")
        else:
            yield f"{prefix}{f.name}", value


_OTHER_CHOICE = {"discrete_contact_approximation": "sap", "mujoco_cone": "pyramidal",
                 "solver.solver": "ipopt", "physical.search_engine": "drake"}


def _changed(obj, prefix=""):
    """obj with every leaf changed and still valid: another choice, a flag flipped (but
    physical.robust, which robust_scenes > 0 needs), an integer + 1, a number or list of
    numbers halved (a zero made 0.5)."""
    out = {}
    for f in fields(obj):
        name, value = f"{prefix}{f.name}", getattr(obj, f.name)
        if is_dataclass(value):
            out[f.name] = _changed(value, f"{name}.")
        elif name in _OTHER_CHOICE:
            out[f.name] = _OTHER_CHOICE[name]
        elif isinstance(value, bool):
            out[f.name] = value if name == "physical.robust" else not value
        elif isinstance(value, int):
            out[f.name] = value + 1
        elif isinstance(value, float):
            out[f.name] = value / 2 if value else 0.5
        elif isinstance(value, list):
            out[f.name] = [v / 2 for v in value]
        else:
            raise AssertionError(f"{name}: give this kind of field another value here")
    return replace(obj, **out)


def test_a_result_settings_file_reloads_to_the_same_settings(tmp_path):
    """A result's settings.yaml (dump_yaml) loads back to the very settings it was written
    from, with every field away from its default: no field is dropped, rounded or reset
    by a nested stage's defaults on the way, so a result can be solved again as it was."""
    s = validate_settings(_changed(Settings()))
    changed = [name for (name, a), (_, b) in zip(_leaves(s), _leaves(Settings())) if a != b]
    assert changed == [name for name, _ in _leaves(Settings()) if name != "physical.robust"]
    path = tmp_path / "settings.yaml"
    path.write_text(dump_yaml(s))
    assert load_settings(path) == s


@pytest.mark.parametrize("h, bound, n", [(0.01, 0.002, 5), (0.005, 0.002, 3), (0.001, 0.002, 1),
                                         (0.01, 0.003, 4), (0.01, 0.01, 1), (0.01, 0.05, 1)])
def test_a_worlds_physics_step_is_the_fewest_equal_steps_within_its_bound(h, bound, n):
    """A world splits each simulation step h into the fewest equal physics steps no longer
    than world_time_step_s; any h validates with the default bound."""
    from dataclasses import replace

    from drake_cito.settings import validate_settings

    s = validate_settings(replace(Settings(), time_step_s=h, world_time_step_s=bound))
    assert s.world_substeps() == n
    assert s.world_physics_step_s() <= bound * (1 + 1e-9)
    if n > 1:
        assert h / (n - 1) > bound
    # The contact-implicit MPC's planner splits a simulation step by the same rule.
    p = validate_settings(replace(Settings(), time_step_s=h, planner_time_step_s=bound))
    assert p.planner_substeps() == n
    assert p.planner_step_s() <= bound * (1 + 1e-9)


@pytest.mark.parametrize("field", ["world_time_step_s", "planner_time_step_s"])
@pytest.mark.parametrize("bad", [0.0, -0.005, float("nan"), float("inf")])
def test_a_step_bound_that_is_not_a_finite_positive_number_is_refused(field, bad):
    from dataclasses import replace

    from drake_cito.settings import validate_settings

    with pytest.raises(ValueError, match=field):
        validate_settings(replace(Settings(), **{field: bad}))
