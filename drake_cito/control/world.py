"""Perturbed worlds that execute any Controller: a Drake Simulator and MuJoCo.

A world is built once per perturbation sample (``perturbation.Sample``) and reused for
every controller executed in it. Building it applies the sample to the scene: each
body's friction (through the settings the scene is built from), the cube's mass and
rotational inertia (Drake: the body's spatial inertia in the context; MuJoCo: the
compiled model's body_mass and body_inertia, and the constants derived from them
recomputed with mj_setConst), then settles the cube on the table for
Engine.settle_time_s with the arm held at q0, puts the arm back at q0 at rest and moves
the settled cube by the sample's shift and yaw (``perturbation.shifted_start``). The
goal stays the task's. Executing runs the horizon with the controller asked for u at
every simulation step (``Settings.time_step_s``) and u held through the world's finer
physics steps (``Settings.world_physics_step_s``, at most ``world_time_step_s``), each applying
tau = torque_factor * (u + C_hat) of its own state and no virtual force, clipped at the
joints' torque limits (``task.TORQUE_LIMITS_NM``: Drake's actuators' effort limits,
MuJoCo's joint force ranges); the controller sees the state with the cube's pose noisy
(``perturbation.ObservationNoise``). The settling runs at the physics step too.

``execute`` returns t (K+1,) s, x (K+1, 27) canonical states, touching (K,) bool (a robot
geometry on the cube at the start of simulation step k), first_contact_time_s,
clipped_steps (the simulation steps in which a joint's torque was clipped at one of its
physics steps or more) and the controller's stats; ``summarize``
turns that into the numbers the robustness test reports.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np

from drake_cito.engines.base import ARM_STATE, NQ_ROBOT, Engine, object_pose_series
from drake_cito.perturbation import ObservationNoise, Sample, perturbed_settings, shifted_start
from drake_cito.settings import ENGINES

WORLDS = ENGINES


def _settled(xc: np.ndarray, q0: np.ndarray) -> np.ndarray:
    """A settled canonical state with the arm back at q0, at rest, and the cube at rest."""
    x = np.array(xc, dtype=float)
    x[ARM_STATE] = np.concatenate([q0, np.zeros(NQ_ROBOT)])
    x[21:27] = 0.0
    return x


class _World:
    name = ""

    def __init__(self, task, settings, sample: Sample):
        self.task, self.settings, self.sample = task, settings, sample
        self.h = settings.time_step_s
        self.K = int(round(task.horizon_s / self.h))
        self.substeps = settings.world_substeps()
        # Physics steps per control step (an engine rollout's steps_per_control on the
        # world's engine).
        self.physics_steps_per_control = (settings.steps_per_control(task.control_period_s)
                                          * self.substeps)
        # The scene's settings: the sample's frictions, the physics step.
        self.physics = dataclasses.replace(perturbed_settings(settings, sample),
                                           time_step_s=settings.world_physics_step_s())

    def execute(self, controller, plan_u: np.ndarray, *, x0: np.ndarray | None = None) -> dict:
        """Runs `controller` (reset here with plan_u (N, 7) N m) over the horizon from the
        world's start (x0 None: the settled, shifted cube) or from the canonical state x0
        (27,) given (a cube placed elsewhere, or moving)."""
        controller.reset(task=self.task, settings=self.settings, plan_u=plan_u)
        x0 = self.x0 if x0 is None else np.array(x0, dtype=float)
        if x0.shape != (27,):
            raise ValueError(f"x0 must be a canonical state (27,), got shape {x0.shape}")
        out = self._run(controller, ObservationNoise(self.sample), x0, self.K)
        out["stats"] = controller.stats()
        return out

    def final_state(self, plan_u: np.ndarray) -> np.ndarray:
        """The canonical state (27,) at the horizon when plan_u (N, 7) N m is executed
        open loop from the world's start: the last state of ``execute(OpenLoop(),
        plan_u)``, bit for bit, without its per-step records; NaN if it diverged."""
        from drake_cito.control.open_loop import OpenLoop

        controller = OpenLoop()  # it checks plan_u's shape
        controller.reset(task=self.task, settings=self.settings, plan_u=plan_u)
        return self._final(controller, np.asarray(plan_u, dtype=float))


class MujocoWorld(_World):
    """The perturbed scene in MuJoCo, stepped with mj_step1 / mj_step2."""

    name = "mujoco"

    def __init__(self, task, settings, sample: Sample):
        import mujoco

        from drake_cito.engines.mujoco import MujocoEngine
        from drake_cito.engines.mujoco_scene import torque_limits

        super().__init__(task, settings, sample)
        self._mj = mujoco
        engine = MujocoEngine(task, self.physics)
        m = engine.model
        m.body_mass[engine.cube_body] *= sample.cube_mass_factor
        m.body_inertia[engine.cube_body] *= sample.cube_mass_factor
        # The constants the compiler derived from the masses (body_invweight0, which
        # scales every contact's regularisation): stale, a heavier cube slid shorter.
        mujoco.mj_setConst(m, engine.data)
        self.engine = engine
        xc = _settled(engine.to_canonical(engine.initial_state()), task.q0())
        self.x0 = shifted_start(xc, sample)
        self._limits = torque_limits(m)

    def _run(self, controller, noise, x0, K) -> dict:
        from drake_cito.engines.mujoco_scene import clipped

        mj, e = self._mj, self.engine
        m, d = e.model, e.data
        mj.mj_resetData(m, d)
        x = e.from_canonical(x0)
        d.qpos[:], d.qvel[:] = x[:e.model.nq], x[e.model.nq:]
        factor = np.asarray(self.sample.torque_factor, dtype=float)
        xs = np.full((K + 1, 27), np.nan)
        xs[0] = x0
        touching = np.zeros(K, dtype=bool)
        clipped_steps = 0
        d.ctrl[7] = 0.0
        for k in range(K):
            e._clear_warnings(d)
            mj.mj_step1(m, d)
            touching[k] = e.touching(d)  # the contacts of the state the step starts from
            u = np.asarray(controller.control(t=k * self.h, x_observed=noise(xs[k])),
                           dtype=float)
            clip = False
            for j in range(self.substeps):
                if j:
                    mj.mj_step1(m, d)
                d.ctrl[:7] = factor * (u + d.qfrc_bias[:7])
                mj.mj_step2(m, d)
                clip |= clipped(d, self._limits)
            x_next = e._next_state(d)
            if not np.all(np.isfinite(x_next)):
                break
            clipped_steps += clip
            xs[k + 1] = e.to_canonical(x_next)
        return _trajectory(xs, touching, self.h, clipped_steps)

    def _final(self, controller, plan_u: np.ndarray) -> np.ndarray:
        """The engine's final_state of plan_u with the sample's torque factor: _run's
        physics (MuJoCo's motor gains set to the factor form the product _run does,
        ``Rollouts._torque_factor``), without the controller, the noise or the records."""
        e = self.engine
        x = e.final_state(plan_u, steps_per_control=self.physics_steps_per_control,
                          x0=e.from_canonical(self.x0), data=e.data,
                          torque_factor=self.sample.torque_factor)
        return e.to_canonical(x) if np.all(np.isfinite(x)) else np.full(27, np.nan)


class DrakeWorld(_World):
    """The perturbed scene in a Drake Simulator, the controller a LeafSystem whose
    controller, noise and torque are the Context's (``drake_system.py``)."""

    name = "drake"

    def __init__(self, task, settings, sample: Sample):
        from pydrake.multibody.tree import SpatialInertia
        from pydrake.systems.analysis import Simulator
        from pydrake.systems.framework import DiagramBuilder

        from drake_cito.control.drake_system import ControllerSystem
        from drake_cito.engines.drake import RobotOnCube
        from drake_cito.engines.drake_scene import add_scene, effort_limits

        super().__init__(task, settings, sample)
        builder = DiagramBuilder()
        scene = add_scene(builder, task, self.physics)
        plant = scene.plant
        self.system = builder.AddSystem(ControllerSystem(
            plant, time_step_s=self.h, physics_step_s=self.physics.time_step_s))
        builder.Connect(plant.get_state_output_port(), self.system.get_input_port(0))
        builder.Connect(self.system.GetOutputPort("tau"), plant.get_actuation_input_port())
        self.diagram = builder.Build()
        self.plant, self.scene = plant, scene
        self._limits = effort_limits(plant, scene.robot)
        self.sim = Simulator(self.diagram)
        cube = plant.GetBodyByName("cube", scene.cube)
        M = cube.default_spatial_inertia()
        self._inertia = (cube, SpatialInertia(M.get_mass() * sample.cube_mass_factor,
                                              M.get_com(), M.get_unit_inertia()))
        self._touch = RobotOnCube(scene)
        x = plant.GetPositionsAndVelocities(plant.CreateDefaultContext())
        x[:7] = task.q0()
        from drake_cito.control.open_loop import OpenLoop

        hold = OpenLoop()  # u = 0: the arm held by C_hat while the cube settles
        hold.reset(task=task, settings=settings,
                   plan_u=np.zeros((task.num_control_steps, 7)))
        n = int(round(Engine.settle_time_s / self.h))
        xs = self._simulate(hold, lambda xc: np.array(xc), x, n)["x"]
        self.x0 = shifted_start(_settled(xs[-1], task.q0()), sample)

    def _reset(self, x0: np.ndarray):
        ctx = self.sim.get_mutable_context()
        self.diagram.SetDefaultContext(ctx)
        pc = self.plant.GetMyMutableContextFromRoot(ctx)
        cube, M = self._inertia
        cube.SetSpatialInertiaInBodyFrame(pc, M)
        self.plant.SetPositionsAndVelocities(pc, x0)
        ctx.SetTime(0.0)
        return pc

    def _start(self, controller, noise, x0: np.ndarray):
        """The simulator's Context set up to execute `controller` (reset already) with
        `noise` from x0 (27,) at t = 0 (``_reset``, ``ControllerSystem.start``) and the
        simulator initialized; returns (the plant's Context, the controller system's)."""
        pc = self._reset(x0)
        sc = self.system.GetMyMutableContextFromRoot(self.sim.get_mutable_context())
        self.system.start(sc, controller=controller, noise=noise,
                          torque_factor=self.sample.torque_factor)
        self.sim.Initialize()
        return pc, sc

    def _simulate(self, controller, noise, x0, K, *, records: bool = True) -> dict:
        """records False: the contacts are not looked up (the states are the same).
        The Context runs copies of controller and noise; `controller` takes the end state
        of the Context's at the end (as after an execution in MuJoCo: its stats)."""
        from drake_cito.engines.drake_scene import torque_clipped

        pc, sc = self._start(controller, noise, x0)
        xs = np.full((K + 1, 27), np.nan)
        xs[0] = x0
        touching = np.zeros(K, dtype=bool)
        clipped_steps = 0
        port = self.plant.get_contact_results_output_port()
        tau = self.system.GetOutputPort("tau")
        n, hp = self.substeps, self.physics.time_step_s
        for k in range(1, K + 1):
            if records:
                touching[k - 1] = self._touch.touching(port.Eval(pc))
            clip = False
            for j in range((k - 1) * n + 1, k * n + 1):
                self.sim.AdvanceTo(j * hp)
                # The torque physics step j - 1 applied (held until the update at j hp),
                # before the plant clamps it.
                clip |= torque_clipped(tau.Eval(sc), self._limits)
            clipped_steps += clip
            xs[k] = self.plant.GetPositionsAndVelocities(pc)
            if not np.all(np.isfinite(xs[k])):
                xs[k:] = np.nan
                break
        vars(controller).update(vars(copy.deepcopy(self.system.controller(sc))))
        return _trajectory(xs, touching, self.h, clipped_steps)

    def _run(self, controller, noise, x0, K) -> dict:
        return self._simulate(controller, noise, x0, K)

    def _final(self, controller, plan_u: np.ndarray) -> np.ndarray:
        """_simulate's last state (27,) without looking up contacts; NaN if it diverged."""
        x = self._simulate(controller, lambda xc: xc, self.x0, self.K, records=False)["x"][-1]
        return x if np.all(np.isfinite(x)) else np.full(27, np.nan)


def _trajectory(xs: np.ndarray, touching: np.ndarray, h: float, clipped_steps: int) -> dict:
    hits = np.flatnonzero(touching)
    return {"t": np.arange(len(xs)) * h, "x": xs, "touching": touching,
            "first_contact_time_s": round(float(hits[0] * h), 6) if hits.size else None,
            "clipped_steps": int(clipped_steps)}


def make_world(name: str, *, task, settings, sample: Sample):
    """The world `name` ("drake" or "mujoco") with the sample's perturbation applied."""
    if name == "drake":
        return DrakeWorld(task, settings, sample)
    if name == "mujoco":
        return MujocoWorld(task, settings, sample)
    raise ValueError(f"engine must be one of {', '.join(WORLDS)}, got {name!r}")


def make_scene_world(name: str, *, task, settings, sample: Sample):
    """``make_world`` at the plan's own step (world_time_step_s = time_step_s): a perturbed
    scene of the planning model, which the physical method's robust stage optimizes a plan
    over (``stages/scenes.py``), and not the finer world a plan is tested in."""
    return make_world(name, task=task, sample=sample, settings=dataclasses.replace(
        settings, world_time_step_s=settings.time_step_s))


def contact_share(*, p_WO: np.ndarray, touching: np.ndarray) -> float:
    """The fraction of the cube's travel during which the arm touches it.

    p_WO: (K + 1, 3) m, the cube's centre at the start and after each of K steps;
    touching: (K,) bool, whether a robot geometry touches the cube in the state step k
    starts from (the world executors' and the replays' convention). The travel is the
    path length sum_k |p_k+1 - p_k|; 0 if it never moved.
    """
    p = np.asarray(p_WO, dtype=float)
    touching = np.asarray(touching, dtype=bool)
    if p.ndim != 2 or p.shape[1] != 3 or touching.shape != (p.shape[0] - 1,):
        raise ValueError(f"p_WO must be (K + 1, 3) and touching (K,), got {p.shape} and "
                         f"{touching.shape}")
    steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
    total = steps.sum()
    return float(steps[touching].sum() / total) if total > 0 else 0.0


def summarize(run: dict, *, task) -> dict:
    """The robustness numbers of one execution: final_error_m (cube centre to the goal),
    final_orientation_error_rad (``Task.orientation_error_rad``), success (both within the
    task's tolerances), the final position (3,) m, first_contact_time_s, contact_time_s
    (time the arm touched the cube), contact_share, clipped_steps and, for an MPC, its
    planning times and its torque factor estimate."""
    x, h = run["x"], float(run["t"][1] - run["t"][0])
    out = {"first_contact_time_s": run["first_contact_time_s"],
           "contact_time_s": round(float(np.count_nonzero(run["touching"]) * h), 6),
           "clipped_steps": run["clipped_steps"]}
    if not np.all(np.isfinite(x)):
        out.update(finite=False, final_error_m=float("nan"),
                   final_orientation_error_rad=float("nan"), success=False,
                   final_object_position_W=None, contact_share=float("nan"))
    else:
        pose = object_pose_series(x[-1:])
        p, rpy = pose["p_WO"][0], pose["rpy_WO"][0]
        err = float(np.linalg.norm(p - task.goal_position_W()))
        ori = task.orientation_error_rad(rpy)
        out.update(finite=True, final_error_m=err, final_orientation_error_rad=ori,
                   success=bool(err <= task.success_tolerance_m
                                and ori <= task.orientation_tolerance_rad),
                   final_object_position_W=[float(v) for v in p],
                   contact_share=contact_share(p_WO=x[:, 11:14], touching=run["touching"]))
    stats = run.get("stats", {})
    times = stats.get("planning_time_s")
    if times:
        out["planning_time_median_s"] = float(np.median(times))
        out["planning_time_max_s"] = float(np.max(times))
    if stats.get("torque_factor_estimate") is not None:
        # the MPC's torque factor (7,) [-] at the end: the sample's, as the planner's arm
        # sees it (across engines it takes up their difference in the arm's dynamics too)
        out["torque_factor_estimate"] = list(stats["torque_factor_estimate"])
    return out
