"""Settings files: the knobs that were measured and removed are unknown keys now."""

import pytest

from drake_cito.settings import PhysicalSettings, SearchSettings, load_settings

# Each removed setting, as a settings file would set it, and the key the error must name.
# Their measurements are in README.md ("Measured alternatives").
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
    (so the test above fails for the key, not for the file)."""
    path = tmp_path / "settings.yaml"
    path.write_text("physical:\n  polish:\n    stall_iterations: 7\n  ee_speed_weight: 0.5\n")
    s = load_settings(path)
    assert s.physical.polish.stall_iterations == 7 and s.physical.ee_speed_weight == 0.5
    assert s.physical.reach.stall_iterations == 20  # the stage defaults stay
