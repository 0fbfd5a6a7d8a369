"""drake-cito: contact-implicit trajectory optimization of a Sawyer push.

Subcommands:
  task         print the resolved task and scene (q0, candidates, phi0, goal)
  zero-torque  roll out u = 0 in both engines and print where everything ends
  solve        solve one contact model's program from zero torques; write the result
  reproduce    solve the paper's nine cases (a sweep); write its Tables I-IV beside ours
  sweep        solve a grid of betas and goal offsets on Dask (LocalCluster or a cluster)
  execute      play a result's controls with the virtual force off, in both engines
  compare-engines  replay a result in a Drake Simulator and in MuJoCo
  record       write an offline meshcat recording (HTML) of a result
  plot         write the figures of a result (and the paper's Fig. 2)
  report       write one static HTML page from a directory of results
  robustness   execute a result in perturbed worlds, open loop or with MPC
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from drake_cito.cli_parser import build_parser
from drake_cito.errors import (  # noqa: F401  (log_path: where internal errors go)
    InputError,
    RunError,
    checking_input,
    log_internal_error,
    log_path,
)
from drake_cito.settings import ENGINES


def _load(args):
    from drake_cito.settings import load_settings
    from drake_cito.task import load_task

    overrides = {}
    if args.beta is not None:
        overrides["beta"] = args.beta
    if getattr(args, "contact_model", None) is not None:
        overrides["contact_model"] = args.contact_model
    if getattr(args, "goal_yaw", None) is not None:
        overrides["goal_yaw_rad"] = args.goal_yaw
    with checking_input():
        return load_task(args.task, **overrides), load_settings(args.settings)


def _load_result(path):
    """load_result(path), its errors (no result, corrupt, another task version) bad input."""
    from drake_cito.result import load_result

    with checking_input():
        return load_result(Path(path))


def cmd_task(args) -> int:
    from drake_cito.describe import describe

    task, settings = _load(args)
    with checking_input():  # a scene that cannot be built, a start in collision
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
    print(f"goal yaw [rad]     = {info['goal_yaw_rad']:+.4f} (from the start)")
    print(f"time step [s]      = {settings.time_step_s} (Drake and MuJoCo), control period "
          f"{task.control_period_s} s")
    return 0


def _load_checked(args):
    """_load, then the start-in-collision check of `task` (and both scenes built)."""
    from drake_cito.describe import describe

    task, settings = _load(args)
    with checking_input():  # a scene that cannot be built, a start in collision
        describe(task, settings)
    return task, settings


def _in_workspace(tasks, settings) -> None:
    """Refuses, before anything is written, a goal outside the arm's workspace in any of
    `tasks` (``control.reach.check_in_workspace``: neither within reach nor a throw)."""
    from drake_cito.control.reach import check_in_workspace

    for task in tasks:
        check_in_workspace(task=task, settings=settings)


def _load_executable_result(path):
    """_load_result(path), the result's goal in the arm's workspace (``_in_workspace``)."""
    loaded = _load_result(path)
    _in_workspace([loaded[2]], loaded[3])
    return loaded


def cmd_zero_torque(args) -> int:
    from drake_cito.contact import make_contact_model
    from drake_cito.engines import make_engine
    from drake_cito.rollout import rollout

    task, settings = _load_checked(args)
    contact = make_contact_model(task)
    u = np.zeros((task.num_control_steps, 7))
    p = np.full(task.num_control_steps, contact.parameter_initial())
    for name in ENGINES:
        engine = make_engine(name, task, settings)
        r = rollout(engine, contact, u, p if contact.has_parameter else None,
                    steps_per_control=settings.steps_per_control(task.control_period_s))
        moved = np.linalg.norm(r.p_WE[-1] - r.p_WE[0])
        print(f"{name:6s}: u = 0 under {contact.name} for {task.horizon_s} s: "
              f"phi {r.phi_sim[0]:.4f} -> {r.phi[-1]:.4f} m, end effector moved "
              f"{moved * 1e3:.2f} mm, cube at " + " ".join(f"{v:+.4f}" for v in r.p_WO)
              + f" m, physical inaccuracy {task.control_period_s * r.gamma.sum():.4f} N s")
    return 0


def _solver_overrides(args, settings, contact_models=()):
    import dataclasses

    solver = settings.solver
    if getattr(args, "solver", None):
        solver = dataclasses.replace(solver, solver=args.solver)
    if getattr(args, "max_iterations", None) is not None:
        if args.max_iterations < 0:
            raise InputError("--max-iterations must be >= 0")
        solver = dataclasses.replace(solver, max_iterations=args.max_iterations)
    from drake_cito.settings import validate_settings
    from drake_cito.solve import make_solver

    settings = dataclasses.replace(settings, solver=solver)
    if getattr(args, "robust", None) is not None:
        settings = dataclasses.replace(settings, physical=dataclasses.replace(
            settings.physical, robust=args.robust))
    with checking_input():
        settings = validate_settings(settings)
        make_solver(settings.solver.solver)  # fails early, naming the other solver
        from drake_cito.solve import check_solver_takes

        for model in contact_models:  # and a solver that cannot take a model's program
            check_solver_takes(settings.solver.solver, model)
    return settings


def cmd_solve(args) -> int:
    from drake_cito.run import run

    task, settings = _load_checked(args)  # rejects a q0 in collision before the solve
    settings = _solver_overrides(args, settings, (task.contact_model,))
    _in_workspace([task], settings)  # reach's answer, cached for the robustness set
    res = run(task=task, settings=settings, engine=args.engine, output=args.output,
              method=args.method)
    d = res["discovery"]
    print(f"{task.contact_model} beta={task.beta:g} on {args.engine}, {args.method} method: "
          f"{res['status']} (success {str(res['success']).lower()}); plan from "
          f"{res['produced_by']}: {res['solver_status']}, cost {res['cost']:.4g}; discovery "
          f"{d['solver_status']}; {res['total_time_s']:.1f} s in all; position error "
          f"{res['position_error_m']:.4f} m, physical inaccuracy "
          f"{res['physical_inaccuracy_Ns']:.4f} N s -> {args.output}/result.json")
    _print_execution(res["execution"])
    for f in res["failed_stages"]:
        print(f"drake-cito: stage {f['stage']} failed: {f['note']}", file=sys.stderr)
    if args.robustness and not res["interrupted"]:
        from drake_cito.robustness_cli import solve_robustness

        solve_robustness(args, task, settings)
    if res["interrupted"]:
        print(f"drake-cito: interrupted; result.json holds the best plan so far "
              f"({res['produced_by']})", file=sys.stderr)
        return 130
    return 1 if res["failed_stages"] else 0


def _print_execution(ex: dict) -> None:
    for name, e in ex.items():
        t_c = e["first_contact_time_s"]
        print(f"executed in {name:6s} (virtual force off): cube {e['execution_error_m']:.4f} m "
              f"and {e['execution_orientation_error_rad']:.4f} rad from the goal; first contact "
              f"{'none' if t_c is None else f'{t_c:.2f} s'}, contact impulse "
              f"{e['contact_impulse_Ns']:.3f} N s")


def cmd_execute(args) -> int:
    from drake_cito.execute import execute

    info, arrays, task, settings = _load_executable_result(args.result)
    engines = ENGINES if args.engine == "both" else (args.engine,)
    h = settings.time_step_s
    # Each engine from its own settled state, as solve's execution block.
    ex = execute(task=task, settings=settings, u=arrays["u"], engines=engines,
                 virtual_impulse_Ns=float(h * np.nansum(arrays["gamma_sim"])))
    if args.json:
        print(json.dumps(ex, indent=2))
    else:
        _print_execution(ex)
    return 0


def cmd_sweep(args) -> int:
    from drake_cito.sweep import grid, sweep

    task, settings = _load_checked(args)
    settings = _solver_overrides(args, settings, (task.contact_model,))
    from drake_cito.describe import describe

    with checking_input():  # every task and start checked before anything runs
        tasks = grid(task, betas=args.betas or [task.beta],
                     goal_offsets=args.goal_offsets or [tuple(task.goal_offset_m)])
        for t in {t.beta: t for t in tasks}.values():
            describe(t, settings)
    _in_workspace(tasks, settings)
    rows = sweep(tasks=tasks, settings=settings, engine=args.engine, method=args.method,
                 output=Path(args.output), scheduler=args.scheduler, workers=args.workers)
    failed = sum(r["status"] == "failed" for r in rows)
    print(f"{len(rows)} cases, {failed} failed -> {Path(args.output) / 'sweep.csv'}")
    return 0


def cmd_reproduce(args) -> int:
    from drake_cito.reproduce import reproduce

    task, settings = _load_checked(args)
    settings = _solver_overrides(args, settings, ("cccm",))  # reproduce solves all three
    from drake_cito.reproduce import case_tasks, failed_cases

    _in_workspace({t.beta: t for t in case_tasks(task)}.values(), settings)  # per start

    res = reproduce(engine=args.engine, output=args.output, settings=settings, task=task,
                    workers=args.workers, scheduler=args.scheduler)
    print((Path(args.output) / "table.md").read_text())
    failed = failed_cases(res)
    if failed:  # the tables are written, but the reproduction is not whole
        print(f"drake-cito reproduce: {len(failed)} of the nine cases failed (table.md "
              "names them)", file=sys.stderr)
        return 1
    return 0


def cmd_compare(args) -> int:
    from drake_cito.compare import compare

    _load_executable_result(args.result)  # bad input before any replay
    c = compare(Path(args.result), Path(args.output) if args.output else None)
    d, m = c["engines"]["drake"], c["engines"]["mujoco"]
    print(f"replay gap (Simulator vs optimizer rollout, whole trajectory): cube "
          f"{c['replay_gap_m']:.2e} m at {c['replay_gap_time_s']:.2f} s, any state "
          f"{c['replay_gap_state']:.2e} ({c['replay_gap_state_entry']} at "
          f"{c['replay_gap_state_time_s']:.2f} s); engine gap {c['engine_gap_m'] * 1e3:.2f} mm; "
          f"position error Drake {d['position_error_m']:.4f} m, MuJoCo "
          f"{m['position_error_m']:.4f} m")
    if c.get("execution"):
        _print_execution(c["execution"])
    return 0


def cmd_record(args) -> int:
    from drake_cito.recording import record

    _load_executable_result(args.result)
    out = record(Path(args.result), Path(args.output), engine=args.engine,
                 controller=args.controller)
    print(f"recording written to {out}")
    return 0


def cmd_plot(args) -> int:
    from drake_cito.plots import plot_gamma_vs_phi, plot_result
    from drake_cito.replay import drake_replay
    from drake_cito.result import decision_parameter, plan_contact_model

    info, arrays, task, settings = _load_result(args.result)
    out = Path(args.output or args.result)
    rep = drake_replay(task, settings, arrays["u"], decision_parameter(task, arrays, info),
                       arrays["x"][0], contact=plan_contact_model(task, info))
    paths = plot_result(arrays, info, out, contact_force=rep["contact_force_W"])
    paths += plot_gamma_vs_phi(out / "fig2_gamma_vs_phi")
    print("\n".join(str(p) for p in paths))
    return 0


def cmd_report(args) -> int:
    from drake_cito.report import build_report

    print(f"report written to {build_report(Path(args.source), Path(args.output))}")
    return 0


def cmd_robustness(args) -> int:
    from drake_cito.robustness_cli import robustness_command

    return robustness_command(args)


def model_script(contact_model: str, argv=None) -> int:
    """What scripts/<model>.py run: `solve` with the model fixed and out/<model> by default."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--output" not in argv:
        argv += ["--output", f"out/{contact_model}"]
    return main(["solve", "--contact-model", contact_model, *argv])


#: The handler of each subcommand ``cli_parser.build_parser`` parses.
COMMANDS = {"task": cmd_task, "zero-torque": cmd_zero_torque, "solve": cmd_solve,
            "reproduce": cmd_reproduce, "sweep": cmd_sweep, "execute": cmd_execute,
            "compare-engines": cmd_compare, "record": cmd_record, "plot": cmd_plot,
            "robustness": cmd_robustness, "report": cmd_report}


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser(description=__doc__).parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except InputError as e:  # found by validation: the user can fix it
        print(f"drake-cito: error: {e}", file=sys.stderr)
        return 2
    except RunError as e:
        print(f"drake-cito: {e}", file=sys.stderr)
        return 1
    except OSError as e:  # an output path that cannot be written, for example
        print(f"drake-cito: error: {e.strerror or e}: {e.filename or ''}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("drake-cito: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # noqa: BLE001  (a bug: the user gets a line, the log the rest)
        where = log_internal_error(argv, e)
        if where.startswith("stderr"):
            import traceback

            traceback.print_exception(e)
        first = (str(e).strip().splitlines() or [""])[0]
        print(f"drake-cito: internal error ({type(e).__name__}: {first}); the traceback is in "
              f"{where}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
