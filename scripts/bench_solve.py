"""Solve-time benchmark, measured in one run, one solve at a time.

--method paper: the paper's nine cases (three models x three beta) per engine: solve
time, iterations, evaluations, ms per evaluation and the split simulation /
derivatives / solver, the optimizer's position error and the execution error.
--method physical: VSCM at beta = 5, 6, 7 per engine with the physical method: the
total time and each stage's, and the execution errors in both engines.
--settings FILE compares an option (default: the defaults).
--solvers snopt ddp solves each case with each solver in turn (DDP takes no CCCM:
with it, SCM and VSCM only). Prints the median total and solve times per engine and
solver (the solve: the discovery program's solve, without building the engines, the
later stages, the replays and writing the results), the Drake / MuJoCo ratio of the
totals and each solver's median solve time over the first's; --json FILE writes
{method: {engine: {solver: {"median_s": ..., "median_solve_s": ..., "cases": [...]}}}}
(merged into FILE if it holds the other method already).
"""

import drake_cito  # noqa: F401, I001  (first: it limits BLAS threads before numpy loads)

import argparse
import dataclasses
import json
import statistics
import tempfile
from pathlib import Path

from drake_cito.reproduce import BETAS, MODELS, tables
from drake_cito.result import write_text
from drake_cito.run import run
from drake_cito.settings import SOLVERS, load_settings
from drake_cito.task import Task


def _stage_times(stages: list) -> dict:
    """Seconds per stage name, summed over the starts."""
    out = {}
    for s in stages:
        out[s["name"]] = out.get(s["name"], 0.0) + s["time_s"]
    return out


def _case_row(r: dict) -> dict:
    ex, d = r["execution"], r["discovery"]
    return {
        "contact_model": r["contact_model"], "beta": r["beta"], "method": r["method"],
        "total_time_s": r["total_time_s"], "solve_time_s": d["solve_time_s"],
        "stage_time_s": _stage_times(r["stages"]),
        "evaluations": d["evaluations"], "ms_per_evaluation": d["ms_per_evaluation"],
        "iterations": d["iterations"], "derivative_passes": d["derivative_passes"],
        "plain_rollouts": d["plain_rollouts"], "cost": d["cost"],
        "solver_status": d["solver_status"], "paper_success": r["paper_success"],
        "time_share": d["time_share"], "position_error_m": r["position_error_m"],
        "task_success": r["task_success"], "success": r["success"], "status": r["status"],
        "execution_error_m": {e: v["execution_error_m"] for e, v in ex.items()},
        "execution_orientation_error_rad": {
            e: v["execution_orientation_error_rad"] for e, v in ex.items()},
        "first_contact_time_s": {e: v["first_contact_time_s"] for e, v in ex.items()},
        "cube_moved_time_s": {e: v["cube_moved_time_s"] for e, v in ex.items()},
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--method", choices=("paper", "physical"), default="paper")
    parser.add_argument("--engines", nargs="+", default=["mujoco", "drake"])
    parser.add_argument("--betas", nargs="+", type=float, default=list(BETAS))
    parser.add_argument("--solver", choices=SOLVERS, default=None,
                        help="the solver (default: the settings')")
    parser.add_argument("--solvers", nargs="+", choices=SOLVERS, default=None,
                        help="several solvers side by side, each case solved by each in turn")
    parser.add_argument("--output", default=None, help="keep the results here")
    parser.add_argument("--json", default=None, help="write the figures to this JSON file")
    parser.add_argument("--settings", default=None,
                        help="a settings YAML file (as for drake-cito --settings)")
    args = parser.parse_args()
    settings = load_settings(args.settings)
    solvers = args.solvers or [args.solver or settings.solver.solver]
    out = Path(args.output or tempfile.mkdtemp(prefix="bench_solve_"))
    models = MODELS if args.method == "paper" else ("vscm",)
    if "ddp" in solvers:  # DDP takes no CCCM: the same cases for every solver
        models = tuple(m for m in models if m != "cccm")
    report = {}
    for engine in args.engines:
        res = {s: {} for s in solvers}
        for beta in args.betas:
            for model in models:
                task = dataclasses.replace(Task(), beta=beta, contact_model=model)
                for solver in solvers:  # interleaved: a change of load hits each alike
                    cfg = dataclasses.replace(settings, solver=dataclasses.replace(
                        settings.solver, solver=solver))
                    res[solver][(model, beta)] = run(
                        task=task, settings=cfg, engine=engine, method=args.method,
                        output=out / engine / solver / f"{model}_beta{beta:g}",
                        progress=False)
        report[engine] = {}
        for solver in solvers:
            report[engine][solver] = _summary(res[solver], engine, solver, args, out)
    for solver in solvers:
        if {"drake", "mujoco"} <= set(report):
            d, m = report["drake"][solver], report["mujoco"][solver]
            print(f"\n{solver}: median time Drake / MuJoCo: {d['median_s'] / m['median_s']:.2f}")
    for engine, by_solver in report.items():
        first = by_solver[solvers[0]]["median_solve_s"]
        for solver in solvers[1:]:
            print(f"{engine}: median solve time {solver} / {solvers[0]}: "
                  f"{by_solver[solver]['median_solve_s'] / first:.2f}")
    if args.json:
        path = Path(args.json)
        data = json.loads(path.read_text()) if path.is_file() else {}
        data[args.method] = report
        write_text(path, json.dumps(data, indent=2) + "\n")
    print(f"results in {out}")


def _summary(res: dict, engine: str, solver: str, args, out: Path) -> dict:
    """Prints one engine's and solver's cases; their medians and rows."""
    print(f"\n{engine}, {solver}, {args.method} method: case, total s, stages s, evaluations, "
          "derivative passes, plain rollouts, ms/eval, sim/deriv/solver %, cost, optimizer "
          "error m, execution error m (drake, mujoco), orientation rad (drake, mujoco), "
          "first contact s")
    for (model, beta), r in res.items():
        row = _case_row(r)
        sh = row["time_share"]
        ex, ori = row["execution_error_m"], row["execution_orientation_error_rad"]
        stages = " ".join(f"{n}={t:.1f}" for n, t in row["stage_time_s"].items())
        print(f"  {model} beta={beta:g}: {r['total_time_s']:6.1f} [{stages}] "
              f"{row['evaluations']:4d} {row['derivative_passes']:4d} {row['plain_rollouts']:4d} "
              f"{row['ms_per_evaluation']:6.1f} "
              f"{100 * sh['simulation']:4.0f}/{100 * sh['derivatives']:3.0f}/"
              f"{100 * sh['solver_and_python']:3.0f}  {row['cost']:.5g}  "
              f"{r['position_error_m']:.4f}  "
              f"{ex['drake']:.4f} {ex['mujoco']:.4f}  {ori['drake']:.3f} {ori['mujoco']:.3f}"
              f"  {row['first_contact_time_s']}")
    if args.method == "paper" and set(args.betas) == set(BETAS) and len(res) == 9:
        md, table_csv = tables(res, engine)
        write_text(out / engine / solver / "table.md", md)
        write_text(out / engine / solver / "table.csv", table_csv)
    median = statistics.median(r["total_time_s"] for r in res.values())
    median_solve = statistics.median(r["discovery"]["solve_time_s"] for r in res.values())
    print(f"  median total time: {median:.1f} s; median solve time: {median_solve:.1f} s")
    return {"median_s": median, "median_solve_s": median_solve,
            "cases": [_case_row(r) for r in res.values()]}


if __name__ == "__main__":
    main()
