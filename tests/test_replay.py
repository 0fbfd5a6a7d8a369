"""Engine comparison, recordings, figures and the report, on a short solve."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drake_cito.settings import Settings, SolverSettings
from drake_cito.task import Task


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    """A VSCM beta = 7 result after a few SNOPT iterations on Drake (the arm moves)."""
    from drake_cito.run import run

    out = tmp_path_factory.mktemp("vscm7")
    settings = Settings(solver=SolverSettings(max_iterations=3))
    run(task=Task(beta=7.0, contact_model="vscm"), settings=settings, engine="drake",
        method="paper", output=out, progress=False)
    return out


def _figures(monkeypatch) -> dict:
    """{file stem: figure} of every figure plots.py saves from now on (read back from its
    matplotlib objects once written)."""
    import drake_cito.plots as plots

    saved, save = {}, plots._save

    def spy(fig, stem):
        saved[Path(stem).name] = fig
        return save(fig, stem)

    monkeypatch.setattr(plots, "_save", spy)
    return saved


def _yaw(x: np.ndarray) -> np.ndarray:
    """The cube's yaw (K,) [rad] from the canonical states' unit quaternions (w, x, y, z)."""
    w, a, b, c = x[:, 7:11].T
    return np.arctan2(2 * (w * c + a * b), 1 - 2 * (b * b + c * c))


def test_simulator_replay_matches_the_optimizer_rollout(solved, tmp_path, monkeypatch):
    from drake_cito.compare import compare

    figures = _figures(monkeypatch)
    c = compare(solved, tmp_path)
    # Same physics, different code path (LeafSystem + spatial force vs generalized forces).
    assert c["replay_gap_m"] < 1e-3
    assert c["engine_gap_m"] < 0.05
    assert set(c["engines"]) == {"drake", "mujoco"}
    # The written files hold these numbers: the gaps and final poses again from the npz.
    import numpy as np

    from drake_cito.compare import replay_gap
    from drake_cito.result import load_result

    assert json.loads((tmp_path / "comparison.json").read_text()) == json.loads(json.dumps(c))
    z = np.load(tmp_path / "comparison.npz")
    _, arrays, _, _ = load_result(solved)  # solved on Drake: its rollout is the optimizer's
    assert replay_gap(z["t"], z["x_drake"], arrays["x"])["replay_gap_m"] == c["replay_gap_m"]
    assert np.linalg.norm(z["x_drake"][-1, 11:14] - z["x_mujoco"][-1, 11:14]) == \
        pytest.approx(c["engine_gap_m"], rel=1e-12)
    for name in ("drake", "mujoco"):
        assert z[f"x_{name}"][-1, 11:14].tolist() == pytest.approx(
            c["engines"][name]["final_object_position_W"], abs=1e-12)
        # A paper plan (virtual force on) is replayed as solved: from the result's x[0].
        np.testing.assert_allclose(z[f"x_{name}"][0], arrays["x"][0], rtol=0, atol=1e-12)
    # The figure draws these runs: per engine the cube's x, y and yaw over the replay's
    # time, and the goal's x.
    x_axis, y_axis, yaw_axis = figures["comparison"].axes
    for i, name in enumerate(("drake", "mujoco")):
        x = z[f"x_{name}"]
        for ax, want in ((x_axis, x[:, 11]), (y_axis, x[:, 12]), (yaw_axis, _yaw(x))):
            line = ax.get_lines()[i]
            assert line.get_label() == name
            np.testing.assert_array_equal(line.get_xdata(), z["t"])
            np.testing.assert_allclose(line.get_ydata(), want, rtol=0, atol=1e-12)
    goal = x_axis.get_lines()[-1]
    assert goal.get_label() == "goal"
    assert goal.get_ydata()[0] == Task(beta=7.0).goal_position_W()[0]
    assert (tmp_path / "comparison.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_no_force_simulator_is_the_engines_execution(engines):
    """execute's Drake Simulator (the LeafSystem controller, gamma = 0) and the Drake
    engine's own no-force rollout are the same physics by two code paths; on the scripted
    push, where contact moves the cube 0.15 m, they agree to 9e-12 (measured, any state
    entry) over the whole second."""
    import numpy as np

    from drake_cito.contact import NoForce
    from drake_cito.replay import drake_replay
    from drake_cito.rollout import rollout

    N, SPC = 20, 5
    u = np.zeros((N, 7))
    u[:10, 1], u[:10, 3] = 4.0, -4.0
    u[10:14, 1], u[10:14, 3] = -4.0, 4.0
    task, settings = Task(beta=7.0), Settings()
    r = rollout(engines["drake"], NoForce(), u, steps_per_control=SPC)
    sim = drake_replay(task, settings, u, None, r.x[0], contact=NoForce())
    assert np.linalg.norm(r.x[-1, 11:14] - r.x[0, 11:14]) > 0.1
    assert np.abs(sim["x"] - r.x).max() < 1e-9
    eng = engines["drake"]
    first = next(t for t, x in zip(r.t, r.x) if eng.robot_touches_cube(eng.from_canonical(x)))
    assert sim["contact_time_s"] == pytest.approx(first, abs=1e-9)
    assert settings.time_step_s * np.abs(sim["contact_force_W"][:, 0]).sum() > 0.02  # N s


def test_recording_is_self_contained_html(solved, tmp_path):
    import base64
    import re
    import struct

    from drake_cito.recording import record

    out = record(solved, tmp_path / "rec.html", engine="both")
    text = out.read_text()
    assert text.startswith("<!DOCTYPE html>") or "<html" in text[:200]
    assert 1e6 < len(text) < 2e7
    assert 'src="http' not in text and "src='http" not in text  # nothing fetched
    # The page replays meshcat's own commands (msgpack, base64): both scenes with their
    # goal overlays, the goal where the task puts it, the force arrows, and the animation.
    commands = b"".join(base64.b64decode(c) for c in re.findall(
        r"data:application/octet-binary;base64,([A-Za-z0-9+/]+=*)", text))
    for path in (b"/drake/overlay/goal", b"/mujoco/overlay/goal",
                 b"/drake/overlay/virtual_force", b"/drake/overlay/contact_force"):
        assert path in commands, path
    goal = Task(beta=7.0).goal_position_W()
    assert all(struct.pack(">d", v) in commands for v in goal)  # msgpack float64
    assert b"set_animation" in commands


def test_plots_and_report(solved, tmp_path, monkeypatch):
    """plot draws the result's own arrays (the figures read back from their matplotlib
    objects): gamma over time, the cube's position and yaw, discovery's cost per evaluation
    and its running best, the paper's Fig. 2 from its formula; report embeds them."""
    import base64

    from drake_cito.cli import main
    from drake_cito.result import load_result

    case = tmp_path / "case"
    shutil.copytree(solved, case)
    figures = _figures(monkeypatch)
    assert main(["plot", "--result", str(case)]) == 0
    info, arrays, _, _ = load_result(case)
    t, x = arrays["t"], arrays["x"]
    assert sorted(figures) == ["cost", "cube_pose", "fig2_gamma_vs_phi", "forces"]
    (ax,) = figures["forces"].axes
    gamma, contact = ax.get_lines()
    np.testing.assert_array_equal(gamma.get_xdata(), t[:-1])
    np.testing.assert_array_equal(gamma.get_ydata(), arrays["gamma_sim"])
    assert contact.get_ydata().shape == t[:-1].shape and contact.get_ydata().min() >= 0
    assert ax.get_title() == "VSCM beta = 7 (drake)"
    position, orientation = figures["cube_pose"].axes
    for i, line in enumerate(position.get_lines()):
        np.testing.assert_array_equal(line.get_ydata(), x[:, 11 + i])
    assert [ln.get_label() for ln in position.get_lines()] == ["x", "y", "z"]
    yaw = orientation.get_lines()[2]
    assert yaw.get_label() == "yaw"
    np.testing.assert_allclose(yaw.get_ydata(), _yaw(x), rtol=0, atol=1e-12)
    (ax,) = figures["cost"].axes
    hist = arrays["discovery_cost_history"]
    costs, best = ax.get_lines()
    np.testing.assert_array_equal(costs.get_xdata(), hist[:, 0])
    np.testing.assert_array_equal(costs.get_ydata(), hist[:, 2])
    running = [min(hist[: i + 1, 2]) for i in range(len(hist))]
    np.testing.assert_array_equal(best.get_ydata(), running)
    assert ax.get_title().startswith(f"discovery ({info['discovery']['solver']})")
    (ax,) = figures["fig2_gamma_vs_phi"].axes
    curves = ax.get_lines()
    assert len(curves) == 6  # k = 10, 50, 100 N for c = 1e3 and 5e3 N/m
    for line in curves:  # gamma = k exp(-(c / k) phi), labelled "k = .. N, c = .. N/m"
        k, c = (float(s.split(" = ")[1].split()[0]) for s in line.get_label().split(", "))
        np.testing.assert_allclose(line.get_ydata(), k * np.exp(-(c / k) *
                                                                line.get_xdata()),
                                   rtol=1e-12)
    for stem in figures:
        assert (case / f"{stem}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (case / f"{stem}.pdf").read_bytes()[:5] == b"%PDF-"
    assert not [p for p in case.iterdir() if p.name.endswith(".tmp")]
    assert main(["report", "--from", str(tmp_path), "--output", str(tmp_path / "r.html")]) == 0
    page = (tmp_path / "r.html").read_text()
    for stem in ("forces", "cube_pose", "cost"):  # the report carries these very figures
        assert base64.b64encode((case / f"{stem}.png").read_bytes()).decode() in page, stem
    # It leads with the result: the execution table comes before any figure.
    assert page.index("Execution") < page.index("data:image/png")
    assert "execution error Drake / MuJoCo" in page


def _cli(*args):
    p = subprocess.run([sys.executable, "-m", "drake_cito.cli", *args], capture_output=True,
                       text=True, timeout=300)
    return p.returncode, p.stderr


def test_bad_result_directories(solved, tmp_path):
    code, err = _cli("compare-engines", "--result", str(tmp_path))
    assert code == 2 and "no result" in err and "Traceback" not in err
    broken = tmp_path / "broken"
    shutil.copytree(solved, broken)
    (broken / "trajectory.npz").write_bytes(b"not a zip")
    code, err = _cli("record", "--result", str(broken), "--output", str(tmp_path / "x.html"))
    assert code == 2 and "corrupt" in err and "Traceback" not in err
    old = tmp_path / "old"
    shutil.copytree(solved, old)
    info = json.loads((old / "result.json").read_text())
    info["task_version"] = 0
    (old / "result.json").write_text(json.dumps(info))
    code, err = _cli("plot", "--result", str(old))
    assert code == 2 and "task version" in err and "Traceback" not in err
    # A trajectory without the plan (u) or with another horizon is not a result either:
    # every command that plays the plan, and the oracle script, say so in one line.
    for name, keep in (("planless", lambda k: k != "u"), ("short", None)):
        bad = tmp_path / name
        shutil.copytree(solved, bad)
        with np.load(bad / "trajectory.npz") as z:
            arrays = {k: z[k] for k in z.files if keep is None or keep(k)}
        if keep is None:
            arrays["u"] = arrays["u"][:-1]
        np.savez_compressed(bad / "trajectory.npz", **arrays)
        code, err = _cli("robustness", "--result", str(bad), "--samples", "1")
        assert code == 2 and "holds no plan" in err and "Traceback" not in err, err
    p = subprocess.run([sys.executable, str(Path(__file__).parents[1] / "scripts" /
                                            "mpc_oracle.py"), "--result",
                        str(tmp_path / "planless"), "--samples", "1"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 2 and "holds no plan" in p.stderr and "Traceback" not in p.stderr


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (.ci/run installs it)")
def test_recording_and_report_render_in_a_real_browser(solved, tmp_path):
    from drake_cito.recording import record
    from drake_cito.report import build_report

    pytest.importorskip("matplotlib")
    from matplotlib.image import imread

    rec = record(solved, tmp_path / "rec.html", engine="drake")
    report = build_report(solved, tmp_path / "report.html")
    for page, name in ((rec, "rec"), (report, "report")):
        shot = tmp_path / f"{name}.png"
        # Headless Chromium hung once in about a dozen runs on a loaded 2-core machine (no
        # output after 120 s; the same page rendered in 12 s on the next try): a second
        # attempt with a fresh profile, then the assertions below decide.
        for attempt in range(2):
            try:
                subprocess.run(
                    [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                     "--no-first-run", "--disable-background-networking",
                     "--disable-component-update", "--disable-sync",
                     f"--user-data-dir={tmp_path / f'profile_{name}_{attempt}'}",
                     "--window-size=800,600", "--virtual-time-budget=8000",
                     f"--screenshot={shot}", page.resolve().as_uri()],
                    capture_output=True, timeout=120, check=False)
                break
            except subprocess.TimeoutExpired:
                shot.unlink(missing_ok=True)
        assert shot.is_file(), f"no screenshot of {page}"
        pixels = imread(shot)[..., :3]
        # A rendered page is not one colour: the 3D canvas draws the arm, cube and table.
        assert pixels.reshape(-1, 3).std(axis=0).max() > 0.02
