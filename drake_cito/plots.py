"""Figures (matplotlib, PNG and PDF): the paper's Fig. 2 and Fig. 7, and per-result plots."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from drake_cito.engines.base import object_pose_series  # noqa: E402
from drake_cito.result import atomic_write  # noqa: E402


def _save(fig, stem: Path) -> list[Path]:
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = [stem.with_suffix(".png"), stem.with_suffix(".pdf")]
    for path in paths:  # through a temporary file: never a half-written figure
        atomic_write(path, lambda f, fmt=path.suffix[1:]: fig.savefig(
            f, format=fmt, dpi=120, bbox_inches="tight"))
    plt.close(fig)
    return paths


def plot_gamma_vs_phi(stem: Path) -> list[Path]:
    """Paper Fig. 2: gamma = k exp(-(c/k) phi) for c = 1e3 and 5e3 N/m and several k."""
    phi = np.linspace(-0.01, 0.3, 400)
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for c, style in ((1e3, "--"), (5e3, "-")):
        for k in (10.0, 50.0, 100.0):
            ax.plot(phi, k * np.exp(-(c / k) * phi), style, label=f"k = {k:g} N, c = {c:g} N/m")
    ax.set_xlabel("phi [m]")
    ax.set_ylabel("gamma [N]")
    ax.set_ylim(0, 120)
    ax.legend(fontsize=7)
    ax.set_title("Virtual normal force against distance")
    return _save(fig, stem)


def plot_k_trajectories(series: dict, stem: Path) -> list[Path]:
    """Paper Fig. 7: VSCM stiffness k_l per control step; series maps a label to (t, k)."""
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for label, (t, k) in series.items():
        ax.step(t, k, where="post", label=label)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("k [N]")
    ax.set_ylim(-5, 105)
    ax.legend()
    ax.set_title("VSCM stiffness found by the optimizer")
    return _save(fig, stem)


def plot_engines(t: np.ndarray, poses: dict, goal: np.ndarray, stem: Path) -> list[Path]:
    """Cube x, y and yaw over time in each engine."""
    fig, axes = plt.subplots(3, 1, figsize=(6, 6), sharex=True)
    for name, pose in poses.items():
        axes[0].plot(t, pose["p_WO"][:, 0], label=name)
        axes[1].plot(t, pose["p_WO"][:, 1], label=name)
        axes[2].plot(t, pose["rpy_WO"][:, 2], label=name)
    axes[0].axhline(goal[0], color="k", lw=0.8, ls=":", label="goal")
    axes[0].set_ylabel("x [m]")
    axes[1].set_ylabel("y [m]")
    axes[2].set_ylabel("yaw [rad]")
    axes[2].set_xlabel("t [s]")
    axes[0].legend()
    axes[0].set_title("The cube in both engines under the same controls")
    return _save(fig, stem)


def plot_result(arrays: dict, info: dict, out_dir: Path, contact_force=None) -> list[Path]:
    """gamma and the actual contact force over time, the cube's pose, cost per evaluation."""
    out_dir = Path(out_dir)
    t = arrays["t"]
    paths = []
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(t[:-1], arrays["gamma_sim"], label="virtual force gamma")
    if contact_force is not None:
        ax.plot(t[:-1], np.linalg.norm(contact_force, axis=1), label="robot-cube contact force")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("force [N]")
    ax.legend()
    ax.set_title(f"{info['contact_model'].upper()} beta = {info['beta']:g} ({info['engine']})")
    paths += _save(fig, out_dir / "forces")
    fig, axes = plt.subplots(2, 1, figsize=(6, 5), sharex=True)
    pose = object_pose_series(arrays["x"])
    for i, name in enumerate("xyz"):
        axes[0].plot(t, pose["p_WO"][:, i], label=name)
    axes[0].set_ylabel("cube position [m]")
    axes[0].legend()
    for i, name in enumerate(("roll", "pitch", "yaw")):
        axes[1].plot(t, pose["rpy_WO"][:, i], label=name)
    axes[1].set_ylabel("cube orientation [rad]")
    axes[1].set_xlabel("t [s]")
    axes[1].legend()
    paths += _save(fig, out_dir / "cube_pose")
    # Discovery's evaluations (results before the "discovery" block call it cost_history).
    hist = arrays.get("discovery_cost_history", arrays.get("cost_history"))
    fig, ax = plt.subplots(figsize=(6, 3.5))
    if hist.size:
        ax.semilogy(hist[:, 0], hist[:, 2], ".", ms=3, label="cost")
        ax.semilogy(hist[:, 0], np.fmin.accumulate(hist[:, 2]), label="best")
    d = info.get("discovery", info)
    # SNOPT and Ipopt evaluate cost and gradient together; DDP's rows are its rollouts.
    ax.set_xlabel("rollout" if d.get("solver") == "ddp" else "cost-and-gradient evaluation")
    ax.set_ylabel("discovery's cost")
    ax.set_title(f"discovery ({d.get('solver', '?')}); the reported plan: "
                 f"{info.get('produced_by', 'discovery')}", fontsize=9)
    ax.legend()
    paths += _save(fig, out_dir / "cost")
    return paths


def sweep_figure(rows: list[dict], engine: str):
    """The figure of plot_sweep: a panel per contact model (rows) and beta (columns), each
    case a point at its goal offset [m] coloured by its execution error in `engine` [m]
    and labelled with it in mm (grey cross: failed; red diamond: an execution that did not
    stay finite, left out of the colour scale). Axis labels are shared, on the outer
    panels only, so no label reaches into a neighbouring panel."""
    models = sorted({r["contact_model"] for r in rows})
    betas = sorted({r["beta"] for r in rows})
    key = f"execution_error_m_{engine}"
    errs = [r[key] for r in rows if r.get(key) is not None and np.isfinite(r[key])]
    vmax = max(errs) if errs else 1.0
    fig, axes = plt.subplots(len(models), len(betas), sharex=True, sharey=True,
                             squeeze=False, layout="constrained",
                             figsize=(1.0 + 3.0 * len(betas), 0.8 + 2.6 * len(models)))
    sc = None
    for i, model in enumerate(models):
        for j, b in enumerate(betas):
            ax = axes[i][j]
            sub = [r for r in rows if r["contact_model"] == model and r["beta"] == b]
            ok = [r for r in sub if r.get(key) is not None and np.isfinite(r[key])]
            bad = [r for r in sub if r.get(key) is None]
            blown = [r for r in sub if r.get(key) is not None and not np.isfinite(r[key])]
            if ok:
                sc = ax.scatter([r["goal_x_m"] for r in ok], [r["goal_y_m"] for r in ok],
                                c=[r[key] for r in ok], vmin=0.0, vmax=vmax, cmap="viridis",
                                s=70, edgecolors="k", linewidths=0.5)
                for r in ok:
                    ax.annotate(f"{r[key] * 1e3:.1f} mm", (r["goal_x_m"], r["goal_y_m"]),
                                textcoords="offset points", xytext=(0, 7), ha="center",
                                fontsize=7)
            if bad:
                ax.scatter([r["goal_x_m"] for r in bad], [r["goal_y_m"] for r in bad],
                           c="0.5", marker="x", s=60, label="failed")
            if blown:
                ax.scatter([r["goal_x_m"] for r in blown], [r["goal_y_m"] for r in blown],
                           c="tab:red", marker="D", s=50, label="not finite")
            if bad or blown:
                ax.legend(fontsize=7, loc="lower right")
            ax.set_title(f"{model.upper()}, beta = {b:g}", fontsize=9)
            ax.tick_params(labelsize=7)
            ax.margins(0.35)
    fig.supxlabel("goal offset x [m]", fontsize=9)
    fig.supylabel("goal offset y [m]", fontsize=9)
    if sc is not None:
        fig.colorbar(sc, ax=axes.ravel().tolist(), shrink=0.8,
                     label=f"execution error in {engine} [m]")
    return fig


def plot_sweep(rows: list[dict], engine: str, stem: Path) -> list[Path]:
    """Execution error in the solving engine over the grid (sweep_figure), as PNG and PDF."""
    return _save(sweep_figure(rows, engine), stem)
