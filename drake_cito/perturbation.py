"""Perturbations of the scene a plan is executed in: what a real cell varies.

``Perturbations`` holds the ranges (a typed dataclass, loaded from YAML like the task:
unknown keys fail); ``sample_perturbations`` draws independent ``Sample``s from them with
a seeded generator, so the same seed gives the same samples. A sample changes the world
only: the goal stays where the task puts it, and the planner of a closed-loop controller
keeps the nominal scene.

Each field of a sample acts as follows:
    cube_shift_W (2,) [m]     added to the settled cube's x, y (the goal does not move);
    cube_yaw_rad [rad]        the settled cube turned about the vertical through its centre;
    friction_factor (3,) [-]  robot, cube and table friction coefficients times these;
    cube_mass_factor [-]      the cube's mass and rotational inertia times this (uniform
                              density, so the centre of mass stays);
    torque_factor (7,) [-]    the torque each joint applies, tau = f * (u + C_hat);
    observation_seed          seeds the noise on what a closed-loop controller sees of
                              the cube's pose (Gaussian, in the table's plane: standard
                              deviations observation_position_noise_m on x and y and
                              observation_orientation_noise_rad on the yaw;
                              ``ObservationNoise``); the world itself is not noisy.
"""


import dataclasses
from dataclasses import dataclass, field

import numpy as np

from drake_cito.task import check_number
from drake_cito.yaml_io import load_dataclass

FRICTION_BODIES = ("robot", "object", "table")


@dataclass
class Perturbations:
    """Half-widths of the uniform ranges a sample is drawn from (0 turns one off)."""

    # The cube's start shifted in x and in y within +- this [m].
    cube_shift_m: float = 0.005
    # The cube's start turned about the vertical within +- this [rad].
    cube_yaw_rad: float = 0.05
    # Each body's friction coefficient times a factor in [1 - r, 1 + r] [-].
    friction_factor_range: float = 0.2
    # The cube's mass times a factor in [1 - r, 1 + r] [-].
    cube_mass_factor_range: float = 0.2
    # Each joint's applied torque times a factor in [1 - r, 1 + r] [-].
    torque_factor_range: float = 0.03
    # Standard deviation of the observed cube position's noise, on x and on y [m].
    observation_position_noise_m: float = 0.001
    # Standard deviation of the observed cube yaw's noise [rad].
    observation_orientation_noise_rad: float = 0.01

    def scaled(self, scale: float) -> "Perturbations":
        """Every range and noise times `scale` [-] (>= 0)."""
        check_number("scale", scale, lo=0.0)
        return validate_perturbations(dataclasses.replace(
            self, **{f.name: getattr(self, f.name) * scale
                     for f in dataclasses.fields(self)}))


_FACTORS = ("friction_factor_range", "cube_mass_factor_range", "torque_factor_range")


def validate_perturbations(p: Perturbations) -> Perturbations:
    """Raises ValueError naming the field for a non-finite or negative range, or a factor
    range of 1 or more (a factor must stay positive)."""
    for f in dataclasses.fields(p):
        value = getattr(p, f.name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"perturbations: {f.name} must be a number, got {value!r}")
        check_number(f"perturbations: {f.name}", value, lo=0.0)
    for name in _FACTORS:
        if getattr(p, name) >= 1.0:
            raise ValueError(f"perturbations: {name} must be below 1 (a factor stays "
                             f"positive), got {getattr(p, name)}")
    return p


def load_perturbations(filename=None, **overrides) -> Perturbations:
    """The default perturbations overridden by a YAML file and keywords, validated."""
    return validate_perturbations(
        load_dataclass(Perturbations(), filename, "perturbations", **overrides))


@dataclass
class Sample:
    """One perturbed world (module notes give each field's effect)."""

    cube_shift_W: list[float] = field(default_factory=lambda: [0.0, 0.0])  # [m]
    cube_yaw_rad: float = 0.0  # [rad]
    friction_factor: list[float] = field(default_factory=lambda: [1.0, 1.0, 1.0])  # [-]
    cube_mass_factor: float = 1.0  # [-]
    torque_factor: list[float] = field(default_factory=lambda: [1.0] * 7)  # [-]
    observation_position_noise_m: float = 0.0  # [m]
    observation_orientation_noise_rad: float = 0.0  # [rad]
    observation_seed: int = 0

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


NOMINAL = Sample()


def check_sampling(samples: int, seed: int, *, prefix: str = "") -> None:
    """A draw's size and seed: samples an integer >= 1, seed an integer >= 0; a ValueError
    names the bad one as prefix + its name (the command line's "--")."""
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ValueError(f"{prefix}samples must be an integer >= 1, got {samples!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"{prefix}seed must be an integer >= 0, got {seed!r}")


def sample_perturbations(p: Perturbations, *, samples: int, seed: int) -> list[Sample]:
    """`samples` independent draws from `p` with numpy's default_rng(seed)."""
    check_sampling(samples, seed)
    validate_perturbations(p)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(samples):
        def u(r, n=None):
            return rng.uniform(-r, r, size=n)
        out.append(Sample(
            cube_shift_W=[float(v) for v in u(p.cube_shift_m, 2)],
            cube_yaw_rad=float(u(p.cube_yaw_rad)),
            friction_factor=[float(1 + v) for v in u(p.friction_factor_range, 3)],
            cube_mass_factor=float(1 + u(p.cube_mass_factor_range)),
            torque_factor=[float(1 + v) for v in u(p.torque_factor_range, 7)],
            observation_position_noise_m=p.observation_position_noise_m,
            observation_orientation_noise_rad=p.observation_orientation_noise_rad,
            observation_seed=int(rng.integers(2**31))))
    return out


def perturbed_settings(settings, sample: Sample):
    """settings with each body's friction coefficient times the sample's factor."""
    return dataclasses.replace(settings, **{
        f"friction_{b}": getattr(settings, f"friction_{b}") * f
        for b, f in zip(FRICTION_BODIES, sample.friction_factor)})


def yaw_quat(yaw: float) -> np.ndarray:
    """The unit quaternion (w, x, y, z) of a turn by yaw [rad] about the vertical."""
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The Hamilton product a b of quaternions (w, x, y, z)."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def shifted_start(xc: np.ndarray, sample: Sample) -> np.ndarray:
    """The canonical state xc (27,) of a settled scene with the cube moved by the
    sample's shift and turned by its yaw about the vertical through its centre."""
    x = np.array(xc, dtype=float)
    if sample.cube_yaw_rad == 0.0 and not any(sample.cube_shift_W):
        return x
    x[7:11] = quat_mul(yaw_quat(sample.cube_yaw_rad), x[7:11])
    x[11:13] += np.asarray(sample.cube_shift_W, dtype=float)
    return x


class ObservationNoise:
    """Noise on the cube's pose in observed canonical states, seeded per sample.

    The noise is that of a pose estimate in the table's plane: x and y (standard
    deviation observation_position_noise_m each) and the yaw about the vertical
    (observation_orientation_noise_rad). Height, roll and pitch are left exact: noise
    there would show a cube at rest as sunk into the table or floating above it, which a
    planner's model then drops or pushes out."""

    def __init__(self, sample: Sample):
        self._rng = np.random.default_rng(sample.observation_seed)
        self._sp = sample.observation_position_noise_m
        self._so = sample.observation_orientation_noise_rad

    def __call__(self, xc: np.ndarray) -> np.ndarray:
        """xc (27,) with the cube's x, y and yaw noisy (a copy)."""
        x = np.array(xc, dtype=float)
        if self._sp == 0.0 and self._so == 0.0:
            return x
        dp = self._rng.normal(0.0, self._sp, 2) if self._sp > 0 else np.zeros(2)
        dyaw = self._rng.normal(0.0, self._so) if self._so > 0 else 0.0
        x[11:13] += dp
        x[7:11] = quat_mul(yaw_quat(dyaw), x[7:11])
        return x


__all__ = ["Perturbations", "Sample", "NOMINAL", "load_perturbations", "sample_perturbations",
           "perturbed_settings", "shifted_start", "ObservationNoise"]
