"""The paper's pushing task as a typed dataclass loaded from YAML.

The defaults are the paper's (Section II-D and III-A). A YAML file read with
``load_task`` overrides any subset of the fields; an unknown key fails.
"""


import functools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_cito import resources
from drake_cito.errors import InputError
from drake_cito.yaml_io import dump_yaml, load_dataclass

__all__ = ["Task", "Weights", "Candidate", "load_task", "validate_task", "check_number",
           "dump_yaml",
           "initial_configuration", "TASK_VERSION", "CONTACT_MODELS"]

#: Bumped whenever a field's meaning changes; results record it.
TASK_VERSION = 1

CONTACT_MODELS = ("cccm", "scm", "vscm")

#: Joint position limits of right_j0 ... right_j6 [rad], as in models/urdf/sawyer.urdf.
JOINT_LIMITS_RAD = np.array(
    [[-3.0503, 3.0503], [-3.8095, 2.2736], [-3.0426, 3.0426], [-3.0439, 3.0439],
     [-2.9761, 2.9761], [-2.9761, 2.9761], [-4.7124, 4.7124]])

#: Torque limits of right_j0 ... right_j6 [N m]: the <limit effort=...> of each joint in
#: the arm's URDF, read from the file. The one definition: the optimizers bound u by it, and
#: both scenes clip the arm's total torque u + C_hat (- J_E^T lambda_c) at it (Drake's
#: actuators' effort limits, MuJoCo's joint actuator force ranges).
TORQUE_LIMITS_NM = np.array(resources.joint_efforts(
    resources.SAWYER_URL, [f"right_j{i}" for i in range(7)]))


@dataclass
class Candidate:
    """A contact candidate: a point C fixed in a body frame F."""

    # Name of the body frame F the point is fixed in.
    frame: str = ""
    # Position of C in F, p_FC [m].
    p_FC: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclass
class Weights:
    """Cost weights of paper Section II-D (dimensionless multipliers)."""

    # Final position error, normalised by the initial one.
    w1: float = 1e3
    # Final orientation error (Euler angles) [1/rad^2].
    w2: float = 1e3
    # End-effector speed, integrated [s^2/m^2 per s].
    w3: float = 0.2
    # Virtual normal force, integrated [1/N^2 per s].
    w4: float = 0.02
    # CCCM slack variables (unused by SCM and VSCM).
    w5: float = 0.0


@dataclass
class Task:
    """The pushing task: what to achieve, in how long, with which contact model.

    Treat an instance as immutable; derive variants with ``dataclasses.replace``.
    """

    # Format version of this dataclass; a result keeps the one it was made with.
    version: int = TASK_VERSION
    # Initial-configuration parameter: q0 = [-pi/12, -pi/b, 0, 3pi/b, -pi/6, -2pi/b, 0] [rad].
    beta: float = 7.0
    # Duration of the motion [s].
    horizon_s: float = 1.0
    # Number N of control steps; each holds its torques for horizon_s / N (zero-order hold).
    num_control_steps: int = 20
    # Contact model: "cccm", "scm" or "vscm".
    contact_model: str = "vscm"
    # Target displacement of the cube's centre in the table plane (x, y) [m].
    goal_offset_m: list[float] = field(default_factory=lambda: [0.25, 0.0])
    # Target turn of the cube about the vertical from its start [rad] (counter-clockwise
    # seen from above); 0: the goal keeps the start's orientation.
    goal_yaw_rad: float = 0.0
    # Initial position of the cube's centre in world, p_WO [m]; it rests on the table.
    object_position_W: list[float] = field(default_factory=lambda: [0.979, 0.0, 0.097])
    # Centre of the table's top face in world [m]; the table is 0.9 m x 0.8 m (table.urdf).
    # The cube must start resting on it and, like its goal, lie wholly on it.
    table_top_W: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.047])
    # Robot contact candidate: the centre of the end-effector plate's front face.
    ee_candidate: Candidate = field(
        default_factory=lambda: Candidate("right_hand", [0.0, 0.0, 0.035]))
    # Object contact candidate: the centre of the cube face nearest the robot.
    object_candidate: Candidate = field(
        default_factory=lambda: Candidate("cube", [-0.05, 0.0, 0.0]))
    # Unit normal of that face pointing into the cube, in the cube frame; lambda_c acts along it.
    object_normal_O: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.0])
    # SCM stiffness k [N]; also VSCM's upper bound and initial value for k_l.
    stiffness_N: float = 100.0
    # Curvature constant c [N/m]: gamma = k exp(-(c/k) phi).
    curvature_c: float = 5e3
    # A plan succeeds when its execution (virtual force off) in the solving engine ends
    # with the cube's centre this close to the goal [m].
    success_tolerance_m: float = 0.02
    # The execution error a plan should also stay within in the other engine [m]
    # (the robust stage weighs the engines by these tolerances).
    cross_engine_tolerance_m: float = 0.03
    # The cube's final orientation error a good execution stays within [rad].
    orientation_tolerance_rad: float = 0.05
    # Paper weights for the CCCM program.
    cccm_weights: Weights = field(
        default_factory=lambda: Weights(w1=1e4, w2=1e4, w3=0.2, w4=0.2, w5=1e3))
    # Paper weights for the SCM program.
    scm_weights: Weights = field(default_factory=lambda: Weights(1e3, 1e3, 0.2, 0.02, 0.0))
    # Paper weights for the VSCM program.
    vscm_weights: Weights = field(default_factory=lambda: Weights(1e3, 1e3, 0.2, 0.02, 0.0))

    @property
    def control_period_s(self) -> float:
        """t_c = horizon / N [s]."""
        return self.horizon_s / self.num_control_steps

    def weights(self) -> Weights:
        """The weights of this task's contact model."""
        return getattr(self, f"{self.contact_model}_weights")

    def q0(self) -> np.ndarray:
        """Initial arm configuration, shape (7,) [rad]."""
        return initial_configuration(self.beta)

    def tolerances(self, engine: str, solving_engine: str) -> tuple[float, float]:
        """(position [m], orientation [rad]) an execution in `engine` of a plan solved on
        `solving_engine` must stay within: success_tolerance_m in the solving engine,
        cross_engine_tolerance_m in the other; orientation_tolerance_rad in both."""
        p_tol = (self.success_tolerance_m if engine == solving_engine
                 else self.cross_engine_tolerance_m)
        return p_tol, self.orientation_tolerance_rad

    def goal_position_W(self) -> np.ndarray:
        """Goal position of the cube's centre in world, shape (3,) [m]."""
        p = np.array(self.object_position_W, dtype=float)
        p[:2] += np.asarray(self.goal_offset_m, dtype=float)
        return p

    def yaw_symmetry_rad(self) -> float:
        """The smallest turn about the vertical that leaves the object as it was [rad]:
        pi/2 for the cube (a box with a square base, read from cube.urdf's cube_box); a box
        with unequal sides would have pi, a body without symmetry 2 pi, and a cylinder about
        its axis every turn (no yaw error at all), when such objects exist."""
        return _box_yaw_symmetry_rad(resources.CUBE_URL, "cube_box")

    def orientation_error_rpy(self, rpy_WO) -> np.ndarray:
        """The cube's orientation error of roll-pitch-yaw rpy_WO (..., 3) [rad], shape
        (..., 3) [rad]: roll and pitch as they are (the goal stands the cube on the table
        as it started) and the yaw's difference to the goal's, start yaw + goal_yaw_rad,
        reduced by yaw_symmetry_rad() P to [-P/2, P/2]. The cube starts unturned (the
        scenes place it axis-aligned), so its start yaw is 0. NaN where rpy_WO is.

        d e / d rpy_WO is the identity (but where the yaw difference is an odd multiple of
        P/2 and e jumps). With goal_yaw_rad = 0 and |yaw| < P/2 the result is rpy_WO to
        the last bit: d = yaw - 0.0 is yaw and round(d / P) = 0 takes nothing off.
        """
        rpy = np.array(rpy_WO, dtype=float)
        period = self.yaw_symmetry_rad()
        d = rpy[..., 2] - float(self.goal_yaw_rad)
        turns = np.round(d / period)
        rpy[..., 2] = np.where(turns == 0, d, d - turns * period)
        return rpy

    def nearest_goal_yaw_rad(self) -> float:
        """The goal yaw the object is nearest turned to [rad]: goal_yaw_rad less whole
        yaw_symmetry_rad() turns, within [-P/2, P/2] (what a controller aims at: every one of
        them meets the goal). goal_yaw_rad itself when it is within."""
        period = self.yaw_symmetry_rad()
        g = float(self.goal_yaw_rad)
        turns = round(g / period)
        return g if turns == 0 else g - turns * period

    def orientation_residual_rpy(self, rpy_WO) -> np.ndarray:
        """What the optimizers and the physical method's stages minimize and judge (the
        task cost's orientation term): rpy_WO (..., 3) [rad] less the goal's (0, 0,
        goal_yaw_rad), the paper's Euler angles, without the symmetry of
        ``orientation_error_rpy``. The symmetry is left out here because it would change
        what the optimizers look for (a cube spun by a quarter turn counting as unturned
        makes the searches follow other plans) and it makes the cost jump; the success
        criteria use the symmetric error. With goal_yaw_rad = 0 it is rpy_WO to the bit."""
        rpy = np.array(rpy_WO, dtype=float)
        rpy[..., 2] = rpy[..., 2] - float(self.goal_yaw_rad)
        return rpy

    def orientation_residual_rad(self, rpy_WO):
        """The norm of ``orientation_residual_rpy(rpy_WO)`` over its last axis [rad]: a
        float for one pose (3,), shape (...) for poses (..., 3)."""
        e = self.orientation_residual_rpy(rpy_WO)
        return float(np.linalg.norm(e)) if e.ndim == 1 else np.linalg.norm(e, axis=-1)

    def orientation_error_rad(self, rpy_WO):
        """The norm of ``orientation_error_rpy(rpy_WO)`` over its last axis [rad]: a float
        for one pose (3,), shape (...) for poses (..., 3)."""
        e = self.orientation_error_rpy(rpy_WO)
        return float(np.linalg.norm(e)) if e.ndim == 1 else np.linalg.norm(e, axis=-1)

    def position_scale_m(self) -> float:
        """The length the task cost divides the cube's position error by [m]: the start's
        distance to the goal (the paper's normalisation), never less than
        success_tolerance_m, so that no goal offset, however small, blows the cost up."""
        start = np.asarray(self.object_position_W, dtype=float)
        return max(float(np.linalg.norm(self.goal_position_W() - start)),
                   float(self.success_tolerance_m))


def initial_configuration(beta: float) -> np.ndarray:
    """The paper's q0(beta), shape (7,) [rad]."""
    b = float(beta)
    return np.array([-math.pi / 12, -math.pi / b, 0.0, 3 * math.pi / b,
                     -math.pi / 6, -2 * math.pi / b, 0.0])


@functools.cache
def _box_yaw_symmetry_rad(url: str, box: str) -> float:
    """pi/2 [rad] for a collision box of `url` with a square base (x = y), else pi."""
    x, y, _ = resources.collision_box_size(url, box)
    return math.pi / 2 if x == y else math.pi


def _check_vector(name: str, value, size: int) -> None:
    try:
        ok = len(value) == size and all(math.isfinite(float(v)) for v in value)
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise InputError(f"{name} must be {size} finite numbers, got {value!r}")


def check_number(name: str, value, *, lo: float | None = None, hi: float | None = None,
                 lo_open: bool = False, hi_open: bool = False) -> None:
    """Raises ValueError naming `name` unless value is a finite number within the bounds."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r}") from None
    bad = not math.isfinite(v)
    if lo is not None:
        bad = bad or (v <= lo if lo_open else v < lo)
    if hi is not None:
        bad = bad or (v >= hi if hi_open else v > hi)
    if bad:
        lo_s = "" if lo is None else f"{'>' if lo_open else '>='} {lo:g}"
        hi_s = "" if hi is None else f"{'<' if hi_open else '<='} {hi:g}"
        rng = " and ".join(x for x in (lo_s, hi_s) if x)
        raise InputError(f"{name} must be a finite number{' ' + rng if rng else ''}, "
                         f"got {value!r}")


#: How far the cube's bottom may start above or below the table's top and still rest on it
#: [m]; the 0.3 s of settling absorb it (a drop of 1 mm lasts 14 ms).
RESTING_TOLERANCE_M = 1e-3


def _check_on_table(task: Task) -> None:
    """The cube starts resting on the table, and it and its goal lie wholly on the table top.

    The table's extent and the cube's edge come from the models (table_box, cube_box).
    """
    from drake_cito import resources

    table = np.array(resources.collision_box_size(resources.TABLE_URL, "table_box"))
    edge = max(resources.collision_box_size(resources.CUBE_URL, "cube_box"))
    top = np.asarray(task.table_top_W, dtype=float)
    start = np.asarray(task.object_position_W, dtype=float)
    reach = table[:2] / 2 - edge / 2  # the cube's centre may lie this far from the top's
    gap = start[2] - edge / 2 - top[2]
    if abs(gap) > RESTING_TOLERANCE_M:
        raise InputError(
            f"object_position_W: the cube (edge {edge:g} m) must rest on the table top "
            f"(z = {top[2]:g} m), so its centre at z = {top[2] + edge / 2:g} m; got "
            f"z = {start[2]:g} m, {gap * 1e3:+.1f} mm off (tolerance "
            f"{RESTING_TOLERANCE_M * 1e3:g} mm)")
    for name, p in (("object_position_W", start[:2]),
                    ("goal_offset_m", task.goal_position_W()[:2])):
        if np.any(np.abs(p - top[:2]) > reach + 1e-12):
            what = "the cube" if name == "object_position_W" else "the goal"
            raise InputError(
                f"{name}: {what} at (x, y) = ({p[0]:.4g}, {p[1]:.4g}) m does not lie on the "
                f"table top ({table[0]:g} m x {table[1]:g} m about ({top[0]:g}, {top[1]:g}) m; "
                f"the cube's centre must stay within x in [{top[0] - reach[0]:.3f}, "
                f"{top[0] + reach[0]:.3f}] m, y in [{top[1] - reach[1]:.3f}, "
                f"{top[1] + reach[1]:.3f}] m)")


def _check_goal_not_met_at_start(task: Task) -> None:
    """Refuses a goal the cube's start already meets by the success criterion of an
    execution in the solving engine: within success_tolerance_m of the goal's position
    and orientation_tolerance_rad of its orientation. Such a task asks for nothing.

    The start's orientation error is that of an unturned cube (``orientation_error_rad``
    of rpy = 0: the goal's turn reduced by the cube's symmetry), so a goal that only turns
    the cube far enough passes.
    """
    distance = float(np.linalg.norm(np.asarray(task.goal_offset_m, dtype=float)))
    turn = task.orientation_error_rad(np.zeros(3))
    if distance <= task.success_tolerance_m and turn <= task.orientation_tolerance_rad:
        raise InputError(
            f"goal_offset_m: the goal is {distance * 1e3:.1f} mm from the cube's start, "
            f"within success_tolerance_m ({task.success_tolerance_m * 1e3:g} mm), and "
            f"turns it {turn:.3f} rad (goal_yaw_rad, up to the cube's symmetry), within "
            f"orientation_tolerance_rad ({task.orientation_tolerance_rad:g} rad): the start "
            f"already meets it, so there is nothing to push")


def validate_task(task: Task) -> Task:
    """Checks every field of a task; raises InputError (a ValueError) naming the first bad one."""
    from drake_cito import resources

    if task.version != TASK_VERSION:
        raise InputError(
            f"version: this task has format version {task.version}; "
            f"this drake_cito reads version {TASK_VERSION}")
    if not math.isfinite(task.beta) or task.beta <= 0:
        raise InputError(f"beta must be a finite positive number, got {task.beta}")
    q0 = task.q0()
    lo, hi = JOINT_LIMITS_RAD[:, 0], JOINT_LIMITS_RAD[:, 1]
    bad = np.flatnonzero((q0 < lo) | (q0 > hi))
    if bad.size:
        j = int(bad[0])
        raise InputError(
            f"beta={task.beta:g}: q0[{j}] = {q0[j]:.4f} rad is outside the limits "
            f"[{lo[j]}, {hi[j]}] of right_j{j}")
    check_number("horizon_s", task.horizon_s, lo=0, lo_open=True)
    if not isinstance(task.num_control_steps, int) or task.num_control_steps < 1:
        raise InputError(f"num_control_steps must be an integer >= 1, "
                         f"got {task.num_control_steps!r}")
    if task.contact_model not in CONTACT_MODELS:
        raise InputError(
            f"contact_model must be one of {', '.join(CONTACT_MODELS)}, "
            f"got {task.contact_model!r}")
    _check_vector("goal_offset_m", task.goal_offset_m, 2)
    check_number("goal_yaw_rad", task.goal_yaw_rad)
    _check_vector("object_position_W", task.object_position_W, 3)
    _check_vector("table_top_W", task.table_top_W, 3)
    _check_vector("ee_candidate.p_FC", task.ee_candidate.p_FC, 3)
    _check_vector("object_candidate.p_FC", task.object_candidate.p_FC, 3)
    _check_vector("object_normal_O", task.object_normal_O, 3)
    for name, url, frame in (
            ("ee_candidate.frame", resources.SAWYER_URL, task.ee_candidate.frame),
            ("object_candidate.frame", resources.CUBE_URL, task.object_candidate.frame)):
        links = resources.link_names(url)
        if frame not in links:
            raise InputError(f"{name} must name a link of {url.rsplit('/', 1)[-1]} "
                             f"({', '.join(links)}), got {frame!r}")
    if abs(np.linalg.norm(task.object_normal_O) - 1.0) > 1e-9:
        raise InputError("object_normal_O must be a unit vector")
    _check_on_table(task)
    check_number("stiffness_N", task.stiffness_N, lo=0, lo_open=True)
    check_number("curvature_c", task.curvature_c, lo=0, lo_open=True)
    check_number("success_tolerance_m", task.success_tolerance_m, lo=0, lo_open=True)
    check_number("cross_engine_tolerance_m", task.cross_engine_tolerance_m, lo=0,
                 lo_open=True)
    check_number("orientation_tolerance_rad", task.orientation_tolerance_rad, lo=0,
                 lo_open=True)
    _check_goal_not_met_at_start(task)
    for model in CONTACT_MODELS:
        w = getattr(task, f"{model}_weights")
        for key in ("w1", "w2", "w3", "w4", "w5"):
            check_number(f"{model}_weights.{key}", getattr(w, key), lo=0)
    return task


def load_task(filename: str | Path | None = None, **overrides) -> Task:
    """Loads a Task: the paper's defaults, overridden by a YAML file, then by keywords.

    Raises ValueError (with the file name) for a missing or malformed file, an
    unknown key or a bad value.
    """
    return validate_task(load_dataclass(Task(), filename, "task", **overrides))
