"""One solve, start to finish: build the engine and program, solve, write the result."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from drake_cito.engines import make_engine
from drake_cito.program import Problem
from drake_cito.result import write_result
from drake_cito.rollout import rollout
from drake_cito.settings import Settings
from drake_cito.solve import metrics, solve
from drake_cito.task import Task

#: A push "succeeds" in the paper's sense below this final position error [m].
SUCCESS_POSITION_ERROR_M = 0.10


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
        progress: bool = True) -> dict:
    """Solves the task on the engine and writes the result to `output`; returns result.json."""
    output = Path(output)
    output.mkdir(parents=True, exist_ok=True)
    eng = make_engine(engine, task, settings)
    label = f"{task.contact_model} beta={task.beta:g} {engine}"
    problem = Problem(task, settings, eng, progress=Progress(label) if progress else None)
    log = output / "solver.log"
    sol = solve(problem, log_file=log)
    ev = sol.evaluation
    r = ev.rollout
    m = metrics(problem, ev)
    u, p, s = problem.split(ev.x)
    N = task.num_control_steps
    # Time split: a plain rollout, timed once, stands for the simulation share.
    t0 = time.perf_counter()
    rollout(eng, problem.contact, u, p, steps_per_control=problem.spc)
    plain = time.perf_counter() - t0
    evals = problem.stats.evaluations
    sim_s = min(plain * evals, problem.stats.rollout_time_s)
    summary = {
        "contact_model": task.contact_model, "beta": task.beta, "solver": sol.solver,
        "solver_status": sol.status, "solver_code": sol.solver_code,
        "solver_message": sol.solver_message, "success": sol.success,
        "iterations": sol.iterations, "unstable_rollouts": problem.stats.unstable_rollouts,
        "evaluations": evals, "solve_time_s": sol.solve_time_s,
        "phi0": float(r.phi_sim[0]), **m, "cost": sol.cost,
        "task_success": m["position_error_m"] < SUCCESS_POSITION_ERROR_M,
        "final_object_position_W": [float(v) for v in r.p_WO],
        "final_object_rpy": [float(v) for v in r.rpy_WO],
        "goal_position_W": [float(v) for v in problem.p_goal],
        "max_constraint_violation": ev.violation,
        "time_share": {
            "simulation": sim_s / sol.solve_time_s,
            "derivatives": (problem.stats.rollout_time_s - sim_s) / sol.solve_time_s,
            "solver_and_python": 1 - problem.stats.rollout_time_s / sol.solve_time_s},
        "ms_per_evaluation": 1e3 * problem.stats.rollout_time_s / max(evals, 1),
    }
    k = p if task.contact_model == "vscm" else np.full(N, np.nan)
    gamma_param = p if task.contact_model == "cccm" else np.full(N, np.nan)
    hist = np.array(problem.stats.history, dtype=float).reshape(-1, 4)
    arrays = {
        "t": r.t, "x": r.x, "q": r.x[:, :14], "v": r.x[:, 14:], "phi_sim": r.phi_sim,
        "gamma_sim": r.gamma_sim, "t_ctrl": np.arange(N + 1) * task.control_period_s,
        "x_ctrl": r.x_ctrl, "u": u, "gamma": r.gamma, "phi": r.phi, "k": k,
        "gamma_decision": gamma_param, "s": s if s.size else np.full(N, np.nan),
        "v_WE": r.v_WE, "p_WE": r.p_WE, "cost_history": hist,
    }
    write_result(output, task=task, settings=settings, engine=engine, summary=summary,
                 arrays=arrays)
    return {"engine": engine, **summary}
