"""compare-engines: a solved result replayed in a Drake Simulator and in MuJoCo."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from drake_cito.engines.base import object_pose_series
from drake_cito.engines.drake import DrakeEngine
from drake_cito.replay import drake_replay, mujoco_replay
from drake_cito.result import decision_parameter, load_result, plan_contact_model, write_text
from drake_cito.rollout import rollout


def compare(result_dir: Path, output: Path | None = None) -> dict:
    """Replays a result in both engines; writes comparison.json and comparison.png."""
    info, arrays, task, settings = load_result(result_dir)
    out = Path(output or result_dir)
    out.mkdir(parents=True, exist_ok=True)
    u, p = arrays["u"], decision_parameter(task, arrays, info)
    contact = plan_contact_model(task, info)
    x0 = arrays["x"][0]
    goal = task.goal_position_W()
    engine = DrakeEngine(task, settings)
    # The optimizer's own Drake rollout of these controls (the result's own if solved on Drake).
    if info["engine"] == "drake":
        x_opt = arrays["x"]
    else:
        x_opt = rollout(engine, contact, u, p,
                        steps_per_control=settings.steps_per_control(task.control_period_s),
                        x0=x0).x
    dr = drake_replay(task, settings, u, p, x0, contact=contact)
    mj = mujoco_replay(task, settings, u, p, x0, contact=contact)
    runs = {"drake": dr, "mujoco": mj}
    engines = {}
    for name, run in runs.items():
        pose = object_pose_series(run["x"])
        engines[name] = {
            "final_object_position_W": [float(v) for v in pose["p_WO"][-1]],
            "final_object_rpy": [float(v) for v in pose["rpy_WO"][-1]],
            "position_error_m": float(np.linalg.norm(pose["p_WO"][-1] - goal)),
            "orientation_error_rad": float(np.linalg.norm(pose["rpy_WO"][-1])),
            "first_contact_time_s": run["contact_time_s"],
        }
    ee = {name: np.array([engine.observe(xi).p_WE for xi in run["x"]])
          for name, run in runs.items()}
    comparison = {
        "result": str(result_dir), "contact_model": task.contact_model, "beta": task.beta,
        "solved_on": info["engine"], "engines": engines,
        "replay_gap_m": float(np.linalg.norm(dr["x"][-1, 11:14] - x_opt[-1, 11:14])),
        "engine_gap_m": float(np.linalg.norm(dr["x"][-1, 11:14] - mj["x"][-1, 11:14])),
        "max_end_effector_gap_m": float(np.linalg.norm(ee["drake"] - ee["mujoco"], axis=1).max()),
    }
    write_text(out / "comparison.json", json.dumps(comparison, indent=2) + "\n")
    np.savez_compressed(out / "comparison.npz", t=dr["t"], x_drake=dr["x"], x_mujoco=mj["x"],
                        contact_force_W=dr["contact_force_W"],
                        contact_point_W=dr["contact_point_W"])
    from drake_cito.plots import plot_engines

    plot_engines(dr["t"], {n: object_pose_series(r["x"]) for n, r in runs.items()}, goal,
                 out / "comparison")
    return comparison
