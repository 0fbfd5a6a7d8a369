"""Solving a Problem with SNOPT or Ipopt, and the paper's metrics of the solution."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.solvers import CommonSolverOption, IpoptSolver, SnoptSolver, SolverOptions

from drake_cito.program import Evaluation, Problem


#: Experiments only.
EXTRA_SNOPT_OPTIONS: dict = {}


@dataclass
class Solution:
    """The outcome of a solve."""

    solver: str
    status: str
    success: bool
    solve_time_s: float
    z: np.ndarray
    slack: np.ndarray
    evaluation: Evaluation
    cost: float


def _solver(name: str):
    solver = SnoptSolver() if name == "snopt" else IpoptSolver()
    if not solver.available() or not solver.enabled():
        other = "ipopt" if name == "snopt" else "snopt"
        raise ValueError(f"solver {name} is not available in this Drake; try --solver {other}")
    return solver


def solve(problem: Problem, *, log_file: Path | None = None) -> Solution:
    """Solves the problem from its initial guess (u = 0)."""
    cfg = problem.settings.solver
    solver = _solver(cfg.solver)
    options = SolverOptions()
    sid = solver.solver_id()
    if cfg.solver == "snopt":
        options.SetOption(sid, "Major iterations limit", int(cfg.max_iterations))
        options.SetOption(sid, "Major optimality tolerance", cfg.optimality_tolerance)
        options.SetOption(sid, "Major feasibility tolerance", cfg.feasibility_tolerance)
        options.SetOption(sid, "Iterations limit", 100000)
        for key, value in EXTRA_SNOPT_OPTIONS.items():
            options.SetOption(sid, key, value)
        if cfg.time_limit_s > 0:
            options.SetOption(sid, "Time limit", cfg.time_limit_s)
    else:
        options.SetOption(sid, "max_iter", int(cfg.max_iterations))
        options.SetOption(sid, "tol", cfg.optimality_tolerance)
        options.SetOption(sid, "constr_viol_tol", cfg.feasibility_tolerance)
        options.SetOption(sid, "hessian_approximation", "limited-memory")
        options.SetOption(sid, "print_level", 5)
        if cfg.time_limit_s > 0:
            options.SetOption(sid, "max_wall_time", cfg.time_limit_s)
    if log_file is not None:
        options.SetOption(CommonSolverOption.kPrintFileName, str(log_file))
    t0 = time.perf_counter()
    status = "interrupted"
    try:
        result = solver.Solve(problem.prog, problem.initial_guess, options)
        status = result.get_solution_result().name
        success = result.is_success()
        x = result.GetSolution(problem.all_vars)
    except KeyboardInterrupt:
        success = False
        best = problem.best or problem.evaluate(problem.initial_guess[:problem.nz])
        x = np.concatenate([best.z, np.zeros(problem.ns)])
    elapsed = time.perf_counter() - t0
    z, slack = x[:problem.nz], x[problem.nz:]
    ev = problem.evaluate(z)
    cost = ev.cost + problem.w.w5 * float(np.sum(slack ** 2))
    return Solution(solver=cfg.solver, status=status, success=bool(success),
                    solve_time_s=elapsed, z=z, slack=slack, evaluation=ev, cost=cost)


def metrics(problem: Problem, sol: Solution) -> dict:
    """The paper's metrics: physical inaccuracy [N s], final position [m] and orientation
    [rad] errors of the cube."""
    r = sol.evaluation.rollout
    return {
        "physical_inaccuracy_Ns": float(problem.task.control_period_s * np.sum(r.gamma)),
        "position_error_m": float(np.linalg.norm(r.p_WO - problem.p_goal)),
        "orientation_error_rad": float(np.linalg.norm(r.rpy_WO)),
    }
