"""robustness.png: where the cube ended around the goal, and success over the scale."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from drake_cito.result import atomic_write  # noqa: E402


def placed(xy: np.ndarray, r: float):
    """Where the final positions xy (n, 2) [cm] go on a panel with a tolerance circle of
    radius r [cm]: the half-width lim [cm] of the square axes (at least 3 r, else 1.2 x
    the 90th percentile of |xy|), the points to draw (n, 2) and which are beyond lim (n,)
    bool: a point inside is drawn where it is, one beyond on the edge (at 0.97 lim) in its
    own direction from the goal, so that no miss is left off the figure."""
    lim = max(3 * r, float(np.percentile(np.abs(xy), 90)) * 1.2)
    reach = np.abs(xy).max(axis=1)
    out = reach > lim
    shown = np.array(xy, dtype=float)
    shown[out] *= (0.97 * lim / reach[out])[:, None]
    return shown, out, lim


def plot_robustness(res: dict, path: Path, *, goal_W=None, tolerance_m: float = 0.02) -> Path:
    """One panel per engine and controller: the final cube centres (x, y) relative to the
    goal [cm] with the tolerance circle, successes filled; and a last panel with the
    success rate over the perturbations' scale. goal_W (3,) m: the goal (default:
    res["goal_position_W"]); tolerance_m [m]: the circle's radius. Misses beyond the
    axes are crosses on its edge, counted in the panel with the farthest distance."""
    goal = np.asarray(goal_W if goal_W is not None else res["goal_position_W"], dtype=float)
    engines, controllers = res["engines"], res["controllers"]
    panels = [(e, c) for e in engines for c in controllers]
    fig, axes = plt.subplots(1, len(panels) + 1, figsize=(3.4 * (len(panels) + 1), 3.6))
    r = 100 * tolerance_m
    for ax, (e, c) in zip(axes, panels):
        pts = [(row[e][c]["final_object_position_W"], row[e][c]["success"])
               for row in res["per_sample"] if row[e][c]["final_object_position_W"]]
        ax.add_patch(plt.Circle((0, 0), r, fill=False, color="green", lw=1.2))
        if pts:
            xy = 100 * (np.array([p for p, _ in pts])[:, :2] - goal[:2])
            ok = np.array([s for _, s in pts])
            shown, out, lim = placed(xy, r)
            ax.scatter(shown[ok & ~out, 0], shown[ok & ~out, 1], s=14, c="tab:blue",
                       label="success")
            ax.scatter(shown[~ok & ~out, 0], shown[~ok & ~out, 1], s=14, facecolors="none",
                       edgecolors="tab:red", label="miss")
            if out.any():
                far = float(np.linalg.norm(xy[out], axis=1).max())
                ax.scatter(shown[out, 0], shown[out, 1], s=22, marker="x", c="tab:red",
                           label="miss beyond the axes")
                ax.text(0.98, 0.02, f"{int(out.sum())} beyond, farthest {far:.0f} cm in x-y",
                        transform=ax.transAxes, ha="right", va="bottom", fontsize=7)
            ax.set_xlim(-lim, lim)
            ax.set_ylim(-lim, lim)
        s = res["summary"][e][c]
        ax.set_title(f"{e}, {c}: {s['success_rate'] * 100:.0f} %", fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlabel("x - goal [cm]")
        ax.set_ylabel("y - goal [cm]")
        ax.plot(0, 0, "k+")
    axes[0].legend(fontsize=7, loc="upper left")
    ax = axes[-1]
    curve = sorted(res["scale_curve"], key=lambda p: p["scale"])
    scales = [p["scale"] for p in curve]
    for e, c in panels:
        ax.plot(scales, [100 * p[e][c] for p in curve], "o-", label=f"{e}, {c}")
    ax.set_xlabel("perturbation scale [-]")
    ax.set_ylabel("success [%]")
    ax.set_ylim(-5, 105)
    ax.legend(fontsize=7)
    ax.set_title(f"{res['samples']} samples, seed {res['seed']}", fontsize=9)
    fig.tight_layout()
    path = Path(path)
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=110))
    plt.close(fig)
    return path
