"""The ceiling of a push that lets go of the cube: a perfect launch, then friction alone.

The paper's goal lies beyond what the arm can carry the cube to (docs/robustness.md, "Pushes
that keep contact"), so the cube slides the last stretch on its own and friction decides
where it stops. This module measures how well that can go at best, in the perturbed worlds
of the robustness test (``control/world.py``, ``perturbation.py``): the cube, settled and
then shifted and turned by the sample as in the robustness test, is placed `release_m` (D)
before the goal along the push and given the launch speed v along the push; the arm is held
where the worlds park it (q0, tau = torque_factor * C_hat, u = 0); the world runs its
horizon and the cube's end pose is judged by the robustness test's rule (``summarize``:
within the task's 0.02 m and 0.05 rad of the goal at t = horizon).

The launch speed (``LAUNCHES``) is, with "nominal" (the default), the speed at which the
NOMINAL world's cube stops at the goal, found by bisection on the slide distance, per
engine (a semi-implicit Euler step h, the world's physics step, makes a slide at constant
deceleration v^2 / (2 a) - v h / 2 long: about 1 mm short of Coulomb's at 2 ms); the same
for every sample: a
perfect launch for the nominal world. With "coulomb" it is v = sqrt(2 mu g D), mu the
settings' pair friction of cube and table. With "sample" it is found the same way in each
sample's own world, for the slide that ends at the goal along the push from that sample's
shifted start: what a controller that knew the sample's friction and the cube's position
exactly could launch at best (an oracle).

The launch is from rest contact: the cube's velocity is set, its contact forces are those
of a cube at rest. Both engines then let it hop (the friction's moment tips it forward in
the first step, the front corners dig in; up to 27 mm at 1.6 m/s), which ``max_hop_m``
records. The mean deceleration stays mu g while the cube slides (the friction impulse is mu
times the normal one, and that averages to m g).

``coulomb_success`` is the same test by the rule alone: the cube stops D / f from its
launch point, f = the sample's pair friction over the nominal one.
"""

from __future__ import annotations

import numpy as np

from drake_cito.control.open_loop import OpenLoop
from drake_cito.control.push_path import GRAVITY_M_S2, release_speed
from drake_cito.control.world import make_world, summarize
from drake_cito.perturbation import NOMINAL, perturbed_settings
from drake_cito.robustness import aggregate
from drake_cito.settings import ENGINES

#: The release distances the script measures by default [m before the goal].
RELEASES_M = (0.25, 0.179, 0.15, 0.12, 0.08)
#: The launch speeds (module notes): tuned on the nominal world, Coulomb's, each sample's own.
LAUNCHES = ("nominal", "coulomb", "sample")


def push_direction(task) -> np.ndarray:
    """The unit vector (2,) of the push in the table's plane: start to goal."""
    d = np.asarray(task.goal_offset_m, dtype=float)
    return d / np.linalg.norm(d)


def check_release(task, release_m: float) -> float:
    """release_m as a float; ValueError unless 0 < D <= the goal's distance from the task's
    start (farther back, the cube would start nearer the parked arm than the task's)."""
    d_max = float(np.linalg.norm(task.goal_offset_m))
    try:
        d = float(release_m)
    except (TypeError, ValueError):
        raise ValueError(f"a release distance must be a number, got {release_m!r}") from None
    if not np.isfinite(d) or d <= 0 or d > d_max + 1e-12:
        raise ValueError(f"a release distance must lie in (0, {d_max:g}] m (the goal's "
                         f"distance from the task's start), got {release_m!r}")
    return d


def coulomb_speed(settings, release_m: float) -> float:
    """v = sqrt(2 mu g D) [m/s], mu the nominal pair friction of cube and table
    (``push_path.release_speed``'s rule)."""
    return release_speed(s_release=0.0, s_goal_face=release_m,
                         mu=settings.pair_friction("object", "table"))


def launch_state(world, task, *, release_m: float, speed_m_s: float) -> np.ndarray:
    """The world's start (27,) (the settled cube, shifted and turned by the sample) moved
    so that the cube's unshifted centre lies release_m before the goal along the push,
    with velocity speed_m_s along the push."""
    u = push_direction(task)
    x = np.array(world.x0, dtype=float)
    start = np.asarray(task.object_position_W[:2], dtype=float)
    x[11:13] += task.goal_position_W()[:2] - release_m * u - start
    x[24:26] = speed_m_s * u
    return x


def slide(world, task, *, release_m: float, speed_m_s: float) -> dict:
    """The launched cube over the world's horizon, the arm held (u = 0): the world's run
    (t, x, touching, ...) and x0."""
    x0 = launch_state(world, task, release_m=release_m, speed_m_s=speed_m_s)
    run = world.execute(OpenLoop(), np.zeros((task.num_control_steps, 7)), x0=x0)
    run["x0"] = x0
    return run


def slide_distance(run: dict, task) -> float:
    """How far the cube's centre went along the push [m] (NaN if the run diverged)."""
    x = run["x"]
    return float(np.dot(x[-1, 11:13] - run["x0"][11:13], push_direction(task)))


def max_hop_m(run: dict) -> float:
    """The highest the cube's centre rose above its start during the run [m]."""
    z = run["x"][:, 13]
    return float(np.nanmax(z) - z[0])


def calibrate_speed(world, task, *, release_m: float, slide_m: float | None = None,
                    iterations: int = 40, tolerance_m: float = 1e-5) -> float:
    """The launch speed [m/s] at which `world`'s cube, launched release_m before the goal,
    slides slide_m (default release_m; > 0), by bisection on the slide distance in
    [0.7, 1.4] x Coulomb's speed over slide_m for the world's own friction (its sample's
    factors applied; stops at tolerance_m)."""
    target = release_m if slide_m is None else float(slide_m)
    if not target > 0:
        raise ValueError(f"slide_m: a slide must be longer than 0 m, got {target:g}")
    v_c = coulomb_speed(perturbed_settings(world.settings, world.sample), target)
    lo, hi = 0.7 * v_c, 1.4 * v_c

    def excess(v):
        return slide_distance(slide(world, task, release_m=release_m, speed_m_s=v), task) \
            - target

    e_lo, e_hi = excess(lo), excess(hi)
    if not (e_lo < 0 < e_hi):
        raise RuntimeError(f"{world.name}: no launch speed in [{lo:.3f}, {hi:.3f}] m/s "
                           f"brackets a slide of {target:g} m")
    # The slide jumps where the step in which the cube sticks changes, or where it tips:
    # the bisection closes in on such a jump, so it returns the speed tried whose slide
    # came closest to slide_m (not the last midpoint, which may lie on either side).
    best = min((abs(e_lo), lo), (abs(e_hi), hi))
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        e = excess(mid)
        best = min(best, (abs(e), mid))
        if abs(e) <= tolerance_m:
            break
        lo, hi = (mid, hi) if e < 0 else (lo, mid)
    return best[1]


def friction_ratio(settings, sample) -> float:
    """The sample's pair friction of cube and table over the nominal one [-]."""
    return (perturbed_settings(settings, sample).pair_friction("object", "table")
            / settings.pair_friction("object", "table"))


def coulomb_success(task, settings, samples, *, release_m: float) -> dict:
    """The rule alone (the cube stops D / f from its launch point): success rates with the
    friction only (|D / f - D| within the position tolerance) and with the sample's shift
    and yaw added (the end point shifted, the yaw within the orientation tolerance)."""
    u = push_direction(task)
    n = np.array([-u[1], u[0]])
    tol_p, tol_o = task.success_tolerance_m, task.orientation_tolerance_rad
    friction, pose = [], []
    for s in samples:
        along = release_m / friction_ratio(settings, s) - release_m
        friction.append(abs(along) <= tol_p)
        shift = np.asarray(s.cube_shift_W, dtype=float)
        err = np.hypot(along + shift @ u, shift @ n)
        ori = task.orientation_error_rad(np.array([0.0, 0.0, s.cube_yaw_rad]))
        pose.append(bool(err <= tol_p and ori <= tol_o))
    return {"friction_only": float(np.mean(friction)), "with_pose": float(np.mean(pose))}


def sample_speed(world, task, *, release_m: float) -> float:
    """The "sample" launch [m/s]: the speed at which this world's cube (its own friction
    and mass), launched from where ``launch_state`` puts it (the sample's shift, and the
    settling, included), stops at the goal along the push."""
    x0 = launch_state(world, task, release_m=release_m, speed_m_s=0.0)
    to_goal = float((task.goal_position_W()[:2] - x0[11:13]) @ push_direction(task))
    return calibrate_speed(world, task, release_m=release_m, slide_m=to_goal)


def check_sample_releases(releases, *, max_shift_m: float) -> None:
    """A "sample" launch aims each sample's cube at the goal from its shifted start, which
    lies up to its shift (max_shift_m [m], the length of the largest) closer to the goal:
    refuse a release distance that is not more than twice that (ValueError naming
    releases), so that every sample's slide is at least half the release distance."""
    if releases and min(releases) <= 2 * max_shift_m:
        raise ValueError(f"releases: with the sample launch a release distance must exceed "
                         f"twice the largest cube shift ({2 * max_shift_m:g} m), got "
                         f"{min(releases):g}")


def ceiling(*, task, settings, samples, engines=ENGINES, releases=RELEASES_M,
            launch: str = "nominal", say=None) -> dict:
    """Per release distance and engine: the launch speed used (with launch="sample" the
    samples' median, each sample's in per_sample), the nominal world's error at Coulomb's
    speed, the success rate, median and worst error (``robustness.aggregate``), the median
    orientation error, the highest hop, how many runs the arm touched the cube in and per
    sample the error, orientation error, success and hop; and Coulomb's rule on the same
    samples. launch: one of LAUNCHES (module notes). The runs (``ceiling_runs``), then
    their record (``ceiling_record``); writes no file."""
    return ceiling_record(ceiling_runs(task=task, settings=settings, samples=samples,
                                       engines=engines, releases=releases, launch=launch,
                                       say=say), task=task)


def ceiling_runs(*, task, settings, samples, engines=ENGINES, releases=RELEASES_M,
                 launch: str = "nominal", say=None) -> dict:
    """The measurement of ``ceiling``: per release distance (rows) its Coulomb speed
    [m/s] and Coulomb's rule, and per engine the nominal world's launch speed [m/s], its
    slide error at Coulomb's speed [m] and each sample's run ("runs": ``summarize``'s
    record with launch_speed_m_s, max_hop_m and arm_touched)."""
    if launch not in LAUNCHES:
        raise ValueError(f"launch must be one of {', '.join(LAUNCHES)}, got {launch!r}")
    say = say or (lambda _msg: None)
    releases = [check_release(task, d) for d in releases]
    if launch == "sample":
        check_sample_releases(releases, max_shift_m=max(
            (float(np.hypot(*s.cube_shift_W)) for s in samples), default=0.0))
    rows = [{"release_m": d, "coulomb_speed_m_s": coulomb_speed(settings, d),
             "coulomb": coulomb_success(task, settings, samples, release_m=d)}
            for d in releases]
    for engine in engines:
        nominal = make_world(engine, task=task, settings=settings, sample=NOMINAL)
        for row in rows:
            row[engine] = _nominal_launch(nominal, task, row, launch=launch, say=say)
        for i, s in enumerate(samples):
            world = make_world(engine, task=task, settings=settings, sample=s)
            for row in rows:
                v = (sample_speed(world, task, release_m=row["release_m"])
                     if launch == "sample" else row[engine]["launch_speed_m_s"])
                row[engine]["runs"].append(_launched(world, task, row["release_m"], v))
            say(f"[release] {engine} sample {i + 1}/{len(samples)}")
    return {"engines": list(engines), "samples": len(samples), "launch": launch,
            "rows": rows}


def _nominal_launch(nominal, task, row: dict, *, launch: str, say) -> dict:
    """The nominal world's part of a row of ``ceiling_runs``: the launch speed (the
    calibrated one with launch="nominal", else Coulomb's), the slide error at Coulomb's
    speed, and no runs yet."""
    d, v_c = row["release_m"], row["coulomb_speed_m_s"]
    err = slide_distance(slide(nominal, task, release_m=d, speed_m_s=v_c), task) - d
    v = calibrate_speed(nominal, task, release_m=d) if launch == "nominal" else v_c
    say(f"[release] {nominal.name} D = {d:g} m: at Coulomb's speed {v_c:.4f} m/s the "
        f"nominal cube stops {err * 1e3:+.1f} mm from the goal along the push"
        + ("; launch speed per sample" if launch == "sample"
           else f"; launch speed {v:.4f} m/s"))
    return {"launch_speed_m_s": v, "nominal_slide_error_at_coulomb_speed_m": err, "runs": []}


def _launched(world, task, release_m: float, speed_m_s: float) -> dict:
    """One launch in `world`: ``summarize``'s record of the slide, with the launch speed,
    the highest hop and whether the arm touched the cube."""
    run = slide(world, task, release_m=release_m, speed_m_s=speed_m_s)
    summ = summarize(run, task=task)
    summ["launch_speed_m_s"] = speed_m_s
    summ["max_hop_m"] = max_hop_m(run)
    summ["arm_touched"] = bool(np.any(run["touching"]))
    return summ


def ceiling_record(runs: dict, *, task) -> dict:
    """``ceiling``'s record (what scripts/release_ceiling.py writes) of ``ceiling_runs``'s
    runs: per row and engine the aggregates of the samples' runs and their per-sample
    fields; the task's tolerances."""
    rows = [{**{k: row[k] for k in ("release_m", "coulomb_speed_m_s", "coulomb")},
             **{e: _engine_record(row[e], task, launch=runs["launch"])
                for e in runs["engines"]}} for row in runs["rows"]]
    return {"engines": runs["engines"], "samples": runs["samples"], "launch": runs["launch"],
            "tolerances": {"position_m": task.success_tolerance_m,
                           "orientation_rad": task.orientation_tolerance_rad},
            "rows": rows}


def _engine_record(e: dict, task, *, launch: str) -> dict:
    runs = e["runs"]
    agg = aggregate(runs, control_period_s=task.control_period_s)
    ori = [r["final_orientation_error_rad"] for r in runs]
    return {
        "launch_speed_m_s": (float(np.median([r["launch_speed_m_s"] for r in runs]))
                             if launch == "sample" else e["launch_speed_m_s"]),
        "nominal_slide_error_at_coulomb_speed_m": e["nominal_slide_error_at_coulomb_speed_m"],
        "per_sample": [{k: r[k] for k in ("final_error_m", "final_orientation_error_rad",
                                          "success", "max_hop_m", "launch_speed_m_s")}
                       for r in runs],
        "success_rate": agg["success_rate"], "median_error_m": agg["median_error_m"],
        "worst_error_m": agg["worst_error_m"],
        "median_orientation_error_rad": float(np.median(ori)),
        "within_position": float(np.mean([r["final_error_m"] <= task.success_tolerance_m
                                          for r in runs])),
        "max_hop_m": float(np.max([r["max_hop_m"] for r in runs])),
        "arm_touched": int(sum(r["arm_touched"] for r in runs))}


def table(res: dict) -> str:
    """A Markdown table: per release distance, Coulomb's rule and each engine's result."""
    lines = ["| D [m] | Coulomb: friction only / with shift and yaw | engine | launch [m/s] "
             "| success | within 0.02 m | median error | worst error | median orientation "
             "| highest hop |", "|---|---|---|---|---|---|---|---|---|---|"]
    for row in res["rows"]:
        c = row["coulomb"]
        for engine in res["engines"]:
            e = row[engine]
            lines.append(
                f"| {row['release_m']:g} | {c['friction_only'] * 100:.0f} % / "
                f"{c['with_pose'] * 100:.0f} % | {engine} | {e['launch_speed_m_s']:.3f} "
                f"| {e['success_rate'] * 100:.0f} % | {e['within_position'] * 100:.0f} % "
                f"| {e['median_error_m'] * 100:.1f} cm | {e['worst_error_m'] * 100:.1f} cm "
                f"| {e['median_orientation_error_rad']:.3f} rad "
                f"| {e['max_hop_m'] * 1e3:.0f} mm |")
    return "\n".join(lines)


__all__ = ["GRAVITY_M_S2", "LAUNCHES", "RELEASES_M", "push_direction", "check_release",
           "coulomb_speed", "launch_state", "slide", "slide_distance", "max_hop_m",
           "calibrate_speed", "sample_speed", "check_sample_releases", "friction_ratio",
           "coulomb_success", "ceiling", "ceiling_runs", "ceiling_record", "table"]
