"""The robustness test on several results at once, and one Markdown table of them all.

Results of the same task (the same beta) share their perturbed worlds (each built once
for all of them). Writes robustness.json into each result directory (or under
--output/<name>/ if given) and prints the table: per result, world engine and controller
the success rate, the median and worst error, the contact share and the MPC's planning
time. The robustness tables of docs/robustness.md come from this script.
"""

import drake_cito  # noqa: F401, I001  (first: it limits BLAS threads before numpy loads)

import argparse
import os
from pathlib import Path

from drake_cito.control import CONTROLLERS
from drake_cito.control.world import WORLDS
from drake_cito.errors import script_input
from drake_cito.perturbation import check_sampling, load_perturbations
from drake_cito.result import load_result, write_text
from drake_cito.robustness import progress, robustness_of_plans, write_robustness


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", nargs="+", required=True)
    parser.add_argument("--controller", nargs="+", default=["open-loop", "mpc"],
                        choices=CONTROLLERS)
    parser.add_argument("--engine", nargs="+", default=["drake", "mujoco"], choices=WORLDS)
    parser.add_argument("--samples", type=int, default=32)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--perturbations", default=None)
    parser.add_argument("--output", default=None, help="directory of the outputs and table")
    args = parser.parse_args()
    with script_input("robustness_table.py"):
        check_sampling(args.samples, args.seed, prefix="--")
        perturbations = load_perturbations(args.perturbations)
        loaded = [(d, *load_result(Path(d))) for d in args.results]
    groups = {}
    for d, info, arrays, task, settings in loaded:
        key = (task.beta, task.contact_model)
        groups.setdefault(key, (task, settings, {}))[2][Path(d).name] = (Path(d), arrays["u"])
    lines = ["| plan | world | controller | success | median error | worst error "
             "| contact share | planning (median) |", "|---|---|---|---|---|---|---|---|"]
    for task, settings, plans in groups.values():
        res = robustness_of_plans(task=task, settings=settings,
                                  plans={k: u for k, (_, u) in plans.items()},
                                  controllers=args.controller, engines=args.engine,
                                  samples=args.samples, seed=args.seed,
                                  perturbations=perturbations, say=progress)
        for name, r in res.items():
            out = Path(args.output) / name if args.output else plans[name][0]
            out.mkdir(parents=True, exist_ok=True)
            write_robustness(out, {**r, "result": name})
            for e, per in r["summary"].items():
                for c, s in per.items():
                    plan = (f"{s['planning_time_median_s'] * 1e3:.0f} ms"
                            if "planning_time_median_s" in s else "-")
                    lines.append(f"| {name} | {e} | {c} | {s['success_rate'] * 100:.0f} % "
                                 f"| {s['median_error_m'] * 100:.1f} cm "
                                 f"| {s['worst_error_m'] * 100:.1f} cm "
                                 f"| {s['contact_share']:.2f} | {plan} |")
    text = "\n".join(lines) + f"\n\nseed {args.seed}, {args.samples} samples; load average " \
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores at the end\n"
    print(text)
    if args.output:
        write_text(Path(args.output) / "robustness_table.md", text)


if __name__ == "__main__":
    main()
