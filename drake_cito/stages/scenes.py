"""Perturbed scenes a stage can score a plan in, besides the nominal one.

A scene is a perturbed world of the robustness test (``control/world.py``) built from a
``perturbation.Sample``: the same friction, mass, torque and start perturbations, the
plan executed open loop with the virtual force off. The scenes of a solve are drawn
from the default perturbations with their own seed, SCENE_SEED, which no default of the
robustness test uses (its samples come from seed 0, the held-out ones of docs/robustness.md from 1),
so a plan optimized on the scenes is tested on other draws.

``SceneSet`` gives the cube's final pose of a batch of plans in every scene of one
engine, here or on the worker pool (``pool.RolloutPool.final_states``).
"""

from __future__ import annotations

import numpy as np

from drake_cito.engines.base import object_pose_series
from drake_cito.perturbation import Perturbations, sample_perturbations

#: The seed the scenes are drawn with (module notes).
SCENE_SEED = 1000


def scene_samples(count: int) -> list:
    """The first `count` (>= 1) scenes' samples: the default perturbations, SCENE_SEED."""
    return sample_perturbations(Perturbations(), samples=count, seed=SCENE_SEED)


class SceneSet:
    """The scenes `samples` of one world engine ("drake" or "mujoco")."""

    def __init__(self, name: str, samples: list, *, task, settings, pool=None):
        if not samples:
            raise ValueError("samples must hold at least one scene")
        self.name, self.samples = name, list(samples)
        self.task, self.settings, self.pool = task, settings, pool
        self._worlds = None

    def __len__(self) -> int:
        return len(self.samples)

    def final_states(self, U: np.ndarray) -> np.ndarray:
        """Canonical states (S, n, 27) at the horizon of the plans U (S, N, 7) N m in the n
        scenes (``World.final_state``; NaN rows: diverged)."""
        U = np.asarray(U, dtype=float)
        if self.pool is not None:
            return self.pool.final_states(self.name, self.samples, U)
        if self._worlds is None:
            from drake_cito.control.world import make_scene_world

            self._worlds = [make_scene_world(self.name, task=self.task, settings=self.settings,
                                       sample=s) for s in self.samples]
        return np.array([[w.final_state(u) for w in self._worlds] for u in U])

    def poses(self, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(position p_WO [m], roll-pitch-yaw [rad]) of the cube at the horizon, shapes
        (S, n, 3) each, for the plans U (S, N, 7); NaN where a run diverged."""
        x = self.final_states(U)
        S, n = x.shape[:2]
        flat = x.reshape(S * n, -1)
        p = np.full((S * n, 3), np.nan)
        rpy = np.full((S * n, 3), np.nan)
        ok = np.all(np.isfinite(flat), axis=1)
        if ok.any():
            pose = object_pose_series(flat[ok])
            p[ok], rpy[ok] = pose["p_WO"], pose["rpy_WO"]
        return p.reshape(S, n, 3), rpy.reshape(S, n, 3)
