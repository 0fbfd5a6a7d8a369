"""The resolved task and scene, as ``drake-cito task`` prints them."""

from __future__ import annotations

import numpy as np

from drake_cito.engines import make_engine
from drake_cito.settings import Settings
from drake_cito.task import Task


def describe(task: Task, settings: Settings) -> dict:
    """Positions of the candidates, phi0 and the poses of the task, in world [m, rad].

    Raises ValueError when q0 puts the robot in contact with the cube or the table.
    """
    engine = make_engine("drake", task, settings)
    make_engine("mujoco", task, settings)  # its scene must build too
    x = engine.nominal_state()
    contacts = engine.robot_contacts(x)
    if contacts:
        a, b = contacts[0]
        raise ValueError(f"beta={task.beta:g}: q0 starts in collision ({a} touches {b})")
    obs = engine.observe(x)
    p_WC = _object_candidate_W(task)
    return {
        "beta": task.beta,
        "contact_model": task.contact_model,
        "q0": [float(v) for v in task.q0()],
        "ee_candidate_W": [float(v) for v in obs.p_WE],
        "object_candidate_W": [float(v) for v in p_WC],
        "phi0": float(obs.phi),
        "object_pose_W": {"position": [float(v) for v in obs.p_WO],
                          "rpy": [float(v) for v in obs.rpy_WO]},
        "goal_position_W": [float(v) for v in task.goal_position_W()],
        "goal_yaw_rad": float(task.goal_yaw_rad),
        "robot_base_W": [0.0, 0.0, 0.0],
        "time_step_s": {"drake": settings.time_step_s, "mujoco": settings.time_step_s},
        "control_period_s": task.control_period_s,
    }


def _object_candidate_W(task: Task) -> np.ndarray:
    # The cube starts axis-aligned, so p_WC = p_WO + p_OC.
    return np.asarray(task.object_position_W) + np.asarray(task.object_candidate.p_FC)
