"""The command line's robustness parts: the `robustness` subcommand and `solve`'s small set
(kept here so that cli.py stays short; cli.py owns the parser and main)."""

import argparse
import math
from pathlib import Path

from drake_cito.settings import ENGINES


def solve_robustness(args, task, settings) -> None:
    """solve's small robustness set on its result (open loop, both engines; --no-robustness
    skips it): robustness.json beside it."""
    from drake_cito.result import load_result
    from drake_cito.robustness import (
        SOLVE_SAMPLES,
        regime_line,
        robustness,
        table,
        write_robustness,
    )

    info, arrays, _, _ = load_result(Path(args.output))
    print(f"robustness: {SOLVE_SAMPLES} perturbed worlds per engine, open loop "
          f"(--no-robustness skips this)", flush=True)
    res = robustness(task=task, settings=settings, plan_u=arrays["u"],
                     controllers=["open-loop"], samples=SOLVE_SAMPLES, seed=0)
    res.update(_tested(args.output, info))
    write_robustness(Path(args.output), res)
    print(f"{regime_line(res)}\n{table(res)}")


def _tested(result_dir, info: dict) -> dict:
    """Which result robustness.json's plan came from (besides its plan_id): the result
    directory's name and the stage that made the plan."""
    return {"result": Path(result_dir).name, "produced_by": info.get("produced_by")}


def write_robustness_files(out: Path, res: dict, *, markdown: str,
                           tolerance_m: float) -> list[Path]:
    """The robustness command's files in out: robustness.json (res), robustness.png (its
    figure, the tolerance circle of radius tolerance_m [m]) and robustness.md (the text
    markdown); returns their paths."""
    from drake_cito.result import write_text
    from drake_cito.robustness import write_robustness
    from drake_cito.robustness_plot import plot_robustness

    path = write_robustness(out, res)
    png = plot_robustness(res, out / "robustness.png", tolerance_m=tolerance_m)
    write_text(out / "robustness.md", markdown)
    return [path, png, out / "robustness.md"]


def robustness_scale(text: str) -> float:
    """argparse type of --scales: a finite number >= 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a scale must be a number, got {text!r}") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"a scale must be finite and >= 0, got {text!r}")
    return value


def robustness_command(args) -> int:
    """`drake-cito robustness`: runs the test on a result (for a throw with its ceilings:
    ``ceilings.py``), writes robustness.json, .md and .png, prints the table (and with
    --json the summary line last)."""
    from drake_cito.ceilings import throw_ceiling
    from drake_cito.control.reach import check_in_workspace
    from drake_cito.errors import checking_input
    from drake_cito.perturbation import check_sampling, load_perturbations
    from drake_cito.result import load_result
    from drake_cito.robustness import (
        ceiling_line,
        json_line,
        progress,
        regime_line,
        robustness,
        table,
    )

    with checking_input():  # the ranges, the draw and the result: bad input, one line, exit 2
        perturbations = load_perturbations(args.perturbations)
        info, arrays, task, settings = load_result(Path(args.result))
        check_sampling(args.samples, args.seed, prefix="--")
    check_in_workspace(task=task, settings=settings)  # a goal outside it: bad input
    out = Path(args.output or args.result)
    out.mkdir(parents=True, exist_ok=True)
    engines = ENGINES if args.engine == "both" else (args.engine,)
    controllers = list(dict.fromkeys(args.controller))
    res = robustness(task=task, settings=settings, plan_u=arrays["u"],
                     controllers=controllers, engines=engines, samples=args.samples,
                     seed=args.seed, perturbations=perturbations,
                     planner_engine=args.planner_engine, scales=args.scales,
                     say=None if args.quiet else progress)
    ceiling = throw_ceiling(res, task=task, settings=settings, plan_u=arrays["u"],
                            say=None if args.quiet else progress)
    if ceiling is not None:
        res["ceiling"] = ceiling
    res.update(_tested(args.result, info))  # the push controller's rows ignore the plan
    text = (f"Robustness of {Path(args.result).name}: {args.samples} perturbed worlds per "
            f"engine, seed {args.seed}\n\n{regime_line(res)}\n\n{table(res)}\n"
            + (f"\n{ceiling_line(res)}\n" if ceiling_line(res) else ""))
    paths = write_robustness_files(out, res, markdown=text, tolerance_m=task.success_tolerance_m)
    print(text)
    print("-> " + ", ".join(str(p) for p in paths))
    if args.json:
        print(json_line(res))
    return 0
