"""drake-cito: contact-implicit trajectory optimization of a Sawyer push.

Subcommands:
  task         print the resolved task and scene (q0, candidates, phi0, goal)
  zero-torque  roll out u = 0 in both engines and print where everything ends
"""

from __future__ import annotations

import argparse
import json
import math
import sys


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit code 2
        print(f"drake-cito: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _beta(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"beta must be a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"beta must be finite, got {text!r}")
    return value


def _common(p):
    p.add_argument("--beta", type=_beta, default=None, help="initial-configuration parameter")
    p.add_argument("--task", default=None, help="YAML file overriding the paper's task")
    p.add_argument("--settings", default=None, help="YAML file overriding the settings")
    p.add_argument("--contact-model", default=None, help="cccm, scm or vscm")


def _load(args):
    from drake_cito.settings import load_settings
    from drake_cito.task import load_task

    overrides = {}
    if args.beta is not None:
        overrides["beta"] = args.beta
    if getattr(args, "contact_model", None) is not None:
        overrides["contact_model"] = args.contact_model
    return load_task(args.task, **overrides), load_settings(args.settings)


def cmd_task(args) -> int:
    from drake_cito.describe import describe

    task, settings = _load(args)
    info = describe(task, settings)
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    print(f"beta = {info['beta']:g}, contact model {info['contact_model']}")
    print("q0 [rad]           = " + " ".join(f"{v:+.4f}" for v in info["q0"]))
    print("ee candidate [m]   = " + " ".join(f"{v:+.4f}" for v in info["ee_candidate_W"]))
    print("cube candidate [m] = " + " ".join(f"{v:+.4f}" for v in info["object_candidate_W"]))
    print(f"phi0 [m]           = {info['phi0']:.4f}")
    print("cube position [m]  = " + " ".join(
        f"{v:+.4f}" for v in info["object_pose_W"]["position"]))
    print("goal position [m]  = " + " ".join(f"{v:+.4f}" for v in info["goal_position_W"]))
    print(f"time step [s]      = {settings.time_step_s} (Drake and MuJoCo), control period "
          f"{task.control_period_s} s")
    return 0


def cmd_zero_torque(args) -> int:
    import numpy as np

    from drake_cito.contact import make_contact_model
    from drake_cito.engines import make_engine
    from drake_cito.rollout import rollout

    task, settings = _load(args)
    contact = make_contact_model(task)
    u = np.zeros((task.num_control_steps, 7))
    p = np.full(task.num_control_steps, contact.parameter_initial())
    for name in ("drake", "mujoco"):
        engine = make_engine(name, task, settings)
        r = rollout(engine, contact, u, p if contact.has_parameter else None,
                    steps_per_control=settings.steps_per_control(task.control_period_s))
        moved = np.linalg.norm(r.p_WE[-1] - r.p_WE[0])
        print(f"{name:6s}: u = 0 under {contact.name} for {task.horizon_s} s: "
              f"phi {r.phi_sim[0]:.4f} -> {r.phi[-1]:.4f} m, end effector moved "
              f"{moved * 1e3:.2f} mm, cube at " + " ".join(f"{v:+.4f}" for v in r.p_WO)
              + f" m, physical inaccuracy {task.control_period_s * r.gamma.sum():.4f} N s")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="drake-cito", description=__doc__,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("task", help="print the resolved task and scene")
    _common(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_task)
    p = sub.add_parser("zero-torque", help="roll out u = 0 in both engines")
    _common(p)
    p.set_defaults(func=cmd_zero_torque)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ValueError as e:
        print(f"drake-cito: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("drake-cito: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
