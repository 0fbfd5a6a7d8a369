"""Solve-time benchmark, measured in one run, one solve at a time.

--method paper: the paper's nine cases (three models x three beta) per engine: solve
time, iterations, evaluations, ms per evaluation and the split simulation /
derivatives / solver, the optimizer's position error and the execution error.
--method physical: VSCM at beta = 5, 6, 7 per engine with the physical method: the
total time and each stage's, and the execution errors in both engines.
--held-out-betas (default HELD_OUT_BETAS): the same models at betas outside the paper's,
on which no setting of any solver was chosen, solved after the paper's and reported as
a row of their own (nothing: --held-out-betas with no value).
--settings FILE compares an option (default: the defaults).
--solvers snopt ddp solves each case with each solver in turn (DDP takes no CCCM:
with it, SCM and VSCM only). Prints each solver's stopping rule (from the values the
solves use), the median total and solve times per engine, solver and row (the solve:
the discovery program's solve, without building the engines, the later stages, the
replays and writing the results), the Drake / MuJoCo ratio of the totals and each
solver's median solve time over the first's, per row; --json FILE writes
{method: {"stopping_rules": {solver: text}, "machine": {...}, engine: {solver: {"median_s":
..., "median_solve_s": ..., "cases": [...], "held_out": {"betas": [...], "median_s": ...,
"median_solve_s": ..., "cases": [...]}}}}} (merged into FILE if it holds the other
method already).
"""

import drake_cito  # noqa: F401, I001  (first: it limits BLAS threads before numpy loads)

import argparse
import dataclasses
import json
import os
import statistics
import tempfile
from pathlib import Path

from drake_cito.errors import script_input, script_parser
from drake_cito.reproduce import BETAS, MODELS, tables
from drake_cito.result import check_output_file, write_text
from drake_cito.run import run
from drake_cito.settings import SOLVERS, load_settings
from drake_cito.solve import stopping_rule
from drake_cito.task import Task, validate_task

PROG = "bench_solve.py"
#: Betas outside the paper's (reproduce.BETAS), between them: both solvers were first
#: measured on them (SCM and VSCM, eight cases per engine) after DDP's schedule and
#: SNOPT's options had been fixed on the paper's cases, and no setting was chosen on them.
HELD_OUT_BETAS = (6.75, 6.25, 5.75, 5.25)


def _parser() -> argparse.ArgumentParser:
    p = script_parser(PROG, __doc__.splitlines()[0])
    p.add_argument("--method", choices=("paper", "physical"), default="paper")
    p.add_argument("--engines", nargs="+", default=["mujoco", "drake"])
    p.add_argument("--betas", nargs="+", type=float, default=list(BETAS))
    p.add_argument("--held-out-betas", nargs="*", type=float, default=list(HELD_OUT_BETAS),
                   help="betas outside the paper's, reported as a row of their own "
                        "(none: the flag alone)")
    p.add_argument("--solver", choices=SOLVERS, default=None,
                   help="the solver (default: the settings')")
    p.add_argument("--solvers", nargs="+", choices=SOLVERS, default=None,
                   help="several solvers side by side, each case solved by each in turn")
    p.add_argument("--output", default=None, help="keep the results here")
    p.add_argument("--json", default=None, help="write the figures to this JSON file")
    p.add_argument("--settings", default=None,
                   help="a settings YAML file (as for drake-cito --settings)")
    return p


def _check(args) -> None:
    """Bad input as a ValueError naming the argument (``script_input`` makes it one line
    and exit 2): an invalid beta, a held-out beta among the paper's or the ones solved."""
    for name, betas in (("--betas", args.betas), ("--held-out-betas", args.held_out_betas)):
        for beta in betas:
            try:
                validate_task(dataclasses.replace(Task(), beta=beta))
            except ValueError as e:
                raise ValueError(f"{name}: {e}") from None
    tuned = sorted(set(BETAS) | set(args.betas))
    for beta in args.held_out_betas:
        if beta in tuned:
            raise ValueError(
                f"--held-out-betas: {beta:g} is not held out: the paper's betas "
                f"({', '.join(f'{b:g}' for b in BETAS)}) and --betas are the cases the "
                "solvers' settings were chosen on")
    if args.json:
        check_output_file(args.json, name="--json")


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


def _settings_for(settings, solver: str):
    return dataclasses.replace(settings, solver=dataclasses.replace(settings.solver,
                                                                    solver=solver))


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    with script_input(PROG):
        settings = load_settings(args.settings)
        _check(args)
    solvers = args.solvers or [args.solver or settings.solver.solver]
    out = Path(args.output or tempfile.mkdtemp(prefix="bench_solve_"))
    models = MODELS if args.method == "paper" else ("vscm",)
    if "ddp" in solvers:  # DDP takes no CCCM: the same cases for every solver
        models = tuple(m for m in models if m != "cccm")
    rules = {s: stopping_rule(_settings_for(settings, s).solver) for s in solvers}
    print("Stopping rules:")
    for rule in rules.values():
        print(f"  {rule}")
    rows = {"paper": args.betas, "held_out": args.held_out_betas}
    report = {}
    for engine in args.engines:
        res = {row: _solve_cases(engine, betas, models, solvers, settings, args.method,
                                 out / (engine if row == "paper" else f"{engine}_{row}"))
               for row, betas in rows.items() if betas}
        report[engine] = {}
        for solver in solvers:
            block = _summary(res["paper"][solver], engine, solver, args, out)
            if "held_out" in res:
                block["held_out"] = {"betas": list(args.held_out_betas), **_summary(
                    res["held_out"][solver], engine, solver, args, out, row="held_out")}
            report[engine][solver] = block
    _print_ratios(report, solvers)
    machine = {"cores": os.cpu_count(), "load_average": list(os.getloadavg())}
    print(f"load average {machine['load_average'][0]:.1f} on {machine['cores']} cores "
          "at the end")
    if args.json:
        path = Path(args.json)
        data = json.loads(path.read_text()) if path.is_file() else {}
        data[args.method] = {"stopping_rules": rules, "machine": machine, **report}
        write_text(path, json.dumps(data, indent=2) + "\n")
    print(f"results in {out}")
    return 0


def _solve_cases(engine, betas, models, solvers, settings, method, out: Path) -> dict:
    """{solver: {(model, beta): result.json}}, each case solved by each solver in turn."""
    res = {s: {} for s in solvers}
    for beta in betas:
        for model in models:
            task = dataclasses.replace(Task(), beta=beta, contact_model=model)
            for solver in solvers:  # interleaved: a change of load hits each alike
                res[solver][(model, beta)] = run(
                    task=task, settings=_settings_for(settings, solver), engine=engine,
                    method=method, output=out / solver / f"{model}_beta{beta:g}",
                    progress=False)
    return res


def _print_ratios(report: dict, solvers: list) -> None:
    """The Drake / MuJoCo ratio of the median totals, and each solver's median solve time
    over the first solver's, per engine and row."""
    for solver in solvers:
        if {"drake", "mujoco"} <= set(report):
            d, m = report["drake"][solver], report["mujoco"][solver]
            print(f"\n{solver}: median time Drake / MuJoCo: {d['median_s'] / m['median_s']:.2f}")
    for engine, by_solver in report.items():
        first = _rows(by_solver[solvers[0]])
        for solver in solvers[1:]:
            print(f"{engine}: median solve time {solver} / {solvers[0]}: " + ", ".join(
                f"{b['median_solve_s'] / first[row]['median_solve_s']:.2f} "
                f"({row.replace('_', '-')})" for row, b in _rows(by_solver[solver]).items()))


def _rows(block: dict) -> dict:
    """One engine's and solver's report by row: {"paper": ..., "held_out": ...}."""
    return {"paper": block, **({"held_out": block["held_out"]} if "held_out" in block else {})}


def _summary(res: dict, engine: str, solver: str, args, out: Path, *,
             row: str = "paper") -> dict:
    """Prints one engine's, solver's and row's cases; their medians and rows."""
    print(f"\n{engine}, {solver}, {args.method} method, {row.replace('_', '-')} cases: case, "
          "total s, stages s, evaluations, derivative passes, plain rollouts, ms/eval, "
          "sim/deriv/solver %, cost, status, optimizer error m, execution error m (drake, "
          "mujoco), orientation rad (drake, mujoco), first contact s")
    for (model, beta), r in res.items():
        case = _case_row(r)
        sh = case["time_share"]
        ex, ori = case["execution_error_m"], case["execution_orientation_error_rad"]
        stages = " ".join(f"{n}={t:.1f}" for n, t in case["stage_time_s"].items())
        print(f"  {model} beta={beta:g}: {r['total_time_s']:6.1f} [{stages}] "
              f"{case['evaluations']:4d} {case['derivative_passes']:4d} "
              f"{case['plain_rollouts']:4d} {case['ms_per_evaluation']:6.1f} "
              f"{100 * sh['simulation']:4.0f}/{100 * sh['derivatives']:3.0f}/"
              f"{100 * sh['solver_and_python']:3.0f}  {case['cost']:.5g} "
              f"{case['solver_status']}  {r['position_error_m']:.4f}  "
              f"{ex['drake']:.4f} {ex['mujoco']:.4f}  {ori['drake']:.3f} {ori['mujoco']:.3f}"
              f"  {case['first_contact_time_s']}")
    if (row == "paper" and args.method == "paper" and set(args.betas) == set(BETAS)
            and len(res) == 9):
        md, table_csv = tables(res, engine)
        write_text(out / engine / solver / "table.md", md)
        write_text(out / engine / solver / "table.csv", table_csv)
    median = statistics.median(r["total_time_s"] for r in res.values())
    median_solve = statistics.median(r["discovery"]["solve_time_s"] for r in res.values())
    print(f"  median total time: {median:.1f} s; median solve time: {median_solve:.1f} s")
    return {"median_s": median, "median_solve_s": median_solve,
            "cases": [_case_row(r) for r in res.values()]}


if __name__ == "__main__":
    raise SystemExit(main())
