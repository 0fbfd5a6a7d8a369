"""Discovery: the paper's program from zero torques (``program.py``, ``solve.py``)."""

from __future__ import annotations

import numpy as np

from drake_cito.program import Problem
from drake_cito.stages.base import Plan, Stage, StageContext, StageRecord


class Discovery(Stage):
    """Solves the task's contact-model program; the contact model finds the push.

    After run(), ``problem`` and ``solution`` hold the program and its outcome
    (the paper's metrics come from them).
    """

    name = "discovery"

    def __init__(self, *, log_file=None, progress=None, engine: str | None = None,
                 solver: str | None = None, name: str = "discovery"):
        """engine, solver: another engine or solver than the solve's (an alternative
        discovery, a different starting plan for the physical stages)."""
        self.log_file, self._progress = log_file, progress
        self.engine_name, self.solver, self.name = engine, solver, name
        self.problem = self.solution = None

    def run(self, plan: Plan | None, ctx: StageContext) -> tuple[Plan, StageRecord]:
        """Always from the paper's initial guess (u = 0): `plan` is not used."""
        import dataclasses

        from drake_cito.solve import solve

        engine_name = self.engine_name or ctx.engine_name
        pool = ctx.pool() if engine_name == ctx.engine_name else None
        if pool is not None:  # the workers start while this process builds its engine
            pool.start(engine_name)
        engine = ctx.engine(engine_name)
        settings = ctx.settings
        if self.solver is not None:
            settings = dataclasses.replace(settings, solver=dataclasses.replace(
                settings.solver, solver=self.solver))
        self.problem = Problem(ctx.task, settings, engine, progress=self._progress,
                               pool=pool)
        if pool is not None:  # the solve time is the solver's, not the workers' start
            pool.wait_started()
        self.solution = sol = solve(self.problem, log_file=self.log_file)
        u, p, _ = self.problem.split(sol.evaluation.x)
        r = sol.evaluation.rollout
        record = StageRecord(
            name=self.name, status=sol.status, label=self.name, time_s=sol.solve_time_s,
            rollouts=self.problem.stats.evaluations, iterations=sol.iterations,
            engines=[engine_name],
            cost_before=float(self.problem.stats.history[0][2]), cost_after=sol.cost,
            position_error_m={engine_name: float(np.linalg.norm(
                r.p_WO - self.problem.p_goal))},
            orientation_error_rad={engine_name: ctx.task.orientation_residual_rad(r.rpy_WO)},
            note=f"with the virtual force (the optimizer's rollout), {settings.solver.solver}")
        return Plan(u=u.copy(), p=None if p is None else p.copy(), virtual_force=True), record
