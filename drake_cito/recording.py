"""Offline meshcat recordings: a self-contained HTML page of a solved push.

The page shows the arm, the cube and the table (a visual box), the goal as a
translucent ghost, both contact candidates, the virtual force as an arrow
whose length is gamma x ARROW_M_PER_N, and the actual robot-cube contact
force (from the Drake replay) as a second arrow. With engine "both", the
MuJoCo motion plays beside Drake's, offset along +y by SIDE_BY_SIDE_M.
"""

from __future__ import annotations

import gc
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.geometry import (
    Box,
    Cylinder,
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Rgba,
    Role,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import DiagramBuilder

from drake_cito.compare import replay_starts
from drake_cito.engines.drake import DrakeEngine
from drake_cito.engines.drake_scene import add_scene
from drake_cito.replay import drake_replay, mujoco_replay
from drake_cito.result import decision_parameter, load_result, plan_contact_model, write_text
from drake_cito.settings import ENGINES

ARROW_M_PER_N = 0.1     # arrow length per newton [m/N]
SIDE_BY_SIDE_M = 1.0    # offset of the MuJoCo copy along +y [m]
FPS = 50                # frames per second of the recording


def _viz_diagram(task, settings, meshcat, prefix, offset):
    builder = DiagramBuilder()
    scene = add_scene(builder, task, settings, offset_W=offset)
    MeshcatVisualizer.AddToBuilder(
        builder, scene.scene_graph, meshcat,
        MeshcatVisualizerParams(role=Role.kIllustration, prefix=prefix))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    return diagram, context, scene.plant, scene.plant.GetMyMutableContextFromRoot(context)


def _arrow(meshcat, path, rgba):
    """An arrow at `path`: its pose is set on `path`, its length as the z scale of
    `path`/length, and the unit shaft spans z in [0, 1] below that."""
    meshcat.SetObject(f"{path}/length/shaft", Cylinder(0.008, 1.0), rgba)
    meshcat.SetTransform(f"{path}/length/shaft", RigidTransform([0, 0, 0.5]))
    meshcat.SetObject(f"{path}/length/tip", Sphere(0.012), rgba)
    meshcat.SetTransform(f"{path}/length/tip", RigidTransform([0, 0, 1.0]))


def _arrow_pose(p_start, vec):
    """Pose of an arrow frame at p_start whose +z is along vec; the shaft is scaled in z."""
    n = np.linalg.norm(vec)
    z = vec / n if n > 1e-12 else np.array([0.0, 0.0, 1.0])
    R = RotationMatrix.MakeFromOneVector(z, 2)
    return RigidTransform(R, p_start), max(n, 1e-6)


def record(result_dir: Path, output: Path, engine: str = "drake",
           controller: str = "open-loop") -> Path:
    """Writes an offline HTML recording of a result; returns its path.

    controller "mpc": the plan executed by the default closed loop (``control.make_controller``:
    the contact-implicit MPC within reach, the sampling MPC for a throw; MuJoCo planner)
    in the nominal world of each engine, virtual force off, instead of the replay as
    solved; the contact-force arrow is then left out.
    """
    if engine not in (*ENGINES, "both"):
        raise ValueError(f"engine must be drake, mujoco or both, got {engine!r}")
    if controller not in ("open-loop", "mpc"):
        raise ValueError(f"controller must be open-loop or mpc, got {controller!r}")
    info, arrays, task, settings = load_result(result_dir)
    m = _motions(task, settings, arrays, info, engine=engine, controller=controller)
    meshcat = Meshcat()
    offsets = {"drake": 0.0, "mujoco": SIDE_BY_SIDE_M if engine == "both" else 0.0}
    shift = {name: np.array([0.0, offsets[name], 0.0]) for name in m.runs}
    diagrams = _scenes(meshcat, task, settings, m.runs, shift)
    y_mid = 0.5 * SIDE_BY_SIDE_M if engine == "both" else 0.0
    if engine == "both":
        meshcat.SetCameraPose(np.array([0.9, y_mid - 2.2, 1.6]), np.array([0.9, y_mid, 0.1]))
    else:
        meshcat.SetCameraPose(np.array([0.75, -1.25, 0.75]), np.array([0.95, 0.0, 0.1]))
    meshcat.StartRecording(frames_per_second=FPS, set_visualizations_while_recording=True)
    _animate(meshcat, task, settings, m, diagrams, shift)
    meshcat.StopRecording()
    meshcat.PublishRecording()
    html = meshcat.StaticHtml()
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    write_text(output, html)
    # Release the Meshcat and its visualizers here, in the thread that made them: Drake
    # aborts when a Meshcat is destroyed from another thread (a garbage collection that
    # happens to run in, say, a Dask event-loop thread).
    del diagrams, meshcat
    gc.collect()
    return output


@dataclass
class _Motions:
    """What a recording shows: the canonical states (K+1, 27) of each engine shown by
    name (runs), the Drake replay (t, contact_force_W, contact_point_W), the contact
    model drawing the virtual force, the virtual force gamma_sim (K,) N of the solve and
    the plan's contact parameter p (N,) or None."""

    runs: dict
    replay: dict
    contact: object
    gamma_sim: np.ndarray
    p: np.ndarray | None


def _motions(task, settings, arrays, info, *, engine: str, controller: str) -> _Motions:
    """The motions of a result's plan: replayed as solved (a paper plan) or from each
    engine's own settled state (a physical one), or executed by the MPC (module notes)."""
    u, p = arrays["u"], decision_parameter(task, arrays, info)
    x0 = replay_starts(task, settings, arrays, info)
    contact = plan_contact_model(task, info)
    dr = drake_replay(task, settings, u, p, x0["drake"], contact=contact)
    runs = {}
    if engine in ("drake", "both"):
        runs["drake"] = dr["x"]
    if engine in ("mujoco", "both"):
        runs["mujoco"] = mujoco_replay(task, settings, u, p, x0["mujoco"],
                                       contact=contact)["x"]
    gamma_sim = arrays["gamma_sim"]
    if controller == "mpc":
        from drake_cito.contact import NoForce
        from drake_cito.control import make_controller
        from drake_cito.control.world import make_world
        from drake_cito.perturbation import NOMINAL

        mpc = make_controller("mpc", task=task, settings=settings)
        for name in runs:
            world = make_world(name, task=task, settings=settings, sample=NOMINAL)
            runs[name] = world.execute(mpc, u)["x"]
        contact, gamma_sim = NoForce(), 0.0 * gamma_sim
        dr = {**dr, "contact_force_W": np.zeros_like(dr["contact_force_W"])}
    return _Motions(runs=runs, replay=dr, contact=contact, gamma_sim=gamma_sim, p=p)


def _scenes(meshcat, task, settings, runs: dict, shift: dict) -> dict:
    """Each run's scene at its first state and its overlays (the goal, both candidates,
    the arrows); returns the diagrams by run name (``_viz_diagram``'s tuples)."""
    diagrams = {name: _viz_diagram(task, settings, meshcat, name, shift[name]) for name in runs}
    for name, xs in runs.items():
        # Load each scene's geometry first: the visualizer clears its own path when it does.
        diagram, context, plant, plant_context = diagrams[name]
        plant.SetPositionsAndVelocities(plant_context, _shifted(xs[0], shift[name]))
        diagram.ForcedPublish(context)
    goal = task.goal_position_W()
    for name in runs:
        meshcat.SetTransform(f"/{name}/overlay", RigidTransform(shift[name]))
        meshcat.SetObject(f"/{name}/overlay/goal", Box(0.1, 0.1, 0.1), Rgba(0.1, 0.8, 0.2, 0.3))
        meshcat.SetTransform(f"/{name}/overlay/goal", RigidTransform(goal))
        meshcat.SetObject(f"/{name}/overlay/ee_candidate", Sphere(0.008), Rgba(1, 1, 0, 1))
        meshcat.SetObject(f"/{name}/overlay/object_candidate", Sphere(0.008), Rgba(0, 1, 1, 1))
        _arrow(meshcat, f"/{name}/overlay/virtual_force", Rgba(1.0, 0.1, 0.6, 0.9))
        if name == "drake":
            _arrow(meshcat, f"/{name}/overlay/contact_force", Rgba(0.1, 0.3, 1.0, 0.9))
    return diagrams


def _animate(meshcat, task, settings, m: _Motions, diagrams: dict, shift: dict) -> None:
    """One recorded frame per simulation step: each run's scene, its candidates and
    virtual-force arrow, and Drake's contact-force arrow."""
    kin = DrakeEngine(task, settings)
    t = m.replay["t"]
    spc = settings.steps_per_control(task.control_period_s)
    gamma = np.append(m.gamma_sim, m.gamma_sim[-1])
    n_O = np.asarray(task.object_normal_O, dtype=float)
    for k, tk in enumerate(t):
        for name, xs in m.runs.items():
            diagram, context, plant, plant_context = diagrams[name]
            context.SetTime(tk)
            plant.SetPositionsAndVelocities(plant_context, _shifted(xs[k], shift[name]))
            diagram.ForcedPublish(context)
            obs = kin.observe(xs[k])
            R_WO = RotationMatrix(_quat(xs[k][7:11]))
            p_WC = xs[k][11:14] + R_WO.multiply(np.asarray(task.object_candidate.p_FC))
            meshcat.SetTransform(f"/{name}/overlay/ee_candidate", RigidTransform(obs.p_WE), tk)
            meshcat.SetTransform(f"/{name}/overlay/object_candidate", RigidTransform(p_WC), tk)
            g = (gamma[k] if name == "drake"
                 else _gamma_at(m.contact, task, m.p, obs.phi, k, spc))
            X, length = _arrow_pose(p_WC - R_WO.multiply(n_O) * g * ARROW_M_PER_N,
                                    R_WO.multiply(n_O) * g * ARROW_M_PER_N)
            meshcat.SetTransform(f"/{name}/overlay/virtual_force", X, tk)
            meshcat.SetProperty(f"/{name}/overlay/virtual_force/length", "scale",
                                [1, 1, length], tk)
            if name == "drake":
                _contact_arrow(meshcat, m.replay, min(k, len(t) - 2), obs.p_WE, tk)


def _contact_arrow(meshcat, replay: dict, row: int, p_WE: np.ndarray, tk: float) -> None:
    """Drake's robot-on-cube contact force of replay row `row` at time tk, drawn at its
    mean contact point (at the end effector's candidate p_WE without contact)."""
    f = replay["contact_force_W"][row]
    at = replay["contact_point_W"][row]
    at = p_WE if np.any(np.isnan(at)) else at
    X, length = _arrow_pose(at, f * ARROW_M_PER_N)
    meshcat.SetTransform("/drake/overlay/contact_force", X, tk)
    meshcat.SetProperty("/drake/overlay/contact_force/length", "scale",
                        [1, 1, length if np.linalg.norm(f) > 1e-6 else 1e-6], tk)


def _shifted(x, offset):
    """A canonical state with the cube moved by offset (the scene is shifted with it)."""
    x = np.array(x, dtype=float)
    x[11:14] += offset
    return x


def _quat(q):
    from pydrake.common.eigen_geometry import Quaternion

    q = np.asarray(q, dtype=float)
    return Quaternion(q / np.linalg.norm(q))


def _gamma_at(contact, task, p, phi, k, spc):
    """gamma at simulation step k of a replay, from its distance phi [m]."""
    l = min(k // spc, task.num_control_steps - 1)
    return contact.gamma(phi, p[l] if p is not None else 0.0)[0]
