"""Solving a Problem with SNOPT or Ipopt; the paper's metrics of the solution."""

from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np
from pydrake.solvers import CommonSolverOption, IpoptSolver, SnoptSolver, SolverOptions

from drake_cito.interrupts import interrupts_deferred
from drake_cito.program import Evaluation, Problem, StopSolve
from drake_cito.solvers.base import (  # noqa: F401  (importable from here, as before)
    PROGRESS_FRACTION,
    STATUSES,
    SUCCESS_STATUSES,
    Solution,
    check_solver_takes,
    succeeded,
)
from drake_cito.solvers.program_ddp import solve_ddp
from drake_cito.solvers.program_ddp import stopping_rule as ddp_stopping_rule

# SNOPT's exit information codes (SNOPT 7 manual, section 8.6), by outcome.
_SNOPT_CODES = {1: "converged", 2: "converged", 31: "iteration_limit", 32: "iteration_limit",
                34: "time_limit", 41: "numerical_error", 42: "numerical_error",
                43: "numerical_error", 44: "numerical_error", 45: "numerical_error",
                3: "numerical_error", 61: "numerical_error", 62: "numerical_error",
                63: "numerical_error", 71: "interrupted", 72: "interrupted",
                73: "interrupted", 74: "interrupted"}
# Ipopt's SolverReturn (IpAlgTypes.hpp, Ipopt 3.14), numbered as Drake's IpoptSolverReturn
# and reported in IpoptSolverDetails.status: (the solver's own wording, as
# IpoptSolverDetails.ConvertStatusToString gives it, our outcome), indexed by the code.
# An acceptable point counts as converged, as Drake's kSolutionFound does; a tiny step
# is SNOPT's info 3 ("accuracy could not be achieved"), a numerical error.
_IPOPT_RETURNS = (
    ("Success", "converged"),                       # 0 SUCCESS
    ("Max iteration exceeded", "iteration_limit"),  # 1 MAXITER_EXCEEDED
    ("CPU time exceeded", "time_limit"),            # 2 CPUTIME_EXCEEDED
    ("Wall time exceeded", "time_limit"),           # 3 WALLTIME_EXCEEDED
    ("Stop at tiny step", "numerical_error"),       # 4 STOP_AT_TINY_STEP
    ("Stop at acceptable point", "converged"),      # 5 STOP_AT_ACCEPTABLE_POINT
    ("Local infeasibility", "failed"),              # 6 LOCAL_INFEASIBILITY
    ("User requested stop", "interrupted"),         # 7 USER_REQUESTED_STOP
    ("Feasible point found", "failed"),             # 8 FEASIBLE_POINT_FOUND (square problems)
    ("Divergent iterates", "numerical_error"),      # 9 DIVERGING_ITERATES
    ("Restoration failure", "numerical_error"),     # 10 RESTORATION_FAILURE
    ("Error in step computation", "numerical_error"),  # 11 ERROR_IN_STEP_COMPUTATION
    ("Invalid number detected", "numerical_error"),    # 12 INVALID_NUMBER_DETECTED
    ("Too few degrees of freedom", "failed"),       # 13 TOO_FEW_DEGREES_OF_FREEDOM
    ("Invalid option", "failed"),                   # 14 INVALID_OPTION
    ("Out of memory", "failed"),                    # 15 OUT_OF_MEMORY
    ("Internal error", "failed"),                   # 16 INTERNAL_ERROR
    ("Unassigned", "failed"),                       # 17 UNASSIGNED
)
_IPOPT_CODES = {code: outcome for code, (_, outcome) in enumerate(_IPOPT_RETURNS)}


def classify(solver: str, code: int) -> str:
    """The outcome (one of STATUSES) of a solver's own exit code."""
    table = _SNOPT_CODES if solver == "snopt" else _IPOPT_CODES
    return table.get(int(code), "failed")


def stopping_rule(cfg) -> str:
    """How a solve with the SolverSettings cfg stops, in words, from the values the solve
    uses (a benchmark states it beside its times): the solver's own tests, our stall
    rule (``Problem.check_stall``), what max_iterations counts, and when a stall counts
    as a success (``succeeded``)."""
    if cfg.solver == "ddp":
        rule = ddp_stopping_rule(cfg)
    else:
        own = "major optimality tolerance" if cfg.solver == "snopt" else "tol"
        counted = "major iterations" if cfg.solver == "snopt" else "iterations"
        stall = (f"stalled when the best cost gains less than {cfg.stall_tolerance:g} x "
                 f"max(best, 1) over {cfg.stall_evaluations} evaluations (a longer window "
                 f"until the cost is at most {PROGRESS_FRACTION:g} of the start's)"
                 if cfg.stall_evaluations > 0 else "no stall rule")
        rule = (f"{cfg.solver}: converged by its own test ({own} "
                f"{cfg.optimality_tolerance:g}, feasibility {cfg.feasibility_tolerance:g}); "
                f"{stall}; max_iterations ({cfg.max_iterations}) counts its {counted}, each "
                f"of one or more evaluations with their derivatives")
    return (f"{rule}; a stall is a success only once the cost is at most "
            f"{PROGRESS_FRACTION:g} of the start's")


def make_solver(name: str):
    """The solver called name; ValueError naming the other one if it is unavailable.
    None for ddp (ours, ``solvers/``)."""
    if name == "ddp":
        return None
    if name not in ("snopt", "ipopt"):
        raise ValueError(f"solver must be snopt, ipopt or ddp, got {name!r}")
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
        options.SetOption(sid, "Linesearch tolerance", float(cfg.snopt_linesearch_tolerance))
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


def _choose(problem: Problem, x: np.ndarray | None, initial: Evaluation) -> Evaluation:
    """The iterate to report.

    The best feasible iterate seen (the initial guess included, so a solve never
    returns a plan worse than a feasible one it was given), or the solver's final
    one if it is feasible and no worse. When no iterate was feasible, the solver's
    final one (its violation is reported), or the initial guess if there is none.
    """
    tol = problem.settings.solver.feasibility_tolerance
    best = problem.best
    final = problem.evaluate(x) if x is not None else None
    if final is not None and np.isfinite(final.cost) and final.violation <= tol and (
            best is None or final.cost <= best.cost):
        return final
    if best is not None:
        return best
    if final is not None and np.isfinite(final.cost):
        return final
    return initial


def solve(problem: Problem, *, log_file: Path | None = None) -> Solution:
    """Solves from the program's initial guess (u = 0 and the model's p, s).

    Ends early, keeping the best feasible iterate, when the cost stalls
    (SolverSettings.stall_*) or on Ctrl-C (status "interrupted").
    """
    cfg = problem.settings.solver
    if cfg.solver == "ddp":
        return solve_ddp(problem, log_file=log_file)
    solver = make_solver(cfg.solver)
    # The solver writes its print file as it goes: into a temporary name beside the
    # log, renamed into place at the end, so log_file is never half-written.
    tmp_log = None
    if log_file is not None:
        log_file = Path(log_file)
        tmp_log = log_file.with_name(f".{log_file.name}.tmp")
        tmp_log.unlink(missing_ok=True)  # SNOPT appends to its print file
    options = _options(problem, solver, tmp_log)
    t0 = time.perf_counter()
    initial = None
    status, code, message, x = "interrupted", None, "", None
    try:
        initial = problem.evaluate(problem.initial_guess)
        result = solver.Solve(problem.prog, problem.initial_guess, options)
        details = result.get_solver_details()
        if cfg.solver == "snopt":
            code = int(details.info)
            message = f"{result.get_solution_result().name} (SNOPT info {code})"
        else:
            code = int(details.status)
            message = details.ConvertStatusToString()
        status = classify(cfg.solver, code)
        x = result.GetSolution(problem.variables)
    except StopSolve:  # Ipopt passes the callback's exception through as it is
        status, message = "stalled", "stall rule"
    except KeyboardInterrupt:
        status, message = "interrupted", "KeyboardInterrupt"
    except RuntimeError as e:  # SNOPT wraps it in a RuntimeError
        if "StopSolve" in str(e):
            status, message = "stalled", "stall rule"
        elif "KeyboardInterrupt" in str(e):
            status, message = "interrupted", "KeyboardInterrupt"
        else:
            raise
    elapsed = time.perf_counter() - t0
    if initial is None:  # interrupted within the initial guess's evaluation
        if problem.best is None:  # no iterate at all
            raise KeyboardInterrupt
        initial = problem.best
    # A Ctrl-C from here on is noted: the solve's outcome is made whole first.
    with interrupts_deferred("finishing the solve") as noted:
        if tmp_log is not None and tmp_log.exists():
            tmp_log.replace(log_file)
        ev = _choose(problem, x, initial)
        if not np.isfinite(ev.cost) and status in SUCCESS_STATUSES:
            status = "numerical_error"
        if noted["n"]:
            status, message = "interrupted", message or "KeyboardInterrupt"
        success = succeeded(status, cost=ev.cost, violation=ev.violation,
                            initial_cost=initial.cost, tolerance=cfg.feasibility_tolerance)
        iterations = _iterations(cfg.solver, log_file)
    return Solution(solver=cfg.solver, status=status, solver_code=code,
                    solver_message=message, success=success, solve_time_s=elapsed,
                    iterations=iterations, evaluation=ev)


def metrics(problem: Problem, r) -> dict:
    """The paper's metrics of a rollout r.

    physical_inaccuracy_Ns: the impulse of the virtual force acting from a distance,
    h sum_k gamma_k over the simulation steps k whose start state has the arm apart
    from the cube (no real robot-cube contact) [N s]; the paper writes it
    t_c sum_l gamma_l over control steps. position_error_m: the cube centre's final
    distance to the goal [m]; orientation_error_rad: the norm of its final
    orientation error (``Task.orientation_error_rad``) [rad].
    """
    engine, h = problem.engine, problem.engine.time_step
    apart = np.array([np.all(np.isfinite(x)) and not engine.robot_touches_cube(
        engine.from_canonical(x)) for x in r.x[:-1]])
    gamma = np.nan_to_num(np.asarray(r.gamma_sim, dtype=float), nan=0.0)
    return {
        "physical_inaccuracy_Ns": float(h * np.sum(gamma * apart)),
        "position_error_m": float(np.linalg.norm(r.p_WO - problem.p_goal)),
        "orientation_error_rad": problem.task.orientation_error_rad(r.rpy_WO),
    }
