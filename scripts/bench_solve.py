"""Solve-time benchmark, measured in one run, one solve at a time.

--method paper: the paper's nine cases (three models x three beta) per engine: solve
time, iterations, evaluations, ms per evaluation and the split simulation /
derivatives / solver, the optimizer's position error and the execution error.
--method physical: VSCM at beta = 5, 6, 7 per engine with the physical method: the
total time and each stage's, and the execution errors in both engines.
--settings FILE compares an option (default: the defaults).
Prints the median total and solve times per engine (the solve: the discovery
program's SNOPT or Ipopt solve, without building the engines, the later stages, the
replays and writing the results) and the Drake / MuJoCo ratio of the totals; --json
FILE writes {method: {engine: {"median_s": ..., "median_solve_s": ..., "cases":
[...]}}} (merged into FILE if it holds the other method already).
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
from drake_cito.settings import load_settings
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
    parser.add_argument("--output", default=None, help="keep the results here")
    parser.add_argument("--json", default=None, help="write the figures to this JSON file")
    parser.add_argument("--settings", default=None,
                        help="a settings YAML file (as for drake-cito --settings)")
    args = parser.parse_args()
    settings = load_settings(args.settings)
    out = Path(args.output or tempfile.mkdtemp(prefix="bench_solve_"))
    models = MODELS if args.method == "paper" else ("vscm",)
    report = {}
    for engine in args.engines:
        res = {}
        for beta in args.betas:
            for model in models:
                task = dataclasses.replace(Task(), beta=beta, contact_model=model)
                res[(model, beta)] = run(task=task, settings=settings, engine=engine,
                                         output=out / engine / f"{model}_beta{beta:g}",
                                         method=args.method, progress=False)
        print(f"\n{engine}, {args.method} method: case, total s, stages s, evaluations, "
              "ms/eval, sim/deriv/solver %, optimizer error m, execution error m "
              "(drake, mujoco), orientation rad (drake, mujoco), first contact s")
        for (model, beta), r in res.items():
            row = _case_row(r)
            sh = row["time_share"]
            ex, ori = row["execution_error_m"], row["execution_orientation_error_rad"]
            stages = " ".join(f"{n}={t:.1f}" for n, t in row["stage_time_s"].items())
            print(f"  {model} beta={beta:g}: {r['total_time_s']:6.1f} [{stages}] "
                  f"{row['evaluations']:4d} {row['ms_per_evaluation']:6.1f} "
                  f"{100 * sh['simulation']:4.0f}/{100 * sh['derivatives']:3.0f}/"
                  f"{100 * sh['solver_and_python']:3.0f}  {r['position_error_m']:.4f}  "
                  f"{ex['drake']:.4f} {ex['mujoco']:.4f}  {ori['drake']:.3f} {ori['mujoco']:.3f}"
                  f"  {row['first_contact_time_s']}")
        if args.method == "paper" and set(args.betas) == set(BETAS):
            md, table_csv = tables(res, engine)
            write_text(out / engine / "table.md", md)
            write_text(out / engine / "table.csv", table_csv)
        median = statistics.median(r["total_time_s"] for r in res.values())
        median_solve = statistics.median(r["discovery"]["solve_time_s"]
                                         for r in res.values())
        report[engine] = {"median_s": median, "median_solve_s": median_solve,
                          "cases": [_case_row(r) for r in res.values()]}
        print(f"  median total time: {median:.1f} s; median solve time: {median_solve:.1f} s")
    if {"drake", "mujoco"} <= set(report):
        print(f"\nmedian time Drake / MuJoCo: "
              f"{report['drake']['median_s'] / report['mujoco']['median_s']:.2f}")
    if args.json:
        path = Path(args.json)
        data = json.loads(path.read_text()) if path.is_file() else {}
        data[args.method] = report
        write_text(path, json.dumps(data, indent=2) + "\n")
    print(f"results in {out}")


if __name__ == "__main__":
    main()
