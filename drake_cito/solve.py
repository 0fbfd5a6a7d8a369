"""Solving a Problem with SNOPT or Ipopt; the paper's metrics of the solution."""

from __future__ import annotations

import re
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.solvers import CommonSolverOption, IpoptSolver, SnoptSolver, SolverOptions

from drake_cito.program import Evaluation, Problem, StopSolve


@dataclass
class Solution:
    """The outcome of a solve: the chosen iterate and how the solver ended."""

    solver: str
    status: str          # the solver's result, "stalled" or "interrupted"
    success: bool        # the solver ran to its end (converged, stalled, at a limit or
                         # stuck) and the reported iterate is feasible
    solve_time_s: float  # wall-clock of the solve [s]
    iterations: int      # major iterations (SNOPT) or iterations (Ipopt); -1 if unknown
    evaluation: Evaluation

    @property
    def cost(self) -> float:
        return self.evaluation.cost


def make_solver(name: str):
    """The solver called name; ValueError naming the other one if it is unavailable."""
    if name not in ("snopt", "ipopt"):
        raise ValueError(f"solver must be snopt or ipopt, got {name!r}")
    solver = SnoptSolver() if name == "snopt" else IpoptSolver()
    if not (solver.available() and solver.enabled()):
        other = "ipopt" if name == "snopt" else "snopt"
        raise ValueError(f"solver {name} is not available in this Drake build; "
                         f"use --solver {other}")
    return solver


def _options(problem: Problem, solver, log_file: Path | None) -> SolverOptions:
    cfg = problem.settings.solver
    options = SolverOptions()
    sid = solver.solver_id()
    if cfg.solver == "snopt":
        options.SetOption(sid, "Major iterations limit", int(cfg.max_iterations))
        options.SetOption(sid, "Major optimality tolerance", cfg.optimality_tolerance)
        options.SetOption(sid, "Major feasibility tolerance", cfg.feasibility_tolerance)
        options.SetOption(sid, "Iterations limit", 100000)
        if cfg.snopt_hessian_full_memory:
            options.SetOption(sid, "Hessian full memory", 1)
        if cfg.time_limit_s > 0:
            options.SetOption(sid, "Time limit", float(cfg.time_limit_s))
    else:
        options.SetOption(sid, "max_iter", int(cfg.max_iterations))
        options.SetOption(sid, "tol", cfg.optimality_tolerance)
        options.SetOption(sid, "constr_viol_tol", cfg.feasibility_tolerance)
        options.SetOption(sid, "hessian_approximation", "limited-memory")
        options.SetOption(sid, "print_level", 0)  # the console shows our progress lines
        options.SetOption(sid, "file_print_level", 5)
        if cfg.time_limit_s > 0:
            options.SetOption(sid, "max_wall_time", float(cfg.time_limit_s))
    if log_file is not None:
        options.SetOption(CommonSolverOption.kPrintFileName, str(log_file))
    return options


def _iterations(name: str, log_file: Path | None) -> int:
    if log_file is None or not Path(log_file).is_file():
        return -1
    text = Path(log_file).read_text(errors="replace")
    pattern = (r"No\. of major iterations\s+(\d+)" if name == "snopt"
               else r"Number of Iterations\.+:\s*(\d+)")
    found = re.findall(pattern, text)
    if found:
        return int(found[-1])
    if name == "snopt":  # stopped early: count the major-iteration rows printed so far
        rows = re.findall(r"^\s+\d+\s+(\d+)\s+\d+", text, flags=re.M)
        return int(rows[-1]) if rows else -1
    rows = re.findall(r"^\s*(\d+)r?\s+[-+0-9.e]+\s+[-+0-9.e]+", text, flags=re.M)
    return int(rows[-1]) if rows else -1


def _choose(problem: Problem, x: np.ndarray | None) -> Evaluation:
    """The iterate to report: the solver's final one if it is feasible and no worse than
    the best feasible iterate seen; the best feasible one otherwise; and the solver's
    final one, infeasible as it is (its violation is reported), when no feasible iterate
    improved on the initial guess."""
    tol = problem.settings.solver.feasibility_tolerance
    initial = problem.stats.history[0][2] if problem.stats.history else np.inf
    best = problem.best
    final = problem.evaluate(x) if x is not None else None
    if final is not None and np.isfinite(final.cost):
        if final.violation <= tol and (best is None or final.cost <= best.cost):
            return final
        if best is None or best.cost >= initial:
            return final
    if best is not None:
        return best
    return problem.evaluate(problem.initial_guess)


def solve(problem: Problem, *, log_file: Path | None = None) -> Solution:
    """Solves from the program's initial guess (u = 0 and the model's p, s).

    Ends early, keeping the best feasible iterate, when the cost stalls
    (SolverSettings.stall_*) or on Ctrl-C (status "interrupted").
    """
    cfg = problem.settings.solver
    solver = make_solver(cfg.solver)
    options = _options(problem, solver, log_file)
    if log_file is not None and Path(log_file).exists():
        Path(log_file).unlink()  # SNOPT appends to its print file
    t0 = time.perf_counter()
    status, success, x = "interrupted", False, None
    try:
        result = solver.Solve(problem.prog, problem.initial_guess, options)
        status = result.get_solution_result().name
        success = bool(result.is_success())
        if cfg.solver == "snopt":
            status = f"{status} (SNOPT info {int(result.get_solver_details().info)})"
        x = result.GetSolution(problem.variables)
        success = True
    except StopSolve:  # Ipopt passes the callback's exception through as it is
        status, success = "stalled", True
    except KeyboardInterrupt:
        status = "interrupted"
    except RuntimeError as e:  # SNOPT wraps it in a RuntimeError
        if "StopSolve" in str(e):
            status, success = "stalled", True
        elif "KeyboardInterrupt" in str(e):
            status = "interrupted"
        else:
            raise
    elapsed = time.perf_counter() - t0
    ev = _choose(problem, x)
    success = success and ev.violation <= cfg.feasibility_tolerance
    return Solution(solver=cfg.solver, status=status, success=success, solve_time_s=elapsed,
                    iterations=_iterations(cfg.solver, log_file), evaluation=ev)


def metrics(problem: Problem, evaluation: Evaluation) -> dict:
    """The paper's metrics: physical inaccuracy t_c sum_l gamma_l [N s], the final
    position error of the cube's centre [m] and its orientation error [rad]."""
    r = evaluation.rollout
    return {
        "physical_inaccuracy_Ns": float(problem.task.control_period_s * np.sum(r.gamma)),
        "position_error_m": float(np.linalg.norm(r.p_WO - problem.p_goal)),
        "orientation_error_rad": float(np.linalg.norm(r.rpy_WO)),
    }
