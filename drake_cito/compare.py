"""compare-engines: a solved result replayed in a Drake Simulator and in MuJoCo."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from drake_cito.engines.base import object_pose_series
from drake_cito.engines.drake import DrakeEngine
from drake_cito.replay import drake_replay, mujoco_replay
from drake_cito.result import (
    atomic_write,
    decision_parameter,
    load_result,
    plan_contact_model,
    write_text,
)
from drake_cito.rollout import rollout
from drake_cito.settings import ENGINES

#: Names of the canonical state's entries (engines/base.py), for the replay gap.
STATE_NAMES = ([f"q{j}" for j in range(7)] + ["quat_w", "quat_x", "quat_y", "quat_z",
               "p_x", "p_y", "p_z"] + [f"v{j}" for j in range(7)]
               + ["w_x", "w_y", "w_z", "v_x", "v_y", "v_z"])


def replay_gap(t: np.ndarray, x_a: np.ndarray, x_b: np.ndarray) -> dict:
    """The largest gap between two state trajectories (K+1, 27), over every time and entry.

    replay_gap_m: the cube centre's largest gap over time [m]; replay_gap_state: the
    largest entry-wise gap of any state (rad, m, rad/s or m/s as the entry is), with
    the entry's name and its time [s].
    """
    diff = np.abs(np.asarray(x_a) - np.asarray(x_b))
    k, i = np.unravel_index(int(np.argmax(diff)), diff.shape)
    cube = np.linalg.norm(np.asarray(x_a)[:, 11:14] - np.asarray(x_b)[:, 11:14], axis=1)
    return {"replay_gap_m": float(cube.max()), "replay_gap_time_s": float(t[int(cube.argmax())]),
            "replay_gap_state": float(diff[k, i]), "replay_gap_state_entry": STATE_NAMES[i],
            "replay_gap_state_time_s": float(t[k])}


def replay_starts(task, settings, arrays, info) -> dict:
    """Each engine's start state for a replay of a result, (27,) canonical by engine name.

    A plan with the virtual force (the paper's) is replayed as solved: both engines from
    the solving engine's settled state, the result's x[0]. A plan without it (a physical
    plan) is executed as ``execute`` and solve's execution block do: each engine from its
    own settled state (``execute.settled_states``).
    """
    if info.get("virtual_force", True):
        x0 = np.asarray(arrays["x"][0], dtype=float)
        return {"drake": x0, "mujoco": x0}
    from drake_cito.execute import settled_states

    return settled_states(task, settings, ENGINES)


def compare(result_dir: Path, output: Path | None = None) -> dict:
    """Replays a result in both engines; writes comparison.json and comparison.png."""
    info, arrays, task, settings = load_result(result_dir)
    out = Path(output or result_dir)
    out.mkdir(parents=True, exist_ok=True)
    u, p = arrays["u"], decision_parameter(task, arrays, info)
    contact = plan_contact_model(task, info)
    x0 = replay_starts(task, settings, arrays, info)
    goal = task.goal_position_W()
    engine = DrakeEngine(task, settings)
    # The optimizer's own Drake rollout of these controls (the result's own if solved on Drake).
    if info["engine"] == "drake":
        x_opt = arrays["x"]
    else:
        x_opt = rollout(engine, contact, u, p,
                        steps_per_control=settings.steps_per_control(task.control_period_s),
                        x0=x0["drake"]).x
    dr = drake_replay(task, settings, u, p, x0["drake"], contact=contact)
    mj = mujoco_replay(task, settings, u, p, x0["mujoco"], contact=contact)
    runs = {"drake": dr, "mujoco": mj}
    engines = {}
    for name, run in runs.items():
        pose = object_pose_series(run["x"])
        engines[name] = {
            "final_object_position_W": [float(v) for v in pose["p_WO"][-1]],
            "final_object_rpy": [float(v) for v in pose["rpy_WO"][-1]],
            "position_error_m": float(np.linalg.norm(pose["p_WO"][-1] - goal)),
            "orientation_error_rad": task.orientation_error_rad(pose["rpy_WO"][-1]),
            "first_contact_time_s": run["contact_time_s"],
        }
    ee = {name: np.array([engine.observe(xi).p_WE for xi in run["x"]])
          for name, run in runs.items()}
    comparison = {
        "result": str(result_dir), "contact_model": task.contact_model, "beta": task.beta,
        "solved_on": info["engine"], "method": info.get("method", "paper"),
        "engines": engines, "execution": info.get("execution"),
        **replay_gap(dr["t"], dr["x"], x_opt),
        "engine_gap_m": float(np.linalg.norm(dr["x"][-1, 11:14] - mj["x"][-1, 11:14])),
        "max_end_effector_gap_m": float(np.linalg.norm(ee["drake"] - ee["mujoco"], axis=1).max()),
    }
    write_text(out / "comparison.json", json.dumps(comparison, indent=2) + "\n")
    atomic_write(out / "comparison.npz", lambda f: np.savez_compressed(
        f, t=dr["t"], x_drake=dr["x"], x_mujoco=mj["x"], contact_force_W=dr["contact_force_W"],
        contact_point_W=dr["contact_point_W"], contact_force_mujoco_W=mj["contact_force_W"]))
    from drake_cito.plots import plot_engines

    plot_engines(dr["t"], {n: object_pose_series(r["x"]) for n, r in runs.items()}, goal,
                 out / "comparison")
    return comparison
