"""The best a push that lets go of the cube D before the goal can do: a perfect launch.

For each release distance D (metres before the goal along the push) and each world engine,
the cube of each perturbed world of the robustness test (the standard perturbations,
`--samples` draws with `--seed`: the same samples as ``drake-cito robustness``), settled
and then shifted and turned by its sample, is placed D before the goal and launched along
the push; the arm stays parked at q0. The launch speed is the one that stops the NOMINAL
world's cube at the goal (bisection per engine; `--launch coulomb`: sqrt(2 mu g D) instead;
`--launch sample`: each sample's own, found in its world: an oracle's launch).
Prints per D and engine the success rate (0.02 m and 0.05 rad at t = 1 s, the robustness
test's rule), the share within 0.02 m, the median and worst position error, the median
orientation error and the highest hop, next to Coulomb's rule alone on the same samples
(the cube stops D / f from the launch, f the sample's pair friction over the nominal one),
friction only and with the sample's shift and yaw. ``drake_cito/release.py`` has the
details.

    python scripts/release_ceiling.py [--releases 0.25 0.179 0.15 0.12 0.08]
        [--samples 32] [--seed 0] [--engine drake|mujoco|both]
        [--launch nominal|coulomb|sample]
        [--beta 7] [--json FILE]
"""

import drake_cito  # noqa: F401, I001  (first: it limits BLAS threads before numpy loads)

import argparse
import json
import os
import sys
from pathlib import Path

from drake_cito.errors import script_input, script_parser
from drake_cito.perturbation import Perturbations, sample_perturbations
from drake_cito.release import (
    LAUNCHES,
    RELEASES_M,
    ceiling,
    check_release,
    check_sample_releases,
    table,
)
from drake_cito.result import check_output_file, write_text
from drake_cito.settings import ENGINES
from drake_cito.settings import load_settings
from drake_cito.task import load_task

PROG = "release_ceiling"


def _parser() -> argparse.ArgumentParser:
    p = script_parser(PROG, __doc__.splitlines()[0])
    p.add_argument("--releases", type=float, nargs="+", default=list(RELEASES_M),
                   help="release distances before the goal [m]")
    p.add_argument("--samples", type=int, default=32)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--engine", choices=(*ENGINES, "both"), default="both")
    p.add_argument("--launch", choices=LAUNCHES, default="nominal",
                   help="the launch speed: the nominal world's, sqrt(2 mu g D), or each "
                        "sample's own (an oracle)")
    p.add_argument("--beta", type=float, default=7.0, help="the arm's q0 parameter")
    p.add_argument("--json", default=None, help="file to write the table to")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    with script_input(PROG):
        task = load_task(beta=args.beta)
        settings = load_settings()
        releases = [check_release(task, d) for d in args.releases]
        if args.launch == "sample":  # the range's longest shift bounds every sample's
            check_sample_releases(releases,
                                  max_shift_m=2 ** 0.5 * Perturbations().cube_shift_m)
        samples = sample_perturbations(Perturbations(), samples=args.samples,
                                       seed=args.seed)
        if args.json:
            check_output_file(args.json, name="--json")
    engines = ENGINES if args.engine == "both" else (args.engine,)
    say = None if args.quiet else (lambda msg: print(msg, file=sys.stderr, flush=True))
    res = ceiling(task=task, settings=settings, samples=samples, engines=engines,
                  releases=releases, launch=args.launch, say=say)
    res.update(seed=args.seed, beta=args.beta, load_average=list(os.getloadavg()))
    print(table(res))
    what = {"nominal": "calibrated on the nominal world", "coulomb": "sqrt(2 mu g D)",
            "sample": "each sample's own (the column: their median)"}[args.launch]
    print(f"\nseed {args.seed}, {args.samples} samples, launch speed {what}; "
          f"load average {res['load_average'][0]:.1f} on {os.cpu_count()} cores at the end")
    if args.json:
        write_text(Path(args.json), json.dumps(res, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
