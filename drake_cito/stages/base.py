"""What every stage takes and gives: a plan in, a plan and a record out."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from drake_cito.engines import make_engine


@dataclass
class Plan:
    """Controls and, while a contact model still acts, its parameters.

    u: (N, 7) torques [N m] on top of C_hat; p: (N,) the contact model's
    parameter (k or gamma) or None; virtual_force: whether lambda_c acts in
    this plan (False: the plan is meant to be executed as it is).
    """

    u: np.ndarray
    p: np.ndarray | None = None
    virtual_force: bool = True


@dataclass
class StageRecord:
    """One stage's log entry (result.json "stages")."""

    name: str
    status: str            # converged, stalled, target_met, iteration_limit, interrupted,
                           # failed, skipped (discovery: any of solve.STATUSES)
    label: str = ""        # the name produced_by uses: "discovery", "polish[1]", ...
    time_s: float = 0.0    # wall-clock [s]
    rollouts: int = 0      # rollouts (or cost evaluations) it ran
    iterations: int = 0    # its solver's or search's iterations (-1: unknown)
    engines: list = field(default_factory=list)  # the engines its cost used
    cost_before: float = float("nan")  # its own objective at the plan it was given
    cost_after: float = float("nan")   # and at the plan it returned
    # Execution errors of the plan it returned, per engine of its cost [m]
    position_error_m: dict = field(default_factory=dict)
    orientation_error_rad: dict = field(default_factory=dict)
    note: str = ""
    # Whether the stage raised (an error, not a solver's own "failed" outcome): its plan
    # was left out and the method's status is stage_failed.
    raised: bool = False
    start: int | None = None  # which start (sampler seed) of the physical method, if any
    # For a start's last stage: its plan executed in both engines (cost, errors)
    assessment: dict = field(default_factory=dict)
    # A stage scored on perturbed scenes (stages/scenes.py): their count and seed, and
    # per engine the plan it returned executed open loop in them: the share within the
    # task's tolerances, the median and worst position error [m]
    scenes: dict = field(default_factory=dict)


class StageContext:
    """The task, settings and engines shared by the stages of one solve.

    Engines are built on first use and kept (a Drake engine takes about a second).
    """

    def __init__(self, *, task, settings, engine: str, progress: bool = True):
        self.task, self.settings, self.engine_name = task, settings, engine
        self.progress = progress
        self._engines = {}
        self._pool = None

    def engine(self, name: str):
        if name not in self._engines:
            self._engines[name] = make_engine(name, self.task, self.settings)
        return self._engines[name]

    def pool(self):
        """The worker pool for batches of rollouts, or None (Settings.workers = 1, or one
        core). Started on first use; close() ends it."""
        from drake_cito.stages.pool import RolloutPool, available_cores

        workers = self.settings.workers or available_cores()
        if workers < 2:
            return None
        if self._pool is None:
            self._pool = RolloutPool(self.task, self.settings, workers)
        return self._pool

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    def say(self, text: str) -> None:
        if self.progress:
            print(text, flush=True)

    def warn(self, text: str) -> None:
        """A line on stderr, whatever `progress` says (a failed stage, an interrupt)."""
        import sys

        print(f"drake-cito: {text}", file=sys.stderr, flush=True)


class Stage(ABC):
    """One optimization stage."""

    #: Its name in logs and result.json.
    name: str = ""

    @abstractmethod
    def run(self, plan: Plan, ctx: StageContext) -> tuple[Plan, StageRecord]:
        """Improves the plan; never returns one worse under its own objective.

        KeyboardInterrupt inside a stage ends it with status "interrupted" and the
        best plan it had; the caller decides whether to go on.
        """
