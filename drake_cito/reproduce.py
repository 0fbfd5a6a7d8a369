"""The paper's nine cases (beta = 5, 6, 7 x CCCM, SCM, VSCM), its Tables I-IV beside ours,
and its findings checked one by one."""

from __future__ import annotations

import csv
import dataclasses
import io
from pathlib import Path

from drake_cito.result import write_text
from drake_cito.settings import ENGINES, Settings
from drake_cito.task import Task

MODELS = ("cccm", "scm", "vscm")
BETAS = (7.0, 6.0, 5.0)  # rows in the paper's order: phi0 = 0.11, 0.17, 0.30
PAPER_PHI0 = {7.0: 0.11, 6.0: 0.17, 5.0: 0.30}

#: Tables I-IV of the paper: metric -> beta -> model -> value.
PAPER = {
    "physical_inaccuracy_Ns": {
        7.0: {"cccm": 0.1121, "scm": 2.0400, "vscm": 1.2137},
        6.0: {"cccm": 0.0238, "scm": 1.4914, "vscm": 1.2676},
        5.0: {"cccm": 0.0373, "scm": 0.0381, "vscm": 0.0001}},
    "position_error_m": {
        7.0: {"cccm": 0.1052, "scm": 0.0285, "vscm": 0.0185},
        6.0: {"cccm": 0.1979, "scm": 0.0318, "vscm": 0.0291},
        5.0: {"cccm": 0.1924, "scm": 0.1908, "vscm": 0.0836}},
    "orientation_error_rad": {
        7.0: {"cccm": 0.7067, "scm": 0.0238, "vscm": 0.0533},
        6.0: {"cccm": 0.4022, "scm": 0.0586, "vscm": 0.0654},
        5.0: {"cccm": 0.3475, "scm": 0.4547, "vscm": 0.0415}},
    "solve_time_s": {
        7.0: {"cccm": 43.09, "scm": 41.07, "vscm": 111.22},
        6.0: {"cccm": 44.52, "scm": 27.87, "vscm": 16.28},
        5.0: {"cccm": 112.77, "scm": 23.98, "vscm": 60.49}},
}
TITLES = {"physical_inaccuracy_Ns": "Table I: physical inaccuracy [N s]",
          "position_error_m": "Table II: final position error [m]",
          "orientation_error_rad": "Table III: final orientation error [rad]",
          "solve_time_s": "Table IV: computation time [s]"}

#: "Discovers a push": the cube ends at least this far along the goal direction [m].
PUSH_DISCOVERED_M = 0.10


def case_tasks(base: Task | None = None) -> list[Task]:
    """The nine paper cases, in the paper's row order."""
    base = base or Task()
    return [dataclasses.replace(base, beta=beta, contact_model=model)
            for beta in BETAS for model in MODELS]


def run_cases(*, engine: str, output: Path, settings: Settings, task: Task | None = None,
              workers: int = 2, scheduler: str = "local") -> dict:
    """The nine cases as a sweep (paper method); returns {(model, beta): result.json} of
    the cases that did not fail (sweep.csv says why the others did). Raises RunError
    (the sweep's) when all nine failed."""
    import json

    from drake_cito.sweep import case_name, sweep

    tasks = case_tasks(task)
    rows = sweep(tasks=tasks, settings=settings, engine=engine, method="paper",
                 output=Path(output), scheduler=scheduler, workers=workers)
    return {(t.contact_model, t.beta): json.loads(
        (Path(output) / case_name(t, engine=engine, method="paper") / "result.json").read_text())
        for t, row in zip(tasks, rows) if row["status"] != "failed"}


def failed_cases(res: dict) -> list[tuple[str, float]]:
    """The (model, beta) of the nine cases missing from `res`, in the paper's order."""
    return [(m, b) for b in BETAS for m in MODELS if (m, b) not in res]


def moved_toward_goal(task: Task, final_object_position_W) -> float:
    """How far the cube's centre moved along the task's goal direction [m] (the distance
    moved in the table plane if the goal offset is zero); final_object_position_W: (3,) m."""
    import numpy as np

    moved = np.asarray(final_object_position_W, float)[:2] - np.asarray(
        task.object_position_W, float)[:2]
    offset = np.asarray(task.goal_offset_m, float)
    norm = float(np.linalg.norm(offset))
    return float(moved @ offset / norm) if norm > 0 else float(np.linalg.norm(moved))


def findings(res: dict, *, task: Task) -> list[tuple[str, str, str]]:
    """The paper's five findings, each (claim, "held" | "not held" | "vacuous", evidence).

    res: {(model, beta): result.json} of the nine cases of `task` (its start and goal).
    A comparison "holds" only between models that pushed the cube (moved it at least
    PUSH_DISCOVERED_M toward the goal): a model that did nothing has no physical
    inaccuracy to speak of, and a finding that holds only through it is vacuous.
    """
    from drake_cito import run

    def val(metric, model, beta):
        return res[(model, beta)][metric]

    def verdict(held, pushed):
        return "vacuous" if held and not pushed else ("held" if held else "not held")

    out = []
    moved = {key: moved_toward_goal(task, r["final_object_position_W"])
             for key, r in res.items()}
    pushed = {key: m >= PUSH_DISCOVERED_M for key, m in moved.items()}
    held = all(pushed.values())
    out.append(("every model discovers a push from zero torques", verdict(held, True),
                "cube moved " + ", ".join(f"{k[0]} b={k[1]:g}: {v:.3f} m"
                                         for k, v in sorted(moved.items()))))
    limit = run.PAPER_SUCCESS_POSITION_ERROR_M
    ok = {m: all(val("position_error_m", m, b) < limit for b in BETAS) for m in MODELS}
    out.append((f"VSCM is the only model with position error < {limit:.2f} m for all beta",
                verdict(ok["vscm"] and not ok["cccm"] and not ok["scm"], True),
                ", ".join(f"{m}: {'all' if v else 'not all'}" for m, v in ok.items())))
    held = all(val("physical_inaccuracy_Ns", "cccm", b)
               <= min(val("physical_inaccuracy_Ns", m, b) for m in MODELS) for b in (6.0, 7.0))
    cccm_pushed = all(pushed[("cccm", b)] for b in (6.0, 7.0))
    out.append(("CCCM has the smallest physical inaccuracy for beta = 6 and 7",
                verdict(held, cccm_pushed),
                "" if cccm_pushed else "CCCM did not push the cube in every one of these cases"))
    held = all(val("physical_inaccuracy_Ns", "vscm", b) < val("physical_inaccuracy_Ns", "scm", b)
               for b in BETAS)
    vscm_pushed = all(pushed[("vscm", b)] for b in BETAS)
    out.append(("VSCM has less physical inaccuracy than SCM in every case",
                verdict(held, vscm_pushed), ""))
    held = all(val("solve_time_s", "scm", b) <= min(val("solve_time_s", m, b) for m in MODELS)
               for b in (5.0, 7.0))
    out.append(("SCM converges fastest except for beta = 6", verdict(held, True), ""))
    return out


def tables(res: dict, engine: str, *, task: Task | None = None) -> tuple[str, str]:
    """(table.md, table.csv) with the paper's values beside ours, cell by cell; task: the
    cases' task (its start and goal; the paper's by default). A case missing from `res`
    (failed) is named at the top, its cells read "failed" (empty in the CSV), and the
    findings, which compare all nine, are not judged."""
    failed = failed_cases(res)
    md = [f"# Reproduction of the paper's Tables I-IV ({engine} engine)", ""]
    if failed:
        md += [f"**{len(failed)} of the nine cases failed** (sweep.csv says why): "
               + ", ".join(f"{m.upper()} beta = {b:g}" for m, b in failed) + ".", ""]
    rows = []  # the CSV's: metric, beta, contact model, paper, ours
    for metric, title in TITLES.items():
        md += _metric_table(res, metric, title, rows)
    md += _execution_table(res, rows)
    md += ["## The paper's findings", ""]
    if failed:
        md += [f"Not judged: they compare all nine cases, and {len(failed)} failed.", ""]
    else:
        md += ["| finding | held here | evidence |", "|---|---|---|"]
        for claim, verdict, evidence in findings(res, task=task or Task()):
            md.append(f"| {claim} | {verdict} | {evidence} |")
            rows.append(["finding", "", claim, "", verdict])
        md.append("")
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["metric", "beta", "contact_model", "paper", "ours"])
    w.writerows(rows)
    return "\n".join(md), buf.getvalue()


def _metric_table(res: dict, metric: str, title: str, rows: list) -> list[str]:
    """One of Tables I-IV as Markdown lines; appends its cells to the CSV's rows."""
    md = [f"## {title}", "",
          "| phi0 (paper) | beta | phi0 (ours) | " + " | ".join(
              f"{m.upper()} paper | {m.upper()} ours" for m in MODELS) + " |",
          "|---" * (3 + 2 * len(MODELS)) + "|"]
    for b in BETAS:
        cells = []
        for m in MODELS:
            paper, ours = PAPER[metric][b][m], res.get((m, b), {}).get(metric)
            cells += [f"{paper:.4g}", "failed" if ours is None else f"{ours:.4g}"]
            rows.append([metric, b, m, paper, "" if ours is None else ours])
        # phi0 depends on beta alone: any solved case of this beta has it
        phi0 = next((res[(m, b)]["phi0"] for m in MODELS if (m, b) in res), None)
        md.append(f"| {PAPER_PHI0[b]} | {b:g} | {'failed' if phi0 is None else f'{phi0:.3f}'}"
                  " | " + " | ".join(cells) + " |")
    return md + [""]


def _execution_table(res: dict, rows: list) -> list[str]:
    """The execution errors per case and engine as Markdown lines; appends them to the
    CSV's rows."""
    md = ["## Execution error [m]: the plan played with the virtual force off, Drake / MuJoCo",
          "", "| beta | " + " | ".join(f"{m.upper()} Drake | {m.upper()} MuJoCo"
                                      for m in MODELS) + " |",
          "|---" * (1 + 2 * len(MODELS)) + "|"]
    for b in BETAS:
        cells = []
        for m in MODELS:
            for e in ENGINES:
                if (m, b) not in res:
                    cells.append("failed")
                    rows.append(["execution_error_m", b, f"{m} {e}", "", ""])
                    continue
                err = res[(m, b)].get("execution", {}).get(e, {}).get(
                    "execution_error_m", float("nan"))
                cells.append(f"{err:.4g}")
                rows.append(["execution_error_m", b, f"{m} {e}", "", err])
        md.append(f"| {b:g} | " + " | ".join(cells) + " |")
    return md + [""]


def reproduce(*, engine: str, output: Path, settings: Settings, task: Task | None = None,
              workers: int = 2, scheduler: str = "local") -> dict:
    """Runs the nine cases and writes table.md and table.csv into `output` (with the
    failed cases named, if any: ``tables``); returns run_cases's results.

    Every beta's start is checked first (joint limits, collision): ValueError names it.
    When all nine cases fail, RunError (nothing but sweep.csv and sweep.png written).
    """
    from drake_cito.describe import describe
    from drake_cito.task import validate_task

    for beta in BETAS:
        describe(validate_task(dataclasses.replace(task or Task(), beta=beta)), settings)
    output = Path(output)
    output.mkdir(parents=True, exist_ok=True)
    res = run_cases(engine=engine, output=output, settings=settings, task=task,
                    workers=workers, scheduler=scheduler)
    md, table_csv = tables(res, engine, task=task)
    write_text(output / "table.md", md)
    write_text(output / "table.csv", table_csv)
    figures(output, res, task, engine=engine)
    return res


def figures(output: Path, res: dict, task: Task | None = None, *, engine: str) -> None:
    """The paper's Fig. 2 and Fig. 7 and the own figures of each case in `res` (the
    solved ones; run_cases's keys), under `output`."""
    import numpy as np

    from drake_cito.plots import plot_gamma_vs_phi, plot_k_trajectories, plot_result
    from drake_cito.replay import drake_replay
    from drake_cito.result import decision_parameter, load_result, plan_contact_model
    from drake_cito.sweep import case_name

    output = Path(output)
    plot_gamma_vs_phi(output / "fig2_gamma_vs_phi")
    series = {}
    for beta in BETAS:
        for model in MODELS:
            if (model, beta) not in res:
                continue
            d = output / case_name(dataclasses.replace(task or Task(), beta=beta,
                                                       contact_model=model),
                                   engine=engine, method="paper")
            info, arrays, case_task, settings = load_result(d)
            rep = drake_replay(case_task, settings, arrays["u"],
                               decision_parameter(case_task, arrays, info), arrays["x"][0],
                               contact=plan_contact_model(case_task, info))
            plot_result(arrays, info, d, contact_force=rep["contact_force_W"])
            if model == "vscm":
                k = arrays["k"]
                series[f"phi0 = {PAPER_PHI0[beta]} m (beta = {beta:g})"] = (
                    arrays["t_ctrl"], np.append(k, k[-1]))
    plot_k_trajectories(series, output / "fig7_k_trajectories")
