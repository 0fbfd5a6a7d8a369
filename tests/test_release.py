"""A cube let go with a launch speed, in the perturbed worlds (drake_cito/release.py), and
scripts/release_ceiling.py.

The tolerances come from what the engines measure (README, "Pushes that keep contact"). A
semi-implicit Euler step h (the world's physics step, ``Settings.world_physics_step_s``)
makes a slide at constant deceleration a from speed v v^2 / (2 a) - v h / 2 long (the
position takes the velocity at the end of each step), so the tests compare with that
discrete-time slide; the launch from rest contact makes the cube
hop, which moved the stop by at most 3.0 mm from it over D = 0.08-0.25 m in either engine
(measured with the worlds at 10 ms; at 2 ms the nominal slides stay within it).
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drake_cito.control.world import make_world
from drake_cito.perturbation import NOMINAL, Sample
from drake_cito.release import (
    GRAVITY_M_S2,
    coulomb_speed,
    coulomb_success,
    push_direction,
    sample_speed,
    slide,
    slide_distance,
)
from drake_cito.settings import Settings
from drake_cito.task import Task

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "release_ceiling.py"
TASK = Task(beta=7.0)
#: How far the hops moved the stop from the discrete-time Coulomb slide, at most [m].
HOP_TOLERANCE_M = 0.003


def _discrete_slide(v: float, mu: float, h: float) -> float:
    return v * v / (2 * mu * GRAVITY_M_S2) - v * h / 2


@pytest.fixture(scope="module", params=["drake", "mujoco"])
def worlds(request):
    """The nominal world and the worlds with friction and mass changed, of one engine."""
    s = Settings()
    make = {"nominal": NOMINAL, "friction x0.8": Sample(friction_factor=[1.0, 0.8, 0.8]),
            "mass x0.8": Sample(cube_mass_factor=0.8), "mass x1.2": Sample(cube_mass_factor=1.2)}
    return s, {k: make_world(request.param, task=TASK, settings=s, sample=v)
               for k, v in make.items()}


@pytest.mark.parametrize("release_m", [0.25, 0.12])
def test_a_launched_cube_stops_where_coulomb_friction_stops_it(worlds, release_m):
    """At v = sqrt(2 mu g D) the cube slides D - v h / 2 (within the hops' 3 mm): the
    corner spheres on the table decelerate it by mu g. Measured: within 0.8 mm at these D."""
    s, w = worlds
    v = coulomb_speed(s, release_m)
    run = slide(w["nominal"], TASK, release_m=release_m, speed_m_s=v)
    assert not run["touching"].any()  # the parked arm stays clear
    mu = s.pair_friction("object", "table")
    assert slide_distance(run, TASK) == pytest.approx(
        _discrete_slide(v, mu, s.world_physics_step_s()), abs=HOP_TOLERANCE_M)
    assert np.linalg.norm(run["x"][-1, 21:27]) < 1e-3  # at rest by the horizon


def test_a_fifth_less_friction_slides_a_quarter_farther(worlds):
    """Each of the cube's and the table's friction times 0.8 (the pair's times 0.8): the
    slide plus the step's v h / 2 is 1 / 0.8 times the nominal one, within 1 %
    (measured 1.2504 in MuJoCo and 1.2462 in Drake at D = 0.25 m)."""
    s, w = worlds
    d = 0.25
    v = coulomb_speed(s, d)
    a, b = (slide_distance(slide(w[k], TASK, release_m=d, speed_m_s=v), TASK)
            + v * s.world_physics_step_s() / 2 for k in ("nominal", "friction x0.8"))
    assert b / a == pytest.approx(1 / 0.8, rel=0.01)


def test_the_cube_mass_leaves_the_slide_unchanged(worlds):
    """Coulomb's deceleration does not depend on the mass; the mass factors 0.8 and 1.2 move
    the stop by less than 1 mm (measured: 0.5 mm in Drake, 0.0 mm in MuJoCo). MuJoCo's
    world kept the constants the compiler derived from the nominal mass until it called
    mj_setConst: these slid 30 mm farther and 21 mm shorter at D = 0.12 m."""
    s, w = worlds
    d = 0.12
    v = coulomb_speed(s, d)
    base = slide_distance(slide(w["nominal"], TASK, release_m=d, speed_m_s=v), TASK)
    for k in ("mass x0.8", "mass x1.2"):
        got = slide_distance(slide(w[k], TASK, release_m=d, speed_m_s=v), TASK)
        assert got == pytest.approx(base, abs=1e-3), k


def test_coulomb_rule_on_samples():
    """The rule alone: a sample with the pair friction 1.25 times the nominal one stops
    0.2 D short; at D = 0.05 m that is 1 cm (a success), at D = 0.25 m 5 cm (a miss)."""
    s = Settings()
    fast = Sample(friction_factor=[1.0, 1.25, 1.25])
    assert coulomb_success(TASK, s, [fast], release_m=0.05)["friction_only"] == 1.0
    assert coulomb_success(TASK, s, [fast], release_m=0.25)["friction_only"] == 0.0
    # a 0.06 rad turn is outside the 0.05 rad tolerance whatever the friction
    turned = Sample(cube_yaw_rad=0.06)
    assert coulomb_success(TASK, s, [turned], release_m=0.05) == {
        "friction_only": 1.0, "with_pose": 0.0}


def _script(*args):
    return subprocess.run([sys.executable, str(SCRIPT), "--quiet", *args],
                          capture_output=True, text=True, timeout=300)


def test_script_json_on_two_samples(tmp_path, first_samples):
    """The first two samples of seed 0 at D = 0.12 m: Coulomb's rule and speed for them;
    per engine the nominal slide at Coulomb's speed v h / 2 short (within the hops), the
    calibrated launch for every sample, the first sample's end where its world's slide
    ends, and the rates, median, worst and highest hop those of the per-sample rows."""
    out = tmp_path / "ceiling.json"
    r = _script("--samples", "2", "--releases", "0.12", "--json", str(out))
    assert r.returncode == 0, r.stderr
    res = json.loads(out.read_text())
    assert res["samples"] == 2 and res["seed"] == 0 and res["launch"] == "nominal"
    assert res["engines"] == ["drake", "mujoco"]
    (row,) = res["rows"]
    s, d, samples = Settings(), 0.12, first_samples[:2]
    assert row["release_m"] == d and row["coulomb_speed_m_s"] == coulomb_speed(s, d)
    assert row["coulomb"] == coulomb_success(TASK, s, samples, release_m=d)
    tol_p, tol_o = TASK.success_tolerance_m, TASK.orientation_tolerance_rad
    for e in ("drake", "mujoco"):
        got = row[e]
        v = got["launch_speed_m_s"]
        assert got["nominal_slide_error_at_coulomb_speed_m"] == pytest.approx(
            -row["coulomb_speed_m_s"] * s.world_physics_step_s() / 2, abs=HOP_TOLERANCE_M)
        # the calibrated launch is faster than Coulomb's: the step's v h / 2 is made up
        assert v > row["coulomb_speed_m_s"]
        world = make_world(e, task=TASK, settings=s, sample=samples[0])
        end = slide(world, TASK, release_m=d, speed_m_s=v)["x"][-1, 11:14]
        per = got["per_sample"]
        assert per[0]["final_error_m"] == pytest.approx(
            np.linalg.norm(end - TASK.goal_position_W()), rel=0, abs=1e-12)
        assert [p["launch_speed_m_s"] for p in per] == [v, v]
        err = np.array([p["final_error_m"] for p in per])
        ori = np.array([p["final_orientation_error_rad"] for p in per])
        ok = [p["success"] for p in per]
        assert ok == [bool(a <= tol_p and b <= tol_o) for a, b in zip(err, ori)]
        assert got["success_rate"] == np.mean(ok)
        assert got["within_position"] == np.mean(err <= tol_p)
        assert got["median_error_m"] == np.median(err) and got["worst_error_m"] == err.max()
        assert got["median_orientation_error_rad"] == np.median(ori)
        assert got["max_hop_m"] == max(p["max_hop_m"] for p in per) and got["arm_touched"] == 0
        assert (f"| 0.12 | {100 * row['coulomb']['friction_only']:.0f} % / "
                f"{100 * row['coulomb']['with_pose']:.0f} % | {e} | {v:.3f} "
                f"| {100 * got['success_rate']:.0f} % |") in r.stdout


@pytest.mark.parametrize("engine", ["drake", "mujoco"])
def test_the_sample_launch_stops_that_samples_cube_at_the_goal(engine):
    """The oracle's launch: in a world with less friction and the cube shifted along and
    across the push, the speed found in that world stops the cube at the goal along the
    push, within 2 mm: the slide is not continuous in the speed (the step in which the
    cube sticks; in Drake, for this sample, 1.6 mm between two speeds 1e-6 m/s apart), so
    the bisection ends on a jump. The nominal world's launch misses by more than 1.5 cm
    there, and the sample's speed is slower (less friction, the cube 4 mm nearer)."""
    from drake_cito.release import calibrate_speed

    s = Settings()
    sample = Sample(friction_factor=[1.0, 0.85, 0.9], cube_shift_W=[0.004, -0.003])
    world = make_world(engine, task=TASK, settings=s, sample=sample)
    u = push_direction(TASK)

    def miss(v):
        run = slide(world, TASK, release_m=0.15, speed_m_s=v)
        return float((run["x"][-1, 11:13] - TASK.goal_position_W()[:2]) @ u)

    v = sample_speed(world, TASK, release_m=0.15)
    assert abs(miss(v)) < 2e-3, miss(v)
    nominal = make_world(engine, task=TASK, settings=s, sample=NOMINAL)
    v_nominal = calibrate_speed(nominal, TASK, release_m=0.15)
    assert miss(v_nominal) > 0.015, miss(v_nominal)
    assert v < v_nominal - 0.02


def test_script_sample_launch_records_each_samples_speed(tmp_path):
    out = tmp_path / "ceiling.json"
    r = _script("--samples", "3", "--releases", "0.12", "--engine", "mujoco",
                "--launch", "sample", "--json", str(out))
    assert r.returncode == 0, r.stderr
    res = json.loads(out.read_text())
    assert res["launch"] == "sample"
    got = res["rows"][0]["mujoco"]
    speeds = [p["launch_speed_m_s"] for p in got["per_sample"]]
    assert len(set(speeds)) == 3  # each sample its own
    assert got["launch_speed_m_s"] == pytest.approx(float(np.median(speeds)))
    assert "each sample's own" in r.stdout


def test_a_coulomb_launch_is_coulombs_speed_and_an_unknown_launch_is_refused():
    from drake_cito.release import ceiling

    res = ceiling(task=TASK, settings=Settings(), samples=[NOMINAL], engines=("mujoco",),
                  releases=(0.12,), launch="coulomb")
    row = res["rows"][0]
    assert res["launch"] == "coulomb"
    v_c = coulomb_speed(Settings(), 0.12)
    assert row["mujoco"]["launch_speed_m_s"] == v_c
    assert [p["launch_speed_m_s"] for p in row["mujoco"]["per_sample"]] == [v_c]
    with pytest.raises(ValueError, match="launch"):
        ceiling(task=TASK, settings=Settings(), samples=[NOMINAL], releases=(0.12,),
                engines=(), launch="fast")


def test_a_short_sample_slide_is_bracketed_by_the_samples_own_friction():
    """calibrate_speed brackets the speed around Coulomb's for the slide asked and the
    world's own friction: a cube shifted 5 mm toward the goal, with 0.8 times the cube's
    and the table's friction, launched 10.1 mm before the goal, has about 5 mm to go, and
    the speed found slides it there (a bracket around Coulomb's speed for the release
    distance, as before the fix, held no such speed); so for a friction factor of 0.4,
    whose speed lies below a bracket around the nominal friction's (which the previous
    fix used). A slide of 0 m, and in ``ceiling`` a sample launch from no more than twice
    the samples' largest shift, are refused."""
    from drake_cito.release import calibrate_speed, ceiling, launch_state

    sample = Sample(cube_shift_W=[0.005, 0.0], friction_factor=[1.0, 0.8, 0.8])
    world = make_world("mujoco", task=TASK, settings=Settings(), sample=sample)
    v = sample_speed(world, TASK, release_m=0.0101)
    to_goal = float((TASK.goal_position_W()[:2] - launch_state(
        world, TASK, release_m=0.0101, speed_m_s=0.0)[11:13]) @ push_direction(TASK))
    assert abs(slide_distance(slide(world, TASK, release_m=0.0101, speed_m_s=v), TASK)
               - to_goal) < 1e-4
    assert v < coulomb_speed(Settings(), 0.0101)  # less friction, a shorter slide
    # A wider friction range (factor 0.4, Perturbations(friction_factor_range=0.6)): the
    # speed lies below 0.7 times Coulomb's at the nominal friction, and is found.
    slippery = Sample(friction_factor=[1.0, 0.4, 0.4])
    world = make_world("mujoco", task=TASK, settings=Settings(), sample=slippery)
    v = calibrate_speed(world, TASK, release_m=0.05)
    assert v < 0.7 * coulomb_speed(Settings(), 0.05)
    assert abs(slide_distance(slide(world, TASK, release_m=0.05, speed_m_s=v), TASK)
               - 0.05) < 1e-4
    with pytest.raises(ValueError, match="slide_m"):
        calibrate_speed(world, TASK, release_m=0.05, slide_m=0.0)
    with pytest.raises(ValueError, match="twice"):
        ceiling(task=TASK, settings=Settings(), samples=[NOMINAL, sample], engines=(),
                releases=(0.12, 0.01), launch="sample")


@pytest.mark.parametrize("args, word", [
    (["--launch", "fast"], "launch"),
    (["--launch", "sample", "--releases", "0.01"], "shift"),
    (["--releases", "0.3"], "release distance"),
    (["--releases", "-0.1"], "release distance"),
    (["--samples", "0"], "samples"),
    (["--seed", "-1"], "seed"),
    (["--engine", "bullet"], "engine"),
    (["--samples", "two"], "samples"),
    (["--json", "."], "directory"),
])
def test_script_bad_input_is_one_line_and_exit_2(args, word):
    r = _script(*args)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and word in lines[0], r.stderr
    assert r.stdout == ""


@pytest.mark.slow
def test_a_perfect_release_at_the_braking_limit_stays_below_90_percent():
    """The README's conclusion on the release ceiling: launched perfectly for the nominal
    world 0.179 m before the goal (where the plate can still brake), friction's spread
    leaves the cube within the position tolerance in fewer than 90 % of the standard
    samples in both engines (measured with seed 0 in the 2 ms worlds: 81 % Drake, 84 %
    MuJoCo), while from 0.12 m it does in at least 90 % (97 % in both). Within both
    tolerances: 9 % and 66 % from 0.179 m, 38 % and 84 % from 0.12 m, for the launch, a
    velocity given at once, turns the cube on its corner contacts (Drake's the most: median
    0.13 and 0.08 rad); with the worlds at 10 ms both rates were 81 % and 97 %."""
    from drake_cito.perturbation import Perturbations, sample_perturbations
    from drake_cito.release import ceiling

    samples = sample_perturbations(Perturbations(), samples=32, seed=0)
    res = ceiling(task=TASK, settings=Settings(), samples=samples, releases=(0.179, 0.12))
    far, near = res["rows"]
    for e in ("drake", "mujoco"):
        assert far[e]["within_position"] < 0.9, e
        assert near[e]["within_position"] >= 0.9, e


def test_calibrate_speed_returns_the_closest_slide_tried_at_a_jump(monkeypatch):
    """Where the slide jumps across slide_m (the step in which the cube sticks, or a tip),
    the bisection closes in on the jump: the speed returned is the one tried whose slide
    came closest (2 mm short here), never the untried midpoint of the last bracket, which
    may lie on the jump's far side (11.5 mm long)."""
    from types import SimpleNamespace

    import drake_cito.release as release

    v_c = coulomb_speed(Settings(), 0.15)
    jump = 1.03 * v_c
    tried = []

    def fake_slide(world, task, *, release_m, speed_m_s):
        tried.append(speed_m_s)
        return {"v": speed_m_s}

    monkeypatch.setattr(release, "slide", fake_slide)
    # the slide grows with the speed and jumps from 2 mm short to 11.5 mm long at `jump`
    monkeypatch.setattr(release, "slide_distance", lambda run, task: 0.15 + (
        0.0115 if run["v"] >= jump else -0.002 + 0.05 * (run["v"] - jump) / v_c))
    world = SimpleNamespace(name="fake", settings=Settings(), sample=NOMINAL)
    v = release.calibrate_speed(world, TASK, release_m=0.15, iterations=30)
    assert v in tried and v < jump
    assert jump - v < 1e-6 * v_c  # and it is the closest to the jump from below
