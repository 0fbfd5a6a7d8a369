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


#: Each world's marker in the goal set's figure (``plot_goal_set``).
WORLD_MARKERS = {"drake": ("o", "tab:blue"), "mujoco": ("s", "tab:orange")}


def plot_goal_set(panels: list[dict], path: Path, *, columns: int = 4) -> list[dict]:
    """One panel per goal of a suite: every sample's final cube centre (x, y) relative to
    the goal [cm], per world its own marker (``WORLD_MARKERS``), successes filled and
    misses hollow, the goal a cross at the centre with the position tolerance circle (a
    miss inside it missed the yaw), equal axes; misses beyond the axes on their edge
    (``placed``), counted with the diverged samples.

    panels: each {"goal": (x, y [m], yaw [rad]) offset, "goal_W": (2,) m, "tolerance_m"
    [m], "worlds": {world: {"xy": [(x, y) m, or None for a diverged sample], "success":
    [bool], "rate": pooled success [-] or None}}}. Written atomically as a PNG at `path`.
    Returns what each panel drew, per world: "xy" (n, 2) cm as drawn, "success" (n,) and
    "beyond" (n,) bool, "diverged" (the samples left out)."""
    rows = -(-max(len(panels), 1) // columns)
    cols = min(max(len(panels), 1), columns)
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, 3.6 * rows), squeeze=False,
                             layout="constrained")
    drawn = [_goal_panel(ax, p) for ax, p in zip(axes.flat, panels)]
    for ax in list(axes.flat)[len(panels):]:
        ax.set_visible(False)
    handles = [plt.Line2D([], [], ls="", marker=m, color=c, mfc=c if ok else "none",
                          label=f"{w}, {'success' if ok else 'miss (position or yaw)'}")
               for w, (m, c) in WORLD_MARKERS.items() for ok in (True, False)]
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=7)
    atomic_write(Path(path), lambda f: fig.savefig(f, format="png", dpi=110))
    plt.close(fig)
    return drawn


def _goal_panel(ax, panel: dict) -> dict:
    """One goal's panel of ``plot_goal_set``; returns what it drew per world."""
    r = 100 * panel["tolerance_m"]
    goal = np.asarray(panel["goal_W"], dtype=float)[:2]
    worlds = {w: (np.array([p is not None for p in b["xy"]], dtype=bool),
                  np.asarray(b["success"], dtype=bool)) for w, b in panel["worlds"].items()}
    xy = {w: np.array([p for p in b["xy"] if p is not None], dtype=float).reshape(-1, 2)
          for w, b in panel["worlds"].items()}
    every = np.vstack([100 * (v - goal) for v in xy.values()] + [np.zeros((0, 2))])
    shown, out, lim = placed(every, r) if len(every) else (every, np.zeros(0, bool), 3 * r)
    ax.add_patch(plt.Circle((0, 0), r, fill=False, color="green", lw=1.2))
    ax.plot(0, 0, "k+", ms=10)
    drawn, start = {}, 0
    for w, (finite, ok) in worlds.items():
        n = int(finite.sum())
        pts, beyond, hit = shown[start:start + n], out[start:start + n], ok[finite]
        start += n
        marker, colour = WORLD_MARKERS[w]
        ax.scatter(pts[hit, 0], pts[hit, 1], s=16, marker=marker, c=colour, zorder=3)
        ax.scatter(pts[~hit, 0], pts[~hit, 1], s=16, marker=marker, facecolors="none",
                   edgecolors=colour, zorder=3)
        drawn[w] = {"xy": pts, "success": hit, "beyond": beyond,
                    "diverged": int((~finite).sum())}
    notes = [f"{w}: {int(d['beyond'].sum())} beyond the axes" for w, d in drawn.items()
             if d["beyond"].any()]
    notes += [f"{w}: {d['diverged']} diverged" for w, d in drawn.items() if d["diverged"]]
    if notes:
        ax.text(0.98, 0.02, "\n".join(notes), transform=ax.transAxes, ha="right",
                va="bottom", fontsize=7)
    x, y, yaw = panel["goal"]
    rates = ", ".join(f"{w} " + ("-" if b["rate"] is None else f"{100 * b['rate']:.0f} %")
                      for w, b in panel["worlds"].items())
    ax.set_title(f"goal ({x:g} m, {y:g} m, {yaw:g} rad)\n{rates}", fontsize=9)
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.set_xlabel("x - goal [cm]")
    ax.set_ylabel("y - goal [cm]")
    return drawn
