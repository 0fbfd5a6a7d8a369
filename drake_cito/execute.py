"""Execution: a plan played as a robot would play it, the virtual force off.

A robot has no lambda_c. What it can execute is tau = u + C_hat(q, qdot) with
the engine's own contacts (no force on the cube, no reaction on the arm). This
module replays a plan's controls that way in a Drake Simulator (the controller
of ``replay.py`` with gamma = 0) and in MuJoCo, and reports what happened to
the cube. It is the honest test of a plan: the optimizer's own rollout, with
its virtual force, is not. Both engines clip the arm's torque at the joints'
limits (``task.TORQUE_LIMITS_NM``), and each execution counts the simulation steps
in which they did (clipped_steps) and the share of the cube's travel during which the
arm touched it (contact_share).
"""

from __future__ import annotations

import numpy as np

from drake_cito.contact import NoForce
from drake_cito.control.world import contact_share
from drake_cito.engines.base import object_pose_series
from drake_cito.replay import drake_replay, mujoco_replay
from drake_cito.settings import ENGINES

#: The cube counts as moved once its centre is this far from where it started [m].
MOVED_M = 1e-3


def touching_flags(engine, x: np.ndarray) -> np.ndarray:
    """(K,) bool: whether a robot geometry touches the cube (``robot_touches_cube`` of the
    engine) in the state x[k] that step k starts from, x (K + 1, 27) canonical states
    (``control.world.contact_share``'s convention)."""
    return np.array([engine.robot_touches_cube(engine.from_canonical(xk)) for xk in x[:-1]],
                    dtype=bool)


def _summary(run: dict, task, h: float, engine) -> dict:
    x = run["x"]
    if run["contact_time_s"] is not None:  # a whole number of steps: k h, rounded to 1 us
        run = {**run, "contact_time_s": round(float(run["contact_time_s"]), 6)}
    if not np.all(np.isfinite(x)):
        return {"finite": False, "execution_error_m": float("nan"),
                "execution_orientation_error_rad": float("nan"),
                "final_object_position_W": None, "final_object_rpy": None,
                "first_contact_time_s": run["contact_time_s"],
                "cube_moved_time_s": None, "contact_impulse_Ns": float("nan"),
                "contact_share": float("nan"), "clipped_steps": int(run["clipped_steps"])}
    pose = object_pose_series(x)
    p, rpy = pose["p_WO"], pose["rpy_WO"]
    moved = np.flatnonzero(np.linalg.norm(p - p[0], axis=1) > MOVED_M)
    force = np.asarray(run["contact_force_W"])
    return {
        "finite": True,
        "execution_error_m": float(np.linalg.norm(p[-1] - task.goal_position_W())),
        # The norm of the cube's final orientation error (Task.orientation_error_rpy) [rad].
        "execution_orientation_error_rad": task.orientation_error_rad(rpy[-1]),
        "final_object_position_W": [float(v) for v in p[-1]],
        "final_object_rpy": [float(v) for v in rpy[-1]],
        "first_contact_time_s": run["contact_time_s"],
        # When the cube first moved (None: it never did) [s].
        "cube_moved_time_s": round(float(run["t"][moved[0]]), 6) if moved.size else None,
        # The impulse real robot-cube contact delivered, h sum_k ||f_k|| [N s].
        "contact_impulse_Ns": float(h * np.linalg.norm(force, axis=1).sum()),
        # The fraction of the cube's path length travelled while the arm touched it [-].
        "contact_share": contact_share(p_WO=p, touching=touching_flags(engine, x)),
        # Simulation steps in which a joint's torque u + C_hat exceeded its limit, clipped.
        "clipped_steps": int(run["clipped_steps"]),
    }


def settled_states(task, settings, engines=ENGINES) -> dict:
    """Each engine's own settled start state x0 (27,) canonical, by engine name: the
    state its stages' rollouts start from (``Engine.initial_state``; the cube settles
    0.08 mm higher in Drake than in MuJoCo)."""
    from drake_cito.engines import make_engine

    return {name: _settled(make_engine(name, task, settings)) for name in engines}


def _settled(engine) -> np.ndarray:
    return np.asarray(engine.to_canonical(engine.initial_state()), dtype=float)


def execute(*, task, settings, u: np.ndarray, x0: dict | None = None,
            engines=ENGINES, virtual_impulse_Ns: float | None = None) -> dict:
    """Plays the controls u (N, 7) [N m] with the virtual force off in each engine of
    `engines`, each from its own settled state (``settled_states``; x0: those states by
    engine name, (27,) canonical each, if already at hand).

    Returns {engine: summary} with execution_error_m (cube centre to goal, m),
    execution_orientation_error_rad (``Task.orientation_error_rad``, rad), the final cube
    pose, first_contact_time_s (first real robot-cube contact, None if never),
    cube_moved_time_s, contact_impulse_Ns (real contact), contact_share (the fraction of
    the cube's travel during which the arm touched it, ``control.world.contact_share``;
    NaN for a diverged execution), clipped_steps (the simulation steps in which a joint's
    torque was clipped at its limit) and, if given,
    virtual_impulse_Ns (the virtual force's impulse in the optimized rollout, for
    comparison).
    """
    bad = [e for e in engines if e not in ENGINES]
    if bad:
        raise ValueError(f"engines must be among {', '.join(ENGINES)}, got {bad}")
    u = np.asarray(u, dtype=float)
    if u.shape != (task.num_control_steps, 7):
        raise ValueError(f"u must have shape ({task.num_control_steps}, 7), got {u.shape}")
    if x0 is not None and not isinstance(x0, dict):
        raise ValueError("x0 must map engine names to their start states")
    from drake_cito.engines import make_engine

    built = {name: make_engine(name, task, settings) for name in engines}
    given = {name: (x0 or {}).get(name, None) for name in engines}
    replays = {"drake": drake_replay, "mujoco": mujoco_replay}
    out = {}
    for name in engines:
        start = _settled(built[name]) if given[name] is None else given[name]
        run = replays[name](task, settings, u, None, np.asarray(start, dtype=float),
                            contact=NoForce())
        out[name] = _summary(run, task, settings.time_step_s, built[name])
        if virtual_impulse_Ns is not None:
            out[name]["virtual_impulse_Ns"] = float(virtual_impulse_Ns)
    return out


def contact_before_motion(summary: dict) -> bool:
    """Whether the arm touched the cube before (or when) the cube started to move."""
    t_c, t_m = summary.get("first_contact_time_s"), summary.get("cube_moved_time_s")
    return t_c is not None and (t_m is None or t_c <= t_m + 1e-9)
