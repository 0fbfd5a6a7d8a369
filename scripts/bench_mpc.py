"""Planning time of the MPC per control step, per planner engine.

Executes a result's plan with the MPC in perturbed MuJoCo worlds (the standard
perturbations, `--samples` of them, seed 0). With the MuJoCo planner the MPC is the default
closed loop, `--controller mpc` (``control.make_controller``): for a goal within reach the
contact-implicit MPC (DDP in the loop), for a throw the sampling MPC; the Drake planner is
the sampling MPC's only. Prints per planner the controller, the median, 95th percentile and
largest planning time of a control step and the real-time factor (median planning time /
control period: below 1 is faster than real time at the 20 Hz control rate). With --json
FILE it writes {"mujoco_planner": {"controller", "median_step_s", "p95_step_s",
"max_step_s", "real_time_factor", "steps"}, "drake_planner": {...}, "load_average": [1, 5,
15 min], "cores"}. A benchmark, not a test: the times depend on the machine and its load,
which it prints.
"""

import drake_cito  # noqa: F401, I001  (first: it limits BLAS threads before numpy loads)

import argparse
import json
import os
from pathlib import Path

import numpy as np

from drake_cito.control import make_controller
from drake_cito.control.mpc import PredictiveSampling
from drake_cito.control.world import make_world
from drake_cito.errors import script_input
from drake_cito.perturbation import Perturbations, check_sampling, sample_perturbations
from drake_cito.result import load_result, write_text


def bench(task, settings, u, planner: str, samples: int) -> dict:
    name = "mpc" if planner == "mujoco" else "sampling"
    mpc = make_controller(name, task=task, settings=settings, planner_engine=planner)
    times = []
    for i, s in enumerate(sample_perturbations(Perturbations(), samples=samples, seed=0)):
        world = make_world("mujoco", task=task, settings=settings, sample=s)
        if isinstance(mpc, PredictiveSampling):  # its draws (the contact-implicit MPC has none)
            mpc.seed = i
        times += world.execute(mpc, u)["stats"]["planning_time_s"]
        print(f"{planner} planner, sample {i + 1}/{samples}: median "
              f"{np.median(times) * 1e3:.1f} ms so far", flush=True)
    med = float(np.median(times))
    return {"controller": type(mpc).__name__, "median_step_s": med,
            "p95_step_s": float(np.percentile(times, 95)), "max_step_s": float(np.max(times)),
            "real_time_factor": med / task.control_period_s, "steps": len(times)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--result", required=True, help="a result directory (its plan)")
    parser.add_argument("--samples", type=int, default=2, help="perturbed worlds per planner")
    parser.add_argument("--planners", nargs="+", default=["mujoco", "drake"],
                        choices=("mujoco", "drake"))
    parser.add_argument("--json", default=None, help="file to write the numbers to")
    args = parser.parse_args()
    with script_input("bench_mpc.py"):
        check_sampling(args.samples, 0, prefix="--")  # the bench's seed is 0
        _, arrays, task, settings = load_result(Path(args.result))
    out = {f"{p}_planner": bench(task, settings, arrays["u"], p, args.samples)
           for p in args.planners}
    out["load_average"] = list(os.getloadavg())
    out["cores"] = os.cpu_count()
    for name, r in out.items():
        if name.endswith("_planner"):
            print(f"{name} ({r['controller']}): median {r['median_step_s'] * 1e3:.1f} ms per "
                  f"control step (95th percentile {r['p95_step_s'] * 1e3:.1f} ms, max "
                  f"{r['max_step_s'] * 1e3:.1f} ms), real-time factor "
                  f"{r['real_time_factor']:.2f} over {r['steps']} steps")
    print(f"load average {out['load_average'][0]:.1f} on {os.cpu_count()} cores")
    if args.json:
        write_text(Path(args.json), json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
