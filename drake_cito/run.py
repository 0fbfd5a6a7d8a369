"""One solve, start to finish: run the method's stages, make the result (execute the plan,
judge it: ``make_result``, no file written), write it (``result.write_result``)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_cito.contact import NoForce
from drake_cito.execute import execute
from drake_cito.interrupts import interrupts_deferred
from drake_cito.method import run_method
from drake_cito.result import clear_result_dir, write_result
from drake_cito.rollout import rollout
from drake_cito.settings import ENGINES, Settings
from drake_cito.solve import metrics
from drake_cito.task import Task

#: The paper's success criterion: final position error below this [m], measured on the
#: reported plan's rollout (the paper method's: the optimized rollout, virtual force on;
#: a physical plan's: its execution on the solving engine).
PAPER_SUCCESS_POSITION_ERROR_M = 0.10


class Progress:
    """Prints evaluation count, elapsed time, cost and violation at most every `period` s."""

    def __init__(self, label: str, period: float = 2.0, stream=None):
        import sys

        self.label, self.period = label, period
        self.stream = stream or sys.stdout
        self._last = -1e9

    def __call__(self, evaluation, elapsed, cost, violation, best):
        if elapsed - self._last >= self.period:
            self._last = elapsed
            print(f"[{self.label}] eval {evaluation:4d}  {elapsed:7.1f} s  cost {cost:11.4f}"
                  f"  best {best:11.4f}  violation {violation:.1e}", file=self.stream,
                  flush=True)


def run(*, task: Task, settings: Settings, engine: str, output: Path,
        method: str = "physical", progress: bool = True) -> dict:
    """Solves the task on the engine with the method, executes the plan in both engines
    (virtual force off) and writes the result to `output`; returns result.json.

    The solve owns `output`: every file the package writes into a result directory
    (``result.RESULT_DIR_FILES``: an earlier result, and the figures, recordings,
    robustness and comparison made of it) is removed first, so what the directory holds
    is this run's; other files stay. Ctrl-C during the method ends it with the best plan
    so far (``run_method``); from then on, while the result is made and written, a Ctrl-C
    is noted and acted on (result.json with interrupted: true) once the result is
    written; a second one abandons it.
    """
    output = Path(output)
    output.mkdir(parents=True, exist_ok=True)
    clear_result_dir(output)
    t_start = time.perf_counter()
    label = f"{task.contact_model} beta={task.beta:g} {engine}"
    out = run_method(method=method, task=task, settings=settings, engine=engine,
                     log_file=output / "solver.log", error_log=output / "error.log",
                     progress=Progress(label) if progress else None, say=progress)
    with interrupts_deferred("writing the result") as noted:
        made = make_result(out, task=task, settings=settings, engine=engine, method=method,
                           t_start=t_start, interrupted=lambda: noted["n"] > 0)
        write_result(output, task=task, settings=settings, engine=engine,
                     summary=made.summary, arrays=made.arrays)
    if noted["n"] and not made.summary["interrupted"]:  # after the result was made: it stands
        raise KeyboardInterrupt
    return {"engine": engine, **made.summary}


def task_criteria(task: Task, engine: str, execution: dict) -> dict:
    """The task's criteria on the executions (the stages' ``within_tolerances``): per
    engine the position error within success_tolerance_m in the solving engine and
    cross_engine_tolerance_m in the other, the orientation error within
    orientation_tolerance_rad in both; a non-finite execution meets none."""
    out = {}
    for name, e in execution.items():
        p_tol, o_tol = task.tolerances(name, engine)
        pos, ori = e["execution_error_m"], e["execution_orientation_error_rad"]
        out[name] = {
            "position_error_m": pos, "position_tolerance_m": p_tol,
            "position_met": bool(e["finite"] and pos <= p_tol),
            "orientation_error_rad": ori, "orientation_tolerance_rad": o_tol,
            "orientation_met": bool(e["finite"] and ori <= o_tol)}
    return out


def _discovery_block(out, plain_rollout_s: float) -> dict:
    """Discovery's solver fields (result.json "discovery")."""
    problem, sol = out.discovery.problem, out.discovery.solution
    evals = problem.stats.evaluations
    sim_s = min(plain_rollout_s * evals, problem.stats.rollout_time_s)
    return {
        "solver": sol.solver, "solver_status": sol.status, "solver_code": sol.solver_code,
        "solver_message": sol.solver_message, "success": sol.success,
        "iterations": sol.iterations, "evaluations": evals,
        "solve_time_s": sol.solve_time_s, "cost": sol.cost,
        "max_constraint_violation": sol.evaluation.violation,
        "time_share": {
            "simulation": sim_s / sol.solve_time_s,
            "derivatives": (problem.stats.rollout_time_s - sim_s) / sol.solve_time_s,
            "solver_and_python": 1 - problem.stats.rollout_time_s / sol.solve_time_s},
        "ms_per_evaluation": 1e3 * problem.stats.rollout_time_s / max(evals, 1),
        # Rollouts with sensitivities, and plain ones (DDP's line searches; 0 for SNOPT
        # and Ipopt, whose every evaluation has its derivatives).
        "derivative_passes": evals if sol.derivative_passes is None else sol.derivative_passes,
        "plain_rollouts": sol.plain_rollouts,
        "unstable_rollouts": problem.stats.unstable_rollouts,
    }


def _plan_block(out, discovery: dict) -> dict:
    """The reported plan's own numbers: discovery's block for its plan, else those of the
    search stage that made it (cost under that stage's objective)."""
    rec = out.plan_record
    if rec.name == "discovery":
        return {k: v for k, v in discovery.items() if k not in ("success", "unstable_rollouts")}
    return {"solver": "elitist_search", "solver_status": rec.status, "solver_code": None,
            "solver_message": rec.note, "iterations": rec.iterations,
            "evaluations": rec.rollouts, "solve_time_s": rec.time_s, "cost": rec.cost_after,
            "max_constraint_violation": None, "time_share": None,
            "ms_per_evaluation": 1e3 * rec.time_s / max(rec.rollouts, 1),
            "derivative_passes": 0, "plain_rollouts": rec.rollouts}


def method_success(method: str, *, solver_success: bool, task_success: bool,
                   virtual_force: bool, interrupted: bool, failed: bool) -> bool:
    """result.json's success: the reported plan meets the method's criterion (paper: the
    solver's success, converged or stalled after real progress with a feasible iterate;
    physical: a plan of its stages, virtual force off, meeting every task criterion), and
    the method ran as designed (no interrupt, no stage that raised)."""
    if interrupted or failed:
        return False
    if method == "paper":
        return bool(solver_success)
    return bool(task_success and not virtual_force)


def method_status(*, interrupted: bool, failed: list, success: bool) -> str:
    """The method's outcome: interrupted, stage_failed (a stage raised), met (the reported
    plan meets the method's criterion) or not_met."""
    if interrupted:
        return "interrupted"
    if failed:
        return "stage_failed"
    return "met" if success else "not_met"


@dataclass(frozen=True)
class Made:
    """A solve's result, made and not yet written: result.json's content without the
    version keys (summary) and trajectory.npz's arrays (``write_result``'s)."""

    summary: dict
    arrays: dict


def _reported_rollout(out):
    """The reported plan's rollout and its slack s: the paper's plan, its own optimized
    rollout (virtual force on); a physical plan, its execution on the solving engine."""
    problem, sol = out.discovery.problem, out.discovery.solution
    if out.plan.virtual_force:
        return sol.evaluation.rollout, problem.split(sol.evaluation.x)[2]
    return rollout(problem.engine, NoForce(), out.plan.u, steps_per_control=problem.spc), \
        np.zeros(0)


def make_result(out, *, task, settings, engine, method, t_start, interrupted) -> Made:
    """The result of the method's output `out` (``run_method``'s): the reported plan's
    rollout and metrics, its execution in both engines, the task's criteria, success
    and status, discovery's block and the arrays. interrupted: () -> bool, whether a
    Ctrl-C came while the result was made. Writes no file."""
    problem, sol = out.discovery.problem, out.discovery.solution
    r, s = _reported_rollout(out)
    m = metrics(problem, r)
    # Time split of discovery: a plain rollout, timed once, stands for the simulation share.
    t0 = time.perf_counter()
    rollout(problem.engine, problem.contact, *problem.split(sol.evaluation.x)[:2],
            steps_per_control=problem.spc)
    discovery = _discovery_block(out, time.perf_counter() - t0)
    # Each engine from its own settled state, as the stages judged it.
    ex = execute(task=task, settings=settings, u=out.plan.u, engines=ENGINES,
                 virtual_impulse_Ns=float(settings.time_step_s * np.nansum(r.gamma_sim)))
    criteria = task_criteria(task, engine, ex)
    task_success = all(c["position_met"] and c["orientation_met"] for c in criteria.values())
    was_interrupted = out.interrupted or interrupted()
    # The method's criterion: paper, the solver's success (converged, or stalled after
    # real progress, feasible); physical, a plan of its stages meeting every task criterion.
    failed = [{"stage": f.label or f.name, "note": f.note} for f in out.failed]
    success = method_success(method, solver_success=discovery["success"],
                             task_success=task_success, virtual_force=out.plan.virtual_force,
                             interrupted=was_interrupted, failed=bool(failed))
    summary = {
        "method": method, "contact_model": task.contact_model, "beta": task.beta,
        **_plan_block(out, discovery),
        "status": method_status(interrupted=was_interrupted, failed=failed, success=success),
        "success": success, "task_success": task_success, "task_criteria": criteria,
        "paper_success": m["position_error_m"] < PAPER_SUCCESS_POSITION_ERROR_M,
        "total_time_s": time.perf_counter() - t_start,
        "virtual_force": out.plan.virtual_force, "produced_by": out.produced_by,
        "interrupted": was_interrupted, "failed_stages": failed,
        "phi0": float(r.phi_sim[0]), **m,
        "execution": ex,
        "discovery": discovery,
        "stages": out.stages_json(),
        "final_object_position_W": [float(v) for v in r.p_WO],
        "final_object_rpy": [float(v) for v in r.rpy_WO],
        "goal_position_W": [float(v) for v in problem.p_goal],
    }
    return Made(summary=summary, arrays=_arrays(out, task, r, s))


def _arrays(out, task, r, s) -> dict:
    """trajectory.npz's arrays: the reported rollout r, its slack s, the plan and its
    decision parameter (k for VSCM, gamma for CCCM, NaN otherwise), discovery's history
    and every stage's plan."""
    problem, sol, plan = out.discovery.problem, out.discovery.solution, out.plan
    N = task.num_control_steps
    p = plan.p if plan.virtual_force else None
    k = p if (p is not None and task.contact_model == "vscm") else np.full(N, np.nan)
    gamma_param = p if (p is not None and task.contact_model == "cccm") else np.full(N, np.nan)
    hist = np.array(problem.stats.history, dtype=float).reshape(-1, 4)
    return {
        "t": r.t, "x": r.x, "q": r.x[:, :14], "v": r.x[:, 14:], "phi_sim": r.phi_sim,
        "gamma_sim": r.gamma_sim, "t_ctrl": np.arange(N + 1) * task.control_period_s,
        "x_ctrl": r.x_ctrl, "u": plan.u, "gamma": r.gamma, "phi": r.phi, "k": k,
        "gamma_decision": gamma_param, "s": s if s.size else np.full(N, np.nan),
        "v_WE": r.v_WE, "p_WE": r.p_WE,
        # Discovery's evaluations: (evaluation, elapsed s, cost, violation) each.
        "discovery_cost_history": hist,
        "u_discovery": problem.split(sol.evaluation.x)[0],
        # Each stage's plan, in the order of stage_labels.
        "stage_labels": np.array(list(out.stage_plans)),
        "stage_u": np.array(list(out.stage_plans.values())),
    }
