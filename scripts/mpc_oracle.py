"""What the MPC could do with a perfect model: an oracle planner in each perturbed world.

The robustness test's MPC (predictive sampling, ``control/mpc.py``) plans on a nominal
model and estimates what it can (``control/estimation.py``). Here the same controller
(``drake_cito/oracle.py``; ``drake-cito robustness`` shows its rate beside a throw's)
plans on the perturbed MuJoCo world's own engine (its friction, the cube's mass, its
constants) with the sample's torque factors: from the world's start, the planner's
rollout of the plan ends where the world's execution ends, bit for bit
(``tests/test_oracle.py``); later replans start from the observed state, as the MPC's. The
observations stay as the robustness test makes them (the cube's x, y and yaw noisy; the
rest filter still averages them), unless --noise 0. Run in the MuJoCo world only: a MuJoCo
planner is no oracle of the Drake world.

For each of --samples standard perturbed worlds (seed --seed: the robustness test's
samples) it executes the plan of --result open loop, with the MPC (nominal MuJoCo
planner, the estimates) and with the oracle MPC, and prints per controller the success
rate (0.02 m and 0.05 rad at t = 1 s), the median and worst error; --json FILE writes them
with each sample's rows.

    python scripts/mpc_oracle.py --result DIR [--samples 32] [--seed 0] [--noise 1]
        [--json FILE] [--quiet]
"""

import drake_cito  # noqa: F401, I001  (first: it limits BLAS threads before numpy loads)

import argparse
import dataclasses
import json
import os
import sys
from pathlib import Path

import numpy as np

from drake_cito.control.mpc import PredictiveSampling
from drake_cito.control.open_loop import OpenLoop
from drake_cito.errors import script_input, script_parser
from drake_cito.oracle import ORACLE, OracleSampling, mujoco_runs, runs_summary
from drake_cito.perturbation import Perturbations, check_sampling, sample_perturbations

PROG = "mpc_oracle"
CONTROLLERS = ("open-loop", "mpc", ORACLE)


def _parser() -> argparse.ArgumentParser:
    p = script_parser(PROG, __doc__.splitlines()[0])
    p.add_argument("--result", required=True, help="a result directory (its plan)")
    p.add_argument("--samples", type=int, default=32)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--noise", type=float, default=1.0,
                   help="the observation noise's scale (1: the test's, 0: none)")
    p.add_argument("--json", default=None, help="file to write the numbers to")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


def oracle_test(*, task, settings, plan_u, samples, seed: int, noise: float, say) -> dict:
    """Per controller (CONTROLLERS) the summary (``oracle.runs_summary``) of the plan
    executed in each of the samples' MuJoCo worlds, the observation noise times noise."""
    p = Perturbations()
    p = dataclasses.replace(
        p, observation_position_noise_m=noise * p.observation_position_noise_m,
        observation_orientation_noise_rad=noise * p.observation_orientation_noise_rad)
    draws = sample_perturbations(p, samples=samples, seed=seed)
    controllers = dict(zip(CONTROLLERS, (OpenLoop(), PredictiveSampling(
        task=task, settings=settings), OracleSampling(task=task, settings=settings))))
    rows = mujoco_runs(task=task, settings=settings, plan_u=plan_u, draws=draws,
                       controllers=controllers, seed=seed, say=say)
    return {name: runs_summary(rows[name], task=task) for name in CONTROLLERS}


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    with script_input(PROG):
        from drake_cito.result import check_output_file, load_result, write_text

        check_sampling(args.samples, args.seed, prefix="--")
        if not (np.isfinite(args.noise) and args.noise >= 0):
            raise ValueError(f"--noise must be a number >= 0, got {args.noise}")
        if args.json:
            check_output_file(args.json, name="--json")
        _, arrays, task, settings = load_result(Path(args.result))
    say = (lambda _m: None) if args.quiet else (lambda m: print(m, file=sys.stderr,
                                                                 flush=True))
    res = oracle_test(task=task, settings=settings, plan_u=arrays["u"],
                      samples=args.samples, seed=args.seed, noise=args.noise, say=say)
    print("| controller | success | median error | worst error |\n|---|---|---|---|")
    for name in CONTROLLERS:
        r = res[name]
        print(f"| {name} | {r['success_rate'] * 100:.0f} % | {r['median_error_m'] * 100:.1f} cm "
              f"| {r['worst_error_m'] * 100:.1f} cm |")
    print(f"\nMuJoCo world, seed {args.seed}, {args.samples} samples, observation noise x "
          f"{args.noise:g}")
    if args.json:
        doc = {"samples": args.samples, "seed": args.seed, "noise": args.noise,
               "load_average": list(os.getloadavg()), **res}
        write_text(Path(args.json), json.dumps(doc, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
