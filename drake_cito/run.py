"""One solve, start to finish: run the method's stages, execute the plan, write the result."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from drake_cito.contact import NoForce
from drake_cito.execute import ENGINES, execute
from drake_cito.method import run_method
from drake_cito.result import write_result
from drake_cito.rollout import rollout
from drake_cito.settings import Settings
from drake_cito.solve import metrics
from drake_cito.task import Task

#: The paper's success criterion: final position error below this, measured on the
#: optimizer's own rollout (virtual force on) [m].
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
    (virtual force off) and writes the result to `output`; returns result.json."""
    output = Path(output)
    output.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    label = f"{task.contact_model} beta={task.beta:g} {engine}"
    out = run_method(method=method, task=task, settings=settings, engine=engine,
                     log_file=output / "solver.log",
                     progress=Progress(label) if progress else None, say=progress)
    problem, sol = out.discovery.problem, out.discovery.solution
    eng = problem.engine
    plan = out.plan
    if plan.virtual_force:  # the paper's plan: its own rollout, with the virtual force
        r = sol.evaluation.rollout
        _, _, s = problem.split(sol.evaluation.x)
    else:  # a physical plan: its rollout is its execution on the solving engine
        r = rollout(eng, NoForce(), plan.u, steps_per_control=problem.spc)
        s = np.zeros(0)
    m = metrics(problem, r)
    N = task.num_control_steps
    # Time split of discovery: a plain rollout, timed once, stands for the simulation share.
    t0 = time.perf_counter()
    rollout(eng, problem.contact, *problem.split(sol.evaluation.x)[:2],
            steps_per_control=problem.spc)
    plain = time.perf_counter() - t0
    evals = problem.stats.evaluations
    sim_s = min(plain * evals, problem.stats.rollout_time_s)
    h = settings.time_step_s
    ex = execute(task=task, settings=settings, u=plan.u, x0=r.x[0], engines=ENGINES,
                 virtual_impulse_Ns=float(h * np.nansum(r.gamma_sim)))
    total = time.perf_counter() - t_start
    own = ex[engine]
    summary = {
        "method": method, "contact_model": task.contact_model, "beta": task.beta,
        "solver": sol.solver, "solver_status": sol.status, "solver_code": sol.solver_code,
        "solver_message": sol.solver_message, "success": sol.success,
        "iterations": sol.iterations, "evaluations": evals,
        # Rollouts with sensitivities, and plain ones (DDP's line searches).
        "derivative_passes": evals if sol.derivative_passes is None else sol.derivative_passes,
        "plain_rollouts": sol.plain_rollouts,
        "unstable_rollouts": problem.stats.unstable_rollouts,
        "solve_time_s": sol.solve_time_s, "total_time_s": total,
        "virtual_force": plan.virtual_force, "produced_by": out.produced_by,
        "interrupted": out.interrupted,
        "phi0": float(r.phi_sim[0]), **m, "cost": sol.cost,
        "task_success": bool(own["finite"]
                             and own["execution_error_m"] <= task.success_tolerance_m),
        "paper_success": m["position_error_m"] < PAPER_SUCCESS_POSITION_ERROR_M,
        "execution": ex,
        "stages": out.stages_json(),
        "final_object_position_W": [float(v) for v in r.p_WO],
        "final_object_rpy": [float(v) for v in r.rpy_WO],
        "goal_position_W": [float(v) for v in problem.p_goal],
        "max_constraint_violation": sol.evaluation.violation,
        "time_share": {
            "simulation": sim_s / sol.solve_time_s,
            "derivatives": (problem.stats.rollout_time_s - sim_s) / sol.solve_time_s,
            "solver_and_python": 1 - problem.stats.rollout_time_s / sol.solve_time_s},
        "ms_per_evaluation": 1e3 * problem.stats.rollout_time_s / max(evals, 1),
    }
    p = plan.p if plan.virtual_force else None
    k = p if (p is not None and task.contact_model == "vscm") else np.full(N, np.nan)
    gamma_param = p if (p is not None and task.contact_model == "cccm") else np.full(N, np.nan)
    hist = np.array(problem.stats.history, dtype=float).reshape(-1, 4)
    arrays = {
        "t": r.t, "x": r.x, "q": r.x[:, :14], "v": r.x[:, 14:], "phi_sim": r.phi_sim,
        "gamma_sim": r.gamma_sim, "t_ctrl": np.arange(N + 1) * task.control_period_s,
        "x_ctrl": r.x_ctrl, "u": plan.u, "gamma": r.gamma, "phi": r.phi, "k": k,
        "gamma_decision": gamma_param, "s": s if s.size else np.full(N, np.nan),
        "v_WE": r.v_WE, "p_WE": r.p_WE, "cost_history": hist,
        "u_discovery": problem.split(sol.evaluation.x)[0],
        # Each stage's plan, in the order of stage_labels.
        "stage_labels": np.array(list(out.stage_plans)),
        "stage_u": np.array(list(out.stage_plans.values())),
    }
    write_result(output, task=task, settings=settings, engine=engine, summary=summary,
                 arrays=arrays)
    return {"engine": engine, **summary}
