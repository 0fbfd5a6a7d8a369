"""A solve owns its result directory, and the report shows what belongs to its result.

A solve removes every file the package writes into a result directory
(``result.RESULT_DIR_FILES``) before it writes its own; the report shows a robustness.json
beside a result.json only if it records that result's plan_id, and draws its figure across
the page, outside the grid of the other figures.
"""

import json
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from drake_cito.cli import main
from drake_cito.report import build_report
from drake_cito.settings import Settings
from drake_cito.task import Task

ROBUSTNESS_HEADING = "Robustness: each plan executed in perturbed worlds"


def _solve(out: Path, settings_yaml: Path, beta: float) -> dict:
    """The paper method, one SNOPT iteration on MuJoCo, into out: its result.json."""
    code = main(["solve", "--contact-model", "vscm", "--beta", f"{beta:g}", "--engine",
                 "mujoco", "--method", "paper", "--max-iterations", "1", "--no-robustness",
                 "--settings", str(settings_yaml), "--output", str(out)])
    assert code == 0
    return json.loads((out / "result.json").read_text())


def _robustness(result: Path) -> dict:
    assert main(["robustness", "--result", str(result), "--samples", "1", "--engine",
                 "mujoco", "--quiet"]) == 0
    return json.loads((result / "robustness.json").read_text())


class _Figures(HTMLParser):
    """Each <figure> of a page: (its class, the classes of the elements around it,
    its caption)."""

    def __init__(self):
        super().__init__()
        self.stack, self.figures, self._caption = [], [], False

    def handle_starttag(self, tag, attrs):
        cls = dict(attrs).get("class") or ""
        if tag == "figure":
            self.figures.append([cls, [c for _, c in self.stack], ""])
        self._caption = tag == "figcaption"
        if tag not in ("img", "meta"):  # the void elements the report writes
            self.stack.append((tag, cls))

    def handle_endtag(self, tag):
        while self.stack and self.stack.pop()[0] != tag:
            pass
        self._caption = False

    def handle_data(self, data):
        if self._caption:
            self.figures[-1][2] += data


def _figures(page: str) -> dict:
    parser = _Figures()
    parser.feed(page)
    return {caption: (cls, around) for cls, around, caption in parser.figures}


def test_a_second_solve_leaves_nothing_of_the_first(tmp_path):
    """Solve, test the plan's robustness, leave what plot, compare-engines, record and
    report write; solve another case into the same directory: of the first run nothing
    stays (a file of the user's own does), and the report shows no robustness until the
    second plan's is run, which it then shows. The first run's robustness.json used to
    survive, and the report showed it as the second plan's."""
    (tmp_path / "s.yaml").write_text("workers: 1\n")
    d = tmp_path / "out"
    first = _solve(d, tmp_path / "s.yaml", beta=7)
    rob = _robustness(d)
    assert ROBUSTNESS_HEADING in build_report(d, d / "report.html").read_text()
    made_of_it = ["forces.png", "cube_pose.pdf", "comparison.json", "comparison.npz",
                  "recording.html", "recording_mpc.html", ".result.json.abc.tmp"]
    for name in made_of_it:
        (d / name).write_bytes(b"an earlier run's")
    (d / "notes.txt").write_text("the user's own\n")
    second = _solve(d, tmp_path / "s.yaml", beta=6)
    left = sorted(p.name for p in d.iterdir())
    assert left == ["notes.txt", "result.json", "settings.yaml", "solver.log", "task.yaml",
                    "trajectory.npz"]
    page = build_report(d, tmp_path / "report.html").read_text()
    assert ROBUSTNESS_HEADING not in page and "robustness.png" not in page
    # robustness.json names the plan it tested as result.json does
    assert rob["plan_id"] == first["plan_id"] != second["plan_id"]
    rob = _robustness(d)
    assert rob["plan_id"] == second["plan_id"]
    page = build_report(d, tmp_path / "report.html").read_text()
    assert ROBUSTNESS_HEADING in page and "Left off" not in page
    assert _figures(page)["out/robustness.png"][0] == "full-width"


def _zero_torque_result(out: Path, settings: Settings | None = None) -> tuple[Task, Settings]:
    """A complete result directory of beta = 7 with the zero-torque plan (default
    settings unless given)."""
    from drake_cito.result import RESULT_KEYS, write_result

    task, settings = Task(beta=7.0), settings or Settings()
    summary = {k: 0 for k in RESULT_KEYS if k != "engine"}
    summary.update(contact_model=task.contact_model, beta=task.beta)
    write_result(out, task=task, settings=settings, engine="mujoco", summary=summary,
                 arrays={"u": np.zeros((task.num_control_steps, 7))})
    return task, settings


def _write_robustness(out: Path, task, settings, u) -> dict:
    """robustness.json and robustness.png of plan u in out (one MuJoCo sample)."""
    from drake_cito.robustness import robustness, write_robustness
    from drake_cito.robustness_plot import plot_robustness

    res = robustness(task=task, settings=settings, plan_u=u, engines=("mujoco",), samples=1)
    write_robustness(out, {**res, "result": out.name})
    plot_robustness(res, out / "robustness.png", tolerance_m=task.success_tolerance_m)
    return res


def test_the_report_leaves_off_a_robustness_file_of_another_plan(tmp_path, b7_plan):
    """A result of the zero-torque plan with, beside it, the robustness of the b7 plan
    (the same task and settings): the report leaves that file and its figure off and
    says so; with the zero-torque plan's own robustness it shows it. In that sample the
    b7 plan's open loop ends 6.0 cm from the goal (measured 0.06033 m in the default
    world's 2 ms physics, the commit after 51302ae; 0.04125 m when the worlds stepped at
    10 ms); with zero torques
    the cube stays where the sample shifted it, 0.25 m before the goal."""
    d = tmp_path / "zero"
    task, settings = _zero_torque_result(d)
    other = _write_robustness(d, task, settings, b7_plan)
    worst = other["summary"]["mujoco"]["open-loop"]["worst_error_m"]
    assert worst == pytest.approx(0.06033, abs=1e-3)
    page = build_report(d, tmp_path / "report.html").read_text()
    assert "Left off, not recorded as of the plan of the result beside them: " \
        "robustness.json" in page
    assert f"<td>{worst:.4f}</td>" not in page and "zero/robustness.png" not in page
    own = _write_robustness(d, task, settings, np.zeros((task.num_control_steps, 7)))
    zero = own["summary"]["mujoco"]["open-loop"]["worst_error_m"]
    shift = own["per_sample"][0]["perturbation"]["cube_shift_W"]  # (1.4, -2.3) mm
    # measured 0.2486411 m, the shifted start's distance 0.2486410 m
    assert zero == pytest.approx(np.linalg.norm(np.subtract(task.goal_offset_m, shift)),
                                 abs=1e-5)
    page = build_report(d, tmp_path / "report.html").read_text()
    assert "Left off" not in page and f"<td>{zero:.4f}</td>" in page
    assert "zero/robustness.png" in page


def test_the_plan_id_is_of_the_plan_and_the_task(tmp_path):
    """result.json's plan_id is that of the plan and task load_result reads back; one ulp
    in one torque or another beta changes it, another solver does not."""
    import dataclasses

    from drake_cito.result import load_result, plan_id

    task, settings = _zero_torque_result(tmp_path / "zero")
    info, arrays, t, _ = load_result(tmp_path / "zero")
    zeros = np.zeros((task.num_control_steps, 7))
    assert info["plan_id"] == plan_id(arrays["u"], t) == plan_id(zeros, task)
    nudged = zeros.copy()
    nudged[3, 2] = np.nextafter(0.0, 1.0)
    assert len({info["plan_id"], plan_id(nudged, task), plan_id(zeros, Task(beta=6.0))}) == 3
    ddp = dataclasses.replace(settings, solver=dataclasses.replace(settings.solver,
                                                                   solver="ddp"))
    _zero_torque_result(tmp_path / "ddp", settings=ddp)
    assert json.loads((tmp_path / "ddp" / "result.json").read_text())["plan_id"] \
        == info["plan_id"]


def test_the_robustness_figure_spans_the_page_outside_the_figures_grid(tmp_path, b7_plan):
    """robustness.png is drawn across the page (class full-width, width 100 %) in the
    robustness section, not in a column of the figures' two-column grid, where the other
    figures are; it used to be one of them, squeezed into a column."""
    from drake_cito.plots import plot_gamma_vs_phi

    d = tmp_path / "zero"
    task, settings = _zero_torque_result(d)
    _write_robustness(d, task, settings, np.zeros((task.num_control_steps, 7)))
    plot_gamma_vs_phi(d / "fig2_gamma_vs_phi")
    page = build_report(d, tmp_path / "report.html").read_text()
    figures = _figures(page)
    assert set(figures) == {"zero/robustness.png", "zero/fig2_gamma_vs_phi.png"}
    cls, around = figures["zero/robustness.png"]
    assert cls == "full-width" and "figures" not in around
    cls, around = figures["zero/fig2_gamma_vs_phi.png"]
    assert cls == "" and "figures" in around
    assert page.index(ROBUSTNESS_HEADING) < page.index('alt="robustness"') \
        < page.index("<h2>Figures</h2>")
    from drake_cito.report import STYLE

    assert ".figures{display:grid;grid-template-columns:repeat(2,minmax(0,1fr))" in STYLE
    assert "figure.full-width img{width:100%}" in STYLE


@pytest.mark.slow
def test_every_file_the_commands_write_is_in_the_list_a_solve_clears(tmp_path):
    """solve, plot, compare-engines, record, robustness and report into one directory:
    every file they write there is one of ``RESULT_DIR_FILES``, so that the next solve
    removes it (and the next solve does)."""
    from drake_cito.result import result_dir_files

    (tmp_path / "s.yaml").write_text("workers: 1\n")
    d = tmp_path / "out"
    _solve(d, tmp_path / "s.yaml", beta=7)
    for argv in (["plot", "--result", str(d)], ["compare-engines", "--result", str(d)],
                 ["record", "--result", str(d), "--engine", "mujoco",
                  "--output", str(d / "recording.html")],
                 ["report", "--from", str(d), "--output", str(d / "report.html")]):
        assert main(argv) == 0, argv
    _robustness(d)
    written = sorted(d.iterdir())
    assert len(written) == 22  # 5 of solve, 3 of robustness, 4 + 8 + 1 + 1 of the others
    assert result_dir_files(d) == written
    _solve(d, tmp_path / "s.yaml", beta=7)
    assert sorted(p.name for p in d.iterdir()) == [
        "result.json", "settings.yaml", "solver.log", "task.yaml", "trajectory.npz"]
