"""Closed-loop robustness over a goal set, one Dask task per case.

The goal set (GOALS): offsets (x, y) of 0.05, 0.08, 0.10 and 0.12 m straight ahead, 0.10 m
ahead and 0.025 m to either side, each with goal yaw 0, and 0.10 m ahead with goal yaw
0.15 rad (--goals "x,y,yaw;..." replaces it); betas 5, 6, 7 (--betas) and seeds 0, 1
(--seeds). A case is one goal, beta and seed: the VSCM task with that beta, goal offset
and yaw, executed by the controller (--controller, default "mpc", the default closed loop:
the contact-implicit MPC within reach; any controller name)
in both perturbed worlds, Drake and MuJoCo, by ``robustness.robustness``: the standard
perturbations, --samples of them (default 32) drawn with the case's seed. By default the
plan is zero torques: within reach the push and the contact-implicit MPC ignore the plan
(the sampling MPC replans from it, the open loop plays it as it is). --world-time-step
sets the worlds' largest physics step (``Settings.world_time_step_s``). With --solve the plan
is the physical method's solve on MuJoCo with the default settings (``run.run``, its
result directory under --output), solved inside the case's Dask task, and the open loop
executes it too.

Cases run on Dask distributed (``sweep.run_cases``): a LocalCluster of --workers worker
processes (--scheduler local, the default) or the scheduler at --scheduler ADDRESS; each
case is single-process (Settings.workers = 1). A failed case is a row saying why; when
every case failed the script exits 1. One progress line per finished case, then a table:
per case both worlds' success rates, the pooled rates (over every case's executions),
the cases below 80 % per world, the machine's cores and load average and the commit.
--json FILE writes {"cases": [{"goal": [x, y, yaw], "beta", "seed", "error" (None, or
why it failed), "goal_position_W": [x, y, z] m, "drake": {...}, "mujoco": {...}}],
"drake": {"success_rate", ...}, "mujoco": {...}, "median_step_s", ...}, each case's world
block the controller's summary (success_rate, median_error_m, worst_error_m,
contact_share, samples and the planning times of a controller that plans) with the goal's
regime (``control.reach``), every sample's final cube centre "final_xy_m" [[x, y], ...] m
in world (None: the sample diverged) and success "sample_success" [bool, ...], and, with
--solve, the open loop's summary under "open-loop"; median_step_s is the median planning
time of a control step over every replan of every case (None: the controller does not
plan). A benchmark: the times depend on the machine and its load.

--figure FILE.png draws one panel per goal: every sample's final cube centre about the
goal, both worlds, successes filled, the task's tolerance circle, titled with the goal
and its pooled success per world (``robustness_plot.plot_goal_set``). With --from-json
JSON no case runs: the figure is drawn from that file (one --json wrote).
"""

import drake_cito  # noqa: F401, I001  (first: it limits BLAS threads before numpy loads)

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from drake_cito.control import CONTROLLERS
from drake_cito.errors import InputError, script_input, script_parser
from drake_cito.perturbation import check_sampling
from drake_cito.result import check_output_file, load_result, write_text
from drake_cito.robustness import robustness
from drake_cito.robustness_plot import plot_goal_set
from drake_cito.run import run
from drake_cito.settings import ENGINES, Settings, validate_settings
from drake_cito.sweep import failure_line, run_cases
from drake_cito.task import Task, validate_task

PROG = "bench_robustness.py"
#: The goal set: offset x, y [m] from the cube's start and goal yaw [rad].
GOALS = ((0.05, 0.0, 0.0), (0.08, 0.0, 0.0), (0.10, 0.0, 0.0), (0.12, 0.0, 0.0),
         (0.10, 0.025, 0.0), (0.10, -0.025, 0.0), (0.10, 0.0, 0.15))
#: A case below this success rate in a world is counted in the table [-].
GOOD_RATE = 0.8


def _goals(text: str) -> list:
    """--goals: "x,y,yaw;..." (x, y [m], yaw [rad]; yaw may be left out: 0)."""
    out = []
    for part in text.split(";"):
        try:
            values = [float(v) for v in part.split(",")]
        except ValueError:
            values = []
        if len(values) not in (2, 3):
            raise argparse.ArgumentTypeError(
                f"a goal is x,y or x,y,yaw (m, m, rad), got {part.strip()!r}")
        out.append((*values, 0.0)[:3])
    return out


def _parser() -> argparse.ArgumentParser:
    p = script_parser(PROG, __doc__.splitlines()[0])
    p.add_argument("--goals", type=_goals, default=[list(g) for g in GOALS],
                   help='goals "x,y,yaw;..." (m, m, rad; default: the goal set)')
    p.add_argument("--betas", nargs="+", type=float, default=[5.0, 6.0, 7.0])
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    p.add_argument("--samples", type=int, default=32, help="perturbed worlds per case")
    p.add_argument("--controller", choices=CONTROLLERS, default="mpc")
    p.add_argument("--world-time-step", type=float, default=Settings().world_time_step_s,
                   metavar="S", help="the worlds' largest physics step [s] (default "
                   "%(default)s)")
    p.add_argument("--solve", action="store_true",
                   help="plan by the physical method on MuJoCo (and execute it open loop too)")
    p.add_argument("--output", default=None,
                   help="with --solve: the cases' result directories (default: a new "
                        "temporary directory)")
    p.add_argument("--scheduler", default="local", help='"local" or a scheduler address')
    p.add_argument("--workers", type=int, default=2, help="the LocalCluster's workers")
    p.add_argument("--json", default=None, help="write the figures to this JSON file")
    p.add_argument("--figure", default=None,
                   help="draw the final positions per goal to this PNG file")
    p.add_argument("--from-json", default=None, metavar="JSON",
                   help="with --figure: draw it from this --json file, running no case")
    return p


def _check_figure(args) -> None:
    """--figure and --from-json: bad input as a ValueError naming the flag."""
    if args.from_json and not args.figure:
        raise ValueError("--from-json draws the figure: give --figure FILE.png with it")
    if args.from_json and args.json:
        raise ValueError("--from-json runs no case: --json is not taken with it")
    if args.figure:
        if Path(args.figure).suffix.lower() != ".png":
            raise ValueError(f"--figure: a .png file, got {args.figure}")
        check_output_file(args.figure, name="--figure")


def _cases(args) -> list:
    """(goal [x, y, yaw], beta, seed) of every case; bad input as a ValueError naming it."""
    for seed in args.seeds:
        check_sampling(args.samples, seed, prefix="--")
    if args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    try:
        validate_settings(_settings(args.world_time_step))
    except ValueError as e:
        raise ValueError(f"--world-time-step: {e}") from None
    cases = [(list(g), b, s) for g in args.goals for b in args.betas for s in args.seeds]
    for goal, beta, _ in cases:
        validate_task(case_task(goal, beta))
    if args.json:
        check_output_file(args.json, name="--json")
    _check_figure(args)
    return cases


def _settings(world_time_step_s: float) -> Settings:
    """A case's settings: the defaults, one process, the worlds' physics step."""
    return dataclasses.replace(Settings(), workers=1, world_time_step_s=world_time_step_s)


def case_task(goal, beta: float) -> Task:
    """The VSCM task at beta with the goal (x, y [m], yaw [rad])."""
    return Task(beta=float(beta), contact_model="vscm",
                goal_offset_m=[float(goal[0]), float(goal[1])], goal_yaw_rad=float(goal[2]))


def run_case(goal, beta, seed, options: dict) -> dict:
    """One case, as its Dask task runs it: never raises; its row (with every replan's
    planning time [s] under "planning_time_s", both worlds, for the pooled median)."""
    row = {"goal": [float(v) for v in goal], "beta": float(beta), "seed": int(seed),
           "error": None}
    try:
        task = case_task(goal, beta)
        row["goal_position_W"] = [float(v) for v in task.goal_position_W()]
        settings = _settings(options["world_time_step_s"])
        controller = options["controller"]
        controllers = [controller]
        plan_u = np.zeros((task.num_control_steps, 7))
        if options["solve"]:
            out = Path(options["output"]) / case_dir(goal, beta, seed)
            info = run(task=task, settings=settings, engine="mujoco", output=out,
                       method="physical", progress=False)
            plan_u = load_result(out)[1]["u"]
            row["solve"] = {"status": info["status"], "output": str(out)}
            controllers = list(dict.fromkeys(["open-loop", controller]))
        res = robustness(task=task, settings=settings, plan_u=plan_u,
                         controllers=controllers, engines=ENGINES,
                         samples=options["samples"], seed=int(seed), planning_times=True)
        regime = res["regime"]["regime"]
        times = []
        for e in ENGINES:
            per = res["summary"][e]
            times += per[controller].pop("planning_time_s", [])
            ends = [r[e][controller] for r in res["per_sample"]]
            row[e] = {**per[controller], "regime": regime,
                      "final_xy_m": [None if s["final_object_position_W"] is None
                                     else s["final_object_position_W"][:2] for s in ends],
                      "sample_success": [bool(s["success"]) for s in ends]}
            if "open-loop" in per and controller != "open-loop":
                per["open-loop"].pop("planning_time_s", None)
                row[e]["open-loop"] = per["open-loop"]
        row["planning_time_s"] = times
    except Exception as e:  # noqa: BLE001  (a failed case is a row, not the suite's end)
        row["error"] = failure_line(e)
    return row


def case_dir(goal, beta, seed) -> str:
    """A case's result directory name (with --solve), the numbers written exactly."""
    x, y, yaw = (repr(float(v) + 0.0) for v in goal)
    return f"vscm_beta{float(beta)!r}_goal{x}_{y}_yaw{yaw}_seed{int(seed)}"


def pooled(blocks: list):
    """The success rate over every execution of the cases' summaries `blocks` (each case's
    rate weighted by its samples); None without a case."""
    n = sum(b["samples"] for b in blocks)
    return sum(b["success_rate"] * b["samples"] for b in blocks) / n if n else None


def _rate(v) -> str:
    return "-" if v is None else f"{v * 100:.0f} %"


def _line(i: int, n: int, row: dict, t0: float) -> str:
    what = (f"failed ({row['error']})" if row["error"] else
            ", ".join(f"{e} {_rate(row[e]['success_rate'])}" for e in ENGINES))
    return (f"[bench] {i}/{n} goal {tuple(row['goal'])} beta {row['beta']:g} seed "
            f"{row['seed']}: {what}  {time.perf_counter() - t0:.0f} s")


def _commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                             cwd=Path(__file__).resolve().parent, timeout=10, check=True)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def report(rows: list, args) -> dict:
    """The JSON's content: the rows, the pooled rates and cases below GOOD_RATE per world,
    the median planning time of a control step, the machine and the commit."""
    times = [t for r in rows for t in r.pop("planning_time_s", [])]
    ran = [r for r in rows if r["error"] is None]
    out = {"controller": args.controller, "samples": args.samples, "solve": args.solve,
           "world_time_step_s": args.world_time_step,
           "world_physics_step_s": _settings(args.world_time_step).world_physics_step_s(),
           "planner_step_s": _settings(args.world_time_step).planner_step_s(),
           "cases": rows}
    for e in ENGINES:
        out[e] = {"success_rate": pooled([r[e] for r in ran]),
                  "cases_below": sum(r[e]["success_rate"] < GOOD_RATE for r in ran)}
        if args.solve and args.controller != "open-loop":
            out[e]["open_loop_success_rate"] = pooled([r[e]["open-loop"] for r in ran])
    out["failed_cases"] = len(rows) - len(ran)
    out["median_step_s"] = float(np.median(times)) if times else None
    out["machine"] = {"cores": os.cpu_count(), "load_average": list(os.getloadavg())}
    out["commit"] = _commit()
    return out


def table(res: dict) -> str:
    """One row per case with both worlds' success rates, then the pooled rates, the cases
    below GOOD_RATE, the machine and the commit."""
    lines = ["| goal x, y [m] | yaw [rad] | beta | seed | " + " | ".join(ENGINES) + " |",
             "|---|---|---|---|" + "---|" * len(ENGINES)]
    for r in res["cases"]:
        x, y, yaw = r["goal"]
        rates = ([f"failed: {r['error']}"] + [""] * (len(ENGINES) - 1) if r["error"] else
                 [_rate(r[e]["success_rate"]) for e in ENGINES])
        lines.append(f"| {x:g}, {y:g} | {yaw:g} | {r['beta']:g} | {r['seed']} | "
                     + " | ".join(rates) + " |")
    n = len(res["cases"])
    lines.append("pooled success rate: " + ", ".join(
        f"{e} {_rate(res[e]['success_rate'])}" for e in ENGINES))
    if "open_loop_success_rate" in res[ENGINES[0]]:
        lines.append("pooled success rate, open loop: " + ", ".join(
            f"{e} {_rate(res[e]['open_loop_success_rate'])}" for e in ENGINES))
    lines.append(f"cases below {GOOD_RATE * 100:.0f} %: " + ", ".join(
        f"{e} {res[e]['cases_below']}" for e in ENGINES)
        + f" of {n} ({res['failed_cases']} failed)")
    step = res["median_step_s"]
    lines.append("median planning time per control step: "
                 + ("- (the controller does not plan)" if step is None else
                    f"{step * 1e3:.1f} ms"))
    m = res["machine"]
    lines.append(f"{m['cores']} cores, load average {m['load_average'][0]:.1f}; "
                 f"commit {res['commit']}")
    return "\n".join(lines)


def figure_panels(res: dict) -> list[dict]:
    """``robustness_plot.plot_goal_set``'s panels of a suite's JSON content: one per goal
    in the cases' order, the goal and its tolerance from the case's Task, per world every
    sample of the goal's cases that ran and their pooled success rate. A JSON written
    before the final positions were kept: a ValueError."""
    goals = {}
    for r in res["cases"]:
        goals.setdefault(tuple(r["goal"]), []).append(r)
    panels = []
    for goal, rows in goals.items():
        task = case_task(goal, rows[0]["beta"])
        ran = [r for r in rows if r["error"] is None]
        if any("final_xy_m" not in r[e] for r in ran for e in ENGINES):
            raise ValueError("the JSON holds no final positions (final_xy_m): it was "
                             "written before they were kept; run the suite again")
        worlds = {e: {"xy": [p for r in ran for p in r[e]["final_xy_m"]],
                      "success": [s for r in ran for s in r[e]["sample_success"]],
                      "rate": pooled([r[e] for r in ran])} for e in ENGINES}
        panels.append({"goal": goal, "goal_W": task.goal_position_W()[:2],
                       "tolerance_m": task.success_tolerance_m, "worlds": worlds})
    return panels


def redraw(args) -> int:
    """--figure with --from-json: the figure of a stored suite's JSON, no case run."""
    with script_input(PROG):
        _check_figure(args)
        try:
            res = json.loads(Path(args.from_json).read_text())
        except OSError as e:
            raise ValueError(f"--from-json: cannot read {args.from_json} ({e.strerror})") from None
        except ValueError as e:
            raise ValueError(f"--from-json: {args.from_json} is not JSON ({e})") from None
        try:
            panels = figure_panels(res)
        except (AttributeError, IndexError, KeyError, TypeError) as e:
            raise ValueError(f"--from-json: {args.from_json} is no suite's JSON "
                             f"({type(e).__name__}: {e})") from None
    plot_goal_set(panels, Path(args.figure))
    print(f"figure in {args.figure}")
    return 0


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    if args.from_json:
        return redraw(args)
    with script_input(PROG):
        cases = _cases(args)
    output = args.output or (tempfile.mkdtemp(prefix="bench_robustness_") if args.solve
                             else None)
    options = {"controller": args.controller, "samples": args.samples,
               "solve": args.solve, "output": output,
               "world_time_step_s": args.world_time_step}
    t0 = time.perf_counter()

    def failed(case, why):
        goal, beta, seed, _ = case
        return {"goal": [float(v) for v in goal], "beta": float(beta), "seed": int(seed),
                "error": why}

    try:
        rows = run_cases(run_case, [(*c, options) for c in cases], failed=failed,
                         scheduler=args.scheduler, workers=args.workers,
                         done=lambda i, row: print(_line(i, len(cases), row, t0), flush=True))
    except InputError as e:  # Dask distributed missing
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    res = report(rows, args)
    print(table(res))
    if args.json:
        write_text(Path(args.json), json.dumps(res, indent=1, allow_nan=True) + "\n")
    if args.figure:
        plot_goal_set(figure_panels(res), Path(args.figure))
        print(f"figure in {args.figure}")
    if output:
        print(f"results in {output}")
    return 1 if res["failed_cases"] == len(rows) else 0


if __name__ == "__main__":
    raise SystemExit(main())
