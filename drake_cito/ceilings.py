"""The ceilings of a throw, measured on the robustness test's own samples.

A goal beyond the arm's reach (``control/reach.py``: a throw) leaves the cube to slide its
last stretch alone, so `drake-cito robustness` puts two bounds beside the controllers'
success rates (robustness.json's "ceiling", ``robustness.table``'s extra lines):

* the release ceiling (``release.ceiling``, launch "nominal"): in each engine's world of
  each sample, the cube launched ``braking_release_m`` before the goal, at the braking
  limit (its face BRAKING_REACH_M from the arm's base along the push:
  ``control/push_path.py``; no push can carry the cube to rest farther out), at the
  speed that stops the nominal world's cube at the goal, the arm parked; what a perfect
  launch tuned to the nominal world gets;
* in the MuJoCo world, the MPC with the exact model (``oracle.oracle_mpc``): the sampling
  MPC planning on each perturbed world itself, on the plan tested.

Both take the samples the test recorded (its main scale's), its engines and its seed, so
the rates compare sample for sample.
"""

from __future__ import annotations

import numpy as np

from drake_cito.control.push_path import BRAKING_REACH_M, PushPath
from drake_cito.oracle import oracle_mpc
from drake_cito.perturbation import Sample
from drake_cito.release import ceiling, push_direction

#: The release ceiling's launch speed (``release.LAUNCHES``): the nominal world's.
LAUNCH = "nominal"


def braking_release_m(task, settings) -> float:
    """How far before the goal [m] a throw lets go of the cube at the braking limit: the
    push path's (``PushPath``, laid along the push from the cube's start) goal face minus
    BRAKING_REACH_M, at most the goal's distance from the start; 0 where the goal's face
    lies within BRAKING_REACH_M of the arm's base or the goal only turns the cube
    (nothing slides)."""
    distance = float(np.linalg.norm(task.goal_offset_m))
    if distance == 0.0:
        return 0.0
    start = np.asarray(task.object_position_W, dtype=float)
    d = np.array([*push_direction(task), 0.0])
    path = PushPath(s0=float(d @ start), cross0=start - float(d @ start) * d, d=d,
                    p_O0=start, goal=np.asarray(task.goal_position_W(), dtype=float),
                    half_edge_m=float(np.linalg.norm(task.object_candidate.p_FC)),
                    mu=settings.pair_friction("object", "table"))
    return float(min(max(path.s_goal - BRAKING_REACH_M, 0.0), distance))


def throw_ceiling(res: dict, *, task, settings, plan_u: np.ndarray, say=None) -> dict | None:
    """robustness.json's "ceiling" for the test res (``robustness.robustness``'s record)
    of plan_u (N, 7) N m: None for a goal within reach (res's regime); for a throw, on
    res's samples (their recorded perturbations), engines and seed (which seeds the oracle
    as the test seeds its MPC):

    "release": the release ceiling (None where ``braking_release_m`` is 0): release_m [m],
    braking_reach_m [m], launch, coulomb (Coulomb's rule on the samples:
    ``release.coulomb_success``) and per engine ``release.ceiling``'s record
    (success_rate, median_error_m, worst_error_m, launch_speed_m_s, per_sample, ...).
    "oracle_mpc": {"mujoco": ``oracle.oracle_mpc``'s summary}, where res's engines have
    "mujoco"; else {}.
    """
    if res["regime"]["within_reach"]:
        return None
    draws = [Sample(**r["perturbation"]) for r in res["per_sample"]]
    engines = list(res["engines"])
    d = braking_release_m(task, settings)
    release = None
    if d > 0:
        (row,) = ceiling(task=task, settings=settings, samples=draws, engines=engines,
                         releases=(d,), launch=LAUNCH, say=say)["rows"]
        release = {"release_m": d, "braking_reach_m": BRAKING_REACH_M, "launch": LAUNCH,
                   "coulomb": row["coulomb"], **{e: row[e] for e in engines}}
    oracle = ({"mujoco": oracle_mpc(task=task, settings=settings, plan_u=plan_u, draws=draws,
                                    seed=res["seed"], say=say)}
              if "mujoco" in engines else {})
    return {"release": release, "oracle_mpc": oracle}
