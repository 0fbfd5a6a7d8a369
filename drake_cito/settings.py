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
SOLVERS = ("snopt", "ipopt")


@dataclass
class SolverSettings:
    """Options of the nonlinear program solver."""

    # "snopt" (the paper's) or "ipopt".
    solver: str = "snopt"
    # Major (SQP) iteration limit for SNOPT; iteration limit for Ipopt.
    max_iterations: int = 150
    # SNOPT major optimality tolerance / Ipopt tol (dimensionless).
    optimality_tolerance: float = 1e-4
    # SNOPT major feasibility tolerance / Ipopt constr_viol_tol.
    feasibility_tolerance: float = 1e-5
    # SNOPT keeps a full quasi-Newton Hessian (n is only 140-180 here) instead of its
    # limited-memory default for n > 75; it converges in fewer evaluations on this task.
    snopt_hessian_full_memory: bool = True
    # Stop once the wall-clock of the solve exceeds this [s] (0: no limit).
    time_limit_s: float = 0.0
    # Stop when the best cost improved by less than stall_tolerance * max(best, 1) over the
    # last stall_evaluations evaluations (four times as many until the cost has halved from
    # its start, while the push is being discovered; 0 turns this off). Contact makes the
    # cost non-smooth; SNOPT otherwise grinds on long after the push is found.
    stall_evaluations: int = 40
    stall_tolerance: float = 1e-2


@dataclass
class SearchSettings:
    """Options of one cross-entropy search over u (``stages/search.py``)."""

    # Samples per iteration (the current mean is always one of them).
    samples: int = 48
    # Best samples that define the next mean and spread.
    elites: int = 8
    # Iteration limit.
    iterations: int = 60
    # Initial standard deviation of each torque, as a fraction of its limit.
    sigma_fraction: float = 0.1
    # Smallest standard deviation, as a fraction of the limit (keeps the search alive).
    sigma_min_fraction: float = 0.002
    # Weight of the previous mean and spread in each update (0: the elites only).
    smoothing: float = 0.3
    # Stop when the best cost improved by less than 0.1 % over this many iterations
    # (0: never).
    stall_iterations: int = 20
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
    # The reach stage runs when the discovered plan, executed, never touches the cube.
    reach: SearchSettings = field(default_factory=lambda: SearchSettings(iterations=40))
    # The polish stage: the task cost only, on the search engine.
    polish: SearchSettings = field(default_factory=SearchSettings)
    # The robust stage: the worse of the two engines' costs (False: leave it out).
    robust: bool = True
    robust_search: SearchSettings = field(default_factory=lambda: SearchSettings(
        iterations=30, sigma_fraction=0.03, stall_iterations=10))


@dataclass
class Settings:
    """How the task is simulated and solved."""

    # Simulation time step of both engines [s]; the control period must be a multiple.
    time_step_s: float = 0.01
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
    mujoco_solref: list[float] = field(default_factory=lambda: [0.02, 1.0])
    # MuJoCo contact solimp (dmin, dmax, width [m], midpoint, power).
    mujoco_solimp: list[float] = field(default_factory=lambda: [0.9, 0.95, 0.001, 0.5, 2.0])
    # Apply the virtual force's reaction -J_c^T lambda_c to the robot (paper eq. 2 read
    # literally); False applies lambda_c to the cube only.
    apply_reaction_on_robot: bool = True
    # Options of the nonlinear program solver.
    solver: SolverSettings = field(default_factory=SolverSettings)
    # The physical method's stages (solve --method physical).
    physical: PhysicalSettings = field(default_factory=PhysicalSettings)

    def pair_friction(self, a: str, b: str) -> float:
        """Combined friction coefficient of two bodies ("robot", "object", "table")."""
        mu_a, mu_b = getattr(self, f"friction_{a}"), getattr(self, f"friction_{b}")
        return 2 * mu_a * mu_b / (mu_a + mu_b)

    def steps_per_control(self, control_period_s: float) -> int:
        """Simulation steps per control step; raises ValueError if not an integer."""
        ratio = control_period_s / self.time_step_s
        n = int(round(ratio))
        if n < 1 or abs(ratio - n) > 1e-9:
            raise ValueError(
                f"time_step_s={self.time_step_s} must divide the control period "
                f"{control_period_s} s")
        return n


def validate_settings(settings: Settings) -> Settings:
    """Checks the fields; raises ValueError naming the first bad one."""
    if not (math.isfinite(settings.time_step_s) and settings.time_step_s > 0):
        raise ValueError(f"time_step_s must be positive, got {settings.time_step_s}")
    if settings.discrete_contact_approximation not in ("sap", "lagged", "similar"):
        raise ValueError("discrete_contact_approximation must be sap, lagged or similar")
    for name in ("friction_robot", "friction_object", "friction_table"):
        if not getattr(settings, name) > 0:
            raise ValueError(f"{name} must be > 0")
    if len(settings.joint_armature_kg_m2) != 7 or min(settings.joint_armature_kg_m2) < 0:
        raise ValueError("joint_armature_kg_m2 must be 7 numbers >= 0")
    if settings.solver.solver not in SOLVERS:
        raise ValueError(f"solver must be one of {', '.join(SOLVERS)}, "
                         f"got {settings.solver.solver!r}")
    if settings.solver.max_iterations < 0:
        raise ValueError("max_iterations must be >= 0")
    return settings


def load_settings(filename: str | Path | None = None, **overrides) -> Settings:
    """Loads Settings: the defaults, overridden by a YAML file, then by keywords."""
    return validate_settings(load_dataclass(Settings(), filename, "settings", **overrides))
