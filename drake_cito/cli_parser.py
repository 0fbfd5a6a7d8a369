"""The argument parser of the drake-cito command line.

It knows the subcommands' arguments and nothing of their handlers: ``args.command`` names
the one given, and ``drake_cito.cli`` runs it (``cli.COMMANDS``).
"""

from __future__ import annotations

import argparse
import math
import sys

from drake_cito.control import CONTROLLERS
from drake_cito.settings import ENGINES, SOLVERS


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit code 2
        print(f"drake-cito: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _finite(name: str):
    """An argparse type: a finite number, else one line naming `name`."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") \
                from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{name} must be finite, got {text!r}")
        return value
    return parse


_beta = _finite("beta")


def _common(p):
    p.add_argument("--beta", type=_beta, default=None, help="initial-configuration parameter")
    p.add_argument("--task", default=None, help="YAML file overriding the paper's task")
    p.add_argument("--settings", default=None, help="YAML file overriding the settings")
    p.add_argument("--contact-model", default=None, help="cccm, scm or vscm")
    p.add_argument("--goal-yaw", type=_finite("goal yaw"), default=None, metavar="RAD",
                   help="the goal's turn of the cube about the vertical from its start "
                        "[rad] (default: the task's, 0)")


def _goal_offset(text: str):
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"a goal offset is X,Y in metres, got {text!r}") \
            from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"a goal offset must be finite, got {text!r}")
    return (x, y)


def build_parser(*, description: str) -> argparse.ArgumentParser:
    """The parser of every subcommand, `description` (the command line's overview) atop
    its --help; ``args.command`` names the subcommand given."""
    parser = _Parser(prog="drake-cito", description=description,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("task", help="print the resolved task and scene")
    _common(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    p = sub.add_parser("zero-torque", help="roll out u = 0 in both engines")
    _common(p)
    _add_solve(sub)
    _add_reproduce(sub)
    _add_sweep(sub)
    _add_result_commands(sub)
    _add_robustness(sub)
    p = sub.add_parser("report", help="one static HTML page from a results directory")
    p.add_argument("--from", dest="source", required=True)
    p.add_argument("--output", required=True)
    return parser


def _solver_options(p) -> None:
    """The options solve and reproduce share: the task's, the engine, the solver, the
    output directory."""
    _common(p)
    p.add_argument("--engine", choices=ENGINES, default="drake")
    p.add_argument("--solver", choices=SOLVERS, default=None)
    p.add_argument("--max-iterations", type=int, default=None)
    p.add_argument("--output", required=True, help="result directory")


def _add_solve(sub) -> None:
    p = sub.add_parser("solve", help="solve one case")
    _solver_options(p)
    p.add_argument("--method", choices=("physical", "paper"), default="physical",
                   help="physical (default): discovery, then stages with the virtual "
                        "force off; paper: the published program alone")
    p.add_argument("--robust", action=argparse.BooleanOptionalAction, default=None,
                   help="physical method: end with the worse of both engines as the "
                        "cost (default: on)")
    p.add_argument("--robustness", action=argparse.BooleanOptionalAction, default=True,
                   help="after the solve, execute the plan open loop in 8 perturbed "
                        "worlds per engine (robustness.json; default: on)")


def _add_reproduce(sub) -> None:
    p = sub.add_parser("reproduce", help="solve the nine paper cases")
    _solver_options(p)
    p.add_argument("--workers", type=int, default=2, help="Dask worker processes")
    p.add_argument("--scheduler", default="local",
                   help="local (a LocalCluster here) or a Dask scheduler's address")


def _add_sweep(sub) -> None:
    p = sub.add_parser("sweep", help="solve a grid of betas and goal offsets on Dask")
    _common(p)
    p.add_argument("--betas", nargs="+", type=_beta, default=None)
    p.add_argument("--goal-offsets", nargs="+", type=_goal_offset, default=None,
                   metavar="X,Y", help="goal offsets of the cube in the table plane [m]")
    p.add_argument("--engine", choices=ENGINES, default="mujoco")
    p.add_argument("--method", choices=("physical", "paper"), default="physical")
    p.add_argument("--solver", choices=SOLVERS, default=None)
    p.add_argument("--max-iterations", type=int, default=None)
    p.add_argument("--scheduler", default="local",
                   help="local (a LocalCluster on this machine) or a Dask scheduler address")
    p.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes")
    p.add_argument("--output", required=True, help="sweep directory")


def _add_result_commands(sub) -> None:
    """execute, compare-engines, record and plot: the commands that read one result
    directory."""
    p = sub.add_parser("execute", help="play a result's controls with the virtual force off")
    p.add_argument("--result", required=True)
    p.add_argument("--engine", choices=(*ENGINES, "both"), default="both")
    p.add_argument("--json", action="store_true", help="print JSON")
    for name, helptext in (("compare-engines", "replay a result in Drake and MuJoCo"),
                           ("record", "offline meshcat recording of a result"),
                           ("plot", "figures of a result")):
        p = sub.add_parser(name, help=helptext)
        p.add_argument("--result", required=True)
        if name == "record":
            p.add_argument("--engine", choices=(*ENGINES, "both"), default="drake")
            p.add_argument("--controller", choices=("open-loop", "mpc"), default="open-loop",
                           help="mpc: show the execution by the default closed loop "
                                "(nominal worlds)")
            p.add_argument("--output", required=True, help="the .html file to write")
        else:
            p.add_argument("--output", default=None, help="directory (default: the result's)")


def _add_robustness(sub) -> None:
    from drake_cito.robustness_cli import robustness_scale

    p = sub.add_parser("robustness", help="execute a result in perturbed worlds")
    p.add_argument("--result", required=True)
    p.add_argument("--controller", nargs="+", choices=CONTROLLERS,
                   default=["open-loop"],
                   help="one or more of open-loop; mpc (the default closed loop: within "
                        "reach DDP on the program in the loop, for a throw the sampling "
                        "MPC); sampling (the sampling MPC on the plan); push (the "
                        "sustained push, ignoring the plan)")
    p.add_argument("--samples", type=int, default=32, help="perturbed worlds per engine")
    p.add_argument("--seed", type=int, default=0, help="seed of the perturbations' draws")
    p.add_argument("--perturbations", default=None, help="YAML file overriding the ranges")
    p.add_argument("--engine", choices=(*ENGINES, "both"), default="both")
    p.add_argument("--planner-engine", choices=ENGINES, default="mujoco",
                   help="the sampling MPC's planner model (nominal parameters; the "
                        "contact-implicit MPC plans on MuJoCo)")
    p.add_argument("--scales", nargs="+", type=robustness_scale, default=[1.0],
                   help="perturbation scales; the first is the main test, all make the "
                        "success-rate curve (e.g. 1 0.5 2)")
    p.add_argument("--output", default=None, help="directory (default: the result's)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON line last")
