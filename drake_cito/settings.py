"""Simulation and solver settings, shared by both engines and the optimizer.

Everything that is not the task itself lives here: the time step, the
friction coefficients and contact parameters of the scene, the engines'
options and the solver's. Treat instances as immutable
(``dataclasses.replace``); load overrides from YAML with ``load_settings``.
"""


import math
from dataclasses import dataclass, field
from pathlib import Path

from drake_cito.yaml_io import load_dataclass

ENGINES = ("drake", "mujoco")
SOLVERS = ("snopt", "ipopt", "ddp")


@dataclass
class DdpSettings:
    """Options of the DDP solver (``solvers/ddp.py``; SCM and VSCM only)."""

    # Stop once an iteration lowers the cost by less than this fraction of it
    # (dimensionless).
    cost_tolerance: float = 1e-3


@dataclass
class SolverSettings:
    """Options of the nonlinear program solver."""

    # "snopt" (the paper's), "ipopt" or "ddp" (box-constrained DDP; not for CCCM).
    solver: str = "snopt"
    # Major (SQP) iteration limit for SNOPT; iteration limit for Ipopt; backward passes
    # for DDP.
    max_iterations: int = 150
    # SNOPT major optimality tolerance / Ipopt tol (dimensionless) / DDP's bound on the
    # projected gradient (cost per unit of control scaled by its bound, ddp.solve).
    optimality_tolerance: float = 1e-4
    # SNOPT major feasibility tolerance / Ipopt constr_viol_tol.
    feasibility_tolerance: float = 1e-5
    # SNOPT keeps a full quasi-Newton Hessian (n is only 140-180 here) instead of its
    # limited-memory default for n > 75; it converges in fewer evaluations on this task.
    snopt_hessian_full_memory: bool = True
    # SNOPT's "Linesearch tolerance" (dimensionless, in (0, 1); SNOPT's default 0.9): how
    # accurately each line search minimizes along its direction, larger is cruder. On
    # MuJoCo's nine paper cases (one run each) 0.99 found CCCM's push at beta = 6, which
    # 0.9 never did, ended every other case at an equal or lower cost, and took a median
    # of 85 evaluations against 99 (0.5: 93). On Drake CCCM found two more pushes and SCM
    # at beta = 6 ended worse (0.065 against 0.025 m); the six physical cases all met
    # their targets with it (docs/physical_method.md).
    snopt_linesearch_tolerance: float = 0.99
    # Scale the decision variables for the solver (Drake's SetVariableScaling): each
    # torque by its joint's limit, the contact parameter by its upper bound, so that the
    # solver works on numbers of order one.
    scale_variables: bool = False
    # Stop once the wall-clock of the solve exceeds this [s] (0: no limit).
    time_limit_s: float = 0.0
    # Stop when the best cost improved by less than stall_tolerance * max(best, 1) over the
    # last stall_evaluations evaluations (four times as many until the cost has halved from
    # its start, while the push is being discovered; 0 turns this off). Contact makes the
    # cost non-smooth; SNOPT otherwise grinds on long after the push is found.
    stall_evaluations: int = 40
    stall_tolerance: float = 1e-2
    # Options of solver "ddp".
    ddp: DdpSettings = field(default_factory=DdpSettings)


@dataclass
class SearchSettings:
    """Options of one sampling search over u (``stages/search.py``): an elitist evolution
    strategy whose mean is the best plan so far."""

    # Samples per iteration (the current mean is always one of them).
    samples: int = 48
    # Iteration limit.
    iterations: int = 60
    # Initial standard deviation of each torque, as a fraction of its limit; also the
    # largest. The spread grows (x1.2) after an improving iteration and shrinks (x0.8)
    # after one without, between sigma_min_fraction and sigma_fraction.
    sigma_fraction: float = 0.1
    # Smallest standard deviation, as a fraction of the limit (keeps the search alive).
    sigma_min_fraction: float = 0.002
    # Stop ("stalled") when the best cost improved by less than 0.1 % over this many
    # iterations (0: never).
    stall_iterations: int = 20
    # Share of each sample's noise that is smooth in time (linear between `knots`
    # evenly spaced control steps); the rest is independent per control step.
    smooth_fraction: float = 0.5
    knots: int = 5
    # Seed of the sampler; equal seeds give equal searches.
    seed: int = 0


@dataclass
class PhysicalSettings:
    """The physical method's stages after discovery (``stages/``), virtual force off."""

    # Engine of the reach and polish searches ("mujoco": about 3 ms a rollout, ten
    # times cheaper than Drake's; "solving": the solve's own engine).
    search_engine: str = "mujoco"
    # Weight of the reach term sum_l phi_l^2 [1/m^2] of the reach stage.
    reach_weight: float = 300.0
    # Weight of the end effector's speed in the execution cost (the paper's w3),
    # (t_c / N) w sum_l ||xdot_l||^2 [s^2/m^2 per s]. Costs on the cube's speed and spin
    # were measured and left out (docs/alternatives.md).
    ee_speed_weight: float = 0.2
    # Cost of each control step that ends with a stray robot contact (any but the end
    # effector's body on the cube), dimensionless like the task cost (1e3 at the start).
    stray_contact_weight: float = 20.0
    # The reach stage: it runs only when the plan it is given, executed, never touches the
    # cube, except in start forced_reach_start.
    reach: SearchSettings = field(default_factory=lambda: SearchSettings(
        iterations=60, stall_iterations=20))
    # The polish stage: the task cost only, on the search engine.
    polish: SearchSettings = field(default_factory=lambda: SearchSettings(
        iterations=100, stall_iterations=25))
    # Independent starts of reach and polish (sampler seeds 0, 1, ...); the best polished
    # plan goes on. A later start is left out once one meets the task's tolerances in
    # both engines with this margin (a fraction of each engine's position tolerance and of
    # orientation_tolerance_rad; 1: the tolerances themselves).
    starts: int = 3
    start_margin: float = 0.5
    # Which start (0, 1, ...) runs reach even when the discovered plan touches the cube
    # (-1: none), and which starts from an alternative discovery, the paper's program on
    # the search engine with the other solver (SNOPT <-> Ipopt) instead (-1: none).
    forced_reach_start: int = 1
    alternative_discovery_start: int = 2
    # Robust ends once its best plan executes within this fraction of each engine's
    # tolerances (and of orientation_tolerance_rad), and is left out when the best start
    # is within it already; 0: it runs to its stall rule or iteration limit.
    target_margin: float = 0.5
    # The robust stage: the worse of the two engines' costs, each engine's divided by
    # (its position tolerance / success_tolerance_m)^2 (False: leave it out).
    robust: bool = True
    # Robust runs from the best start first; while its plan misses the tolerances, from
    # the next best, up to this many starts (Drake, beta = 5: the third, from the start
    # that had scored worst, met them).
    robust_starts: int = 3
    robust_search: SearchSettings = field(default_factory=lambda: SearchSettings(
        iterations=60, stall_iterations=20))
    # Perturbed scenes per engine the robust stage also scores a plan in (stages/scenes.py:
    # the robustness test's default perturbations, drawn with a seed of their own; each
    # engine's cost is the mean over the nominal scene and these). 0: the nominal scene
    # only. With scenes robust always runs, and ends early only once the plan is within
    # target_margin of the tolerances in every scene.
    robust_scenes: int = 0


@dataclass
class Settings:
    """How the task is simulated and solved."""

    # Simulation time step of both engines [s]; the control period must be a multiple.
    time_step_s: float = 0.01
    # Largest physics step of the perturbed worlds that execute controllers (robustness,
    # record --controller) [s]: a world splits each time_step_s into the fewest equal
    # physics steps no longer than this. The controllers still act every time_step_s,
    # their u held between (the world adds C_hat at each physics step). At 0.01 s the plate
    # bats the 0.1 kg cube ahead of it and the cube rocks on its corners; the sustained
    # push's rates converge at 0.002 s (docs/robustness.md, "The worlds' physics step").
    world_time_step_s: float = 0.002
    # Largest step of the contact-implicit MPC's planner model (control/contact_mpc.py)
    # [s], split from time_step_s by the same rule (the fewest equal steps within it). A
    # planner at the plan's 0.01 s bats the cube as those worlds do; at 0.005 s a replan
    # costs about 1.3 times the 0.01 s one's (docs/robustness.md, "The contact-implicit
    # MPC's planner step").
    planner_time_step_s: float = 0.005
    # Drake's discrete contact approximation: "similar" (SAP with Hunt-Crossley
    # dissipation; it settles the cube best here), "sap" or "lagged".
    discrete_contact_approximation: str = "similar"
    # Coulomb friction coefficients of each body's collision geometry. A pair's
    # coefficient is 2 a b / (a + b) (Drake's rule; the MuJoCo pairs use the same).
    friction_robot: float = 0.5
    friction_object: float = 0.5
    friction_table: float = 0.5
    # Reflected rotor inertia (armature) of right_j0 ... right_j6 [kg m^2], added to the
    # mass matrix diagonal in both engines. Rethink does not publish it; these are
    # estimates for harmonic drives of about 100:1. Without it the wrist is
    # unrealistically light (right_l6: 3.6e-4 kg m^2 against a 9 N m motor).
    joint_armature_kg_m2: list[float] = field(
        default_factory=lambda: [0.5, 0.5, 0.3, 0.3, 0.1, 0.1, 0.1])
    # Drake point-contact stiffness of every collision geometry [N/m] (pairs combine in series).
    point_contact_stiffness_N_per_m: float = 2e4
    # Drake Hunt-Crossley dissipation of every collision geometry [s/m].
    hunt_crossley_dissipation_s_per_m: float = 10.0
    # MuJoCo contact solref (time constant [s], damping ratio); timeconst >= 2 time steps.
    # 0.05 s brings the engines closer on scripted pushes (scripts/calibrate_engines.py:
    # 2.2 cm / 0.16 rad apart against 4.8 cm / 0.57 rad), but with it the physical method
    # met its targets in 2 of the 6 VSCM cases (one run), against 6 of 6 with 0.02 s.
    mujoco_solref: list[float] = field(default_factory=lambda: [0.02, 1.0])
    # MuJoCo friction cone: "elliptic" (the Coulomb cone; a scripted push then ends within
    # 3 mm of Drake's, against 17 mm with "pyramidal", MuJoCo's default) or "pyramidal".
    mujoco_cone: str = "elliptic"
    # MuJoCo contact solimp (dmin, dmax, width [m], midpoint, power).
    mujoco_solimp: list[float] = field(default_factory=lambda: [0.9, 0.95, 0.001, 0.5, 2.0])
    # Apply the virtual force's reaction -J_c^T lambda_c to the robot (paper eq. 2 read
    # literally); False applies lambda_c to the cube only.
    apply_reaction_on_robot: bool = True
    # Worker processes for batches of rollouts and the steps of sensitivity passes (0: one
    # per available core; 1: none, all in this process). No result depends on it, to the
    # bit: a worker's control steps start from the forward pass's states and MuJoCo warm
    # starts (rollout.linearize_steps).
    workers: int = 0
    # Options of the nonlinear program solver.
    solver: SolverSettings = field(default_factory=SolverSettings)
    # The physical method's stages (solve --method physical).
    physical: PhysicalSettings = field(default_factory=PhysicalSettings)

    def pair_friction(self, a: str, b: str) -> float:
        """Combined friction coefficient of two bodies ("robot", "object", "table")."""
        mu_a, mu_b = getattr(self, f"friction_{a}"), getattr(self, f"friction_{b}")
        return 2 * mu_a * mu_b / (mu_a + mu_b)

    def world_substeps(self) -> int:
        """Physics steps of a perturbed world per simulation step: the fewest whose step,
        time_step_s / n, is at most world_time_step_s (to 1e-9 of the ratio)."""
        return _substeps(self.time_step_s, self.world_time_step_s)

    def planner_substeps(self) -> int:
        """Steps of the contact-implicit MPC's planner per simulation step: the fewest
        whose step, time_step_s / n, is at most planner_time_step_s."""
        return _substeps(self.time_step_s, self.planner_time_step_s)

    def planner_step_s(self) -> float:
        """The contact-implicit MPC's planner step [s]: time_step_s / planner_substeps()."""
        return self.time_step_s / self.planner_substeps()

    def world_physics_step_s(self) -> float:
        """A perturbed world's physics step [s]: time_step_s / world_substeps()."""
        return self.time_step_s / self.world_substeps()

    def steps_per_control(self, control_period_s: float) -> int:
        """Simulation steps per control step; raises ValueError if not an integer."""
        ratio = control_period_s / self.time_step_s
        n = int(round(ratio))
        if n < 1 or abs(ratio - n) > 1e-9:
            raise ValueError(
                f"time_step_s={self.time_step_s} must divide the control period "
                f"{control_period_s} s")
        return n


def _substeps(step_s: float, bound_s: float) -> int:
    """The fewest equal parts of step_s [s] no longer than bound_s [s] (to 1e-9 of the
    ratio)."""
    return max(1, math.ceil(step_s / bound_s - 1e-9))


def _check_search(name: str, s: SearchSettings) -> None:
    from drake_cito.task import check_number

    if not isinstance(s.samples, int) or s.samples < 2:
        raise ValueError(f"{name}.samples must be an integer >= 2, got {s.samples!r}")
    for key in ("iterations", "stall_iterations", "seed"):
        if not isinstance(getattr(s, key), int) or getattr(s, key) < 0:
            raise ValueError(f"{name}.{key} must be an integer >= 0, got {getattr(s, key)!r}")
    check_number(f"{name}.sigma_fraction", s.sigma_fraction, lo=0, lo_open=True)
    check_number(f"{name}.sigma_min_fraction", s.sigma_min_fraction, lo=0, lo_open=True)


def _check_list(name: str, value, size: int) -> list:
    from drake_cito.task import check_number

    if not isinstance(value, (list, tuple)) or len(value) != size:
        raise ValueError(f"{name} must be a list of {size} numbers, got {value!r}")
    for i, v in enumerate(value):
        check_number(f"{name}[{i}]", v)
    return [float(v) for v in value]


def validate_settings(settings: Settings) -> Settings:
    """Checks every field; raises ValueError naming the first bad one."""
    from drake_cito.task import check_number

    check_number("time_step_s", settings.time_step_s, lo=0, lo_open=True)
    check_number("world_time_step_s", settings.world_time_step_s, lo=0, lo_open=True)
    check_number("planner_time_step_s", settings.planner_time_step_s, lo=0, lo_open=True)
    if settings.discrete_contact_approximation not in ("sap", "lagged", "similar"):
        raise ValueError("discrete_contact_approximation must be sap, lagged or similar, "
                         f"got {settings.discrete_contact_approximation!r}")
    for name in ("friction_robot", "friction_object", "friction_table"):
        check_number(name, getattr(settings, name), lo=0, lo_open=True)
    armature = _check_list("joint_armature_kg_m2", settings.joint_armature_kg_m2, 7)
    for i, a in enumerate(armature):
        check_number(f"joint_armature_kg_m2[{i}]", a, lo=0)
    check_number("point_contact_stiffness_N_per_m", settings.point_contact_stiffness_N_per_m,
                 lo=0, lo_open=True)
    check_number("hunt_crossley_dissipation_s_per_m",
                 settings.hunt_crossley_dissipation_s_per_m, lo=0)
    solref = _check_list("mujoco_solref", settings.mujoco_solref, 2)
    check_number("mujoco_solref[0] (time constant)", solref[0], lo=0, lo_open=True)
    check_number("mujoco_solref[1] (damping ratio)", solref[1], lo=0, lo_open=True)
    if settings.mujoco_cone not in ("elliptic", "pyramidal"):
        raise ValueError(f"mujoco_cone must be elliptic or pyramidal, got {settings.mujoco_cone!r}")
    solimp = _check_list("mujoco_solimp", settings.mujoco_solimp, 5)
    check_number("mujoco_solimp[0] (dmin)", solimp[0], lo=0, hi=1, lo_open=True, hi_open=True)
    check_number("mujoco_solimp[1] (dmax)", solimp[1], lo=0, hi=1, lo_open=True, hi_open=True)
    check_number("mujoco_solimp[2] (width)", solimp[2], lo=0, lo_open=True)
    check_number("mujoco_solimp[3] (midpoint)", solimp[3], lo=0, hi=1)
    check_number("mujoco_solimp[4] (power)", solimp[4], lo=1)
    if not isinstance(settings.workers, int) or settings.workers < 0:
        raise ValueError(f"workers must be an integer >= 0, got {settings.workers!r}")
    cfg = settings.solver
    if cfg.solver not in SOLVERS:
        raise ValueError(f"solver must be one of {', '.join(SOLVERS)}, got {cfg.solver!r}")
    for key in ("max_iterations", "stall_evaluations"):
        if not isinstance(getattr(cfg, key), int) or getattr(cfg, key) < 0:
            raise ValueError(f"solver.{key} must be an integer >= 0, got {getattr(cfg, key)!r}")
    check_number("solver.optimality_tolerance", cfg.optimality_tolerance, lo=0, lo_open=True)
    check_number("solver.feasibility_tolerance", cfg.feasibility_tolerance, lo=0, lo_open=True)
    check_number("solver.time_limit_s", cfg.time_limit_s, lo=0)
    check_number("solver.stall_tolerance", cfg.stall_tolerance, lo=0)
    check_number("solver.ddp.cost_tolerance", cfg.ddp.cost_tolerance, lo=0, hi=1,
                 lo_open=True, hi_open=True)
    check_number("solver.snopt_linesearch_tolerance", cfg.snopt_linesearch_tolerance, lo=0,
                 hi=1, lo_open=True, hi_open=True)
    ph = settings.physical
    if ph.search_engine not in (*ENGINES, "solving"):
        raise ValueError(f"physical.search_engine must be drake, mujoco or solving, "
                         f"got {ph.search_engine!r}")
    check_number("physical.reach_weight", ph.reach_weight, lo=0)
    check_number("physical.ee_speed_weight", ph.ee_speed_weight, lo=0)
    check_number("physical.stray_contact_weight", ph.stray_contact_weight, lo=0)
    if not isinstance(ph.starts, int) or ph.starts < 1:
        raise ValueError(f"physical.starts must be an integer >= 1, got {ph.starts!r}")
    check_number("physical.start_margin", ph.start_margin, lo=0)
    for key in ("forced_reach_start", "alternative_discovery_start"):
        value = getattr(ph, key)
        if not isinstance(value, int) or isinstance(value, bool) or value < -1:
            raise ValueError(f"physical.{key} must be an integer >= -1 (a start, or -1 for "
                             f"none), got {value!r}")
    if (isinstance(ph.robust_scenes, bool) or not isinstance(ph.robust_scenes, int)
            or ph.robust_scenes < 0):
        raise ValueError(f"physical.robust_scenes must be an integer >= 0, "
                         f"got {ph.robust_scenes!r}")
    if ph.robust_scenes and not ph.robust:
        raise ValueError("physical.robust_scenes: the scenes are the robust stage's, "
                         "which physical.robust = false leaves out")
    if not isinstance(ph.robust_starts, int) or ph.robust_starts < 1:
        raise ValueError(f"physical.robust_starts must be an integer >= 1, "
                         f"got {ph.robust_starts!r}")
    check_number("physical.target_margin", ph.target_margin, lo=0, hi=1)
    for key in ("reach", "polish", "robust_search"):
        _check_search(f"physical.{key}", getattr(ph, key))
    return settings


def load_settings(filename: str | Path | None = None, **overrides) -> Settings:
    """Loads Settings: the defaults, overridden by a YAML file, then by keywords."""
    return validate_settings(load_dataclass(Settings(), filename, "settings", **overrides))
