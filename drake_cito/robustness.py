"""The robustness test: a plan executed in perturbed worlds, open loop and with feedback.

For each sample of the perturbations (``perturbation.py``, seeded) and each world engine,
the world is built once (``control/world.py``) and every controller executes the plan in
it with the virtual force off. The result (``robustness.json``) holds, per sample, the
perturbation and per engine and controller the final error and orientation, success,
the first contact, the time in contact and the contact share; in all, per engine and
controller, the success rate, the median and worst error, the mean contact share and,
for the MPC, its planning time per control step and the real-time factor (median
planning time / control period); and the goal's regime (``control/reach.py``: within
the arm's reach or a throw, and why). For a throw, `drake-cito robustness` adds the
throw's ceilings on the same samples (``ceilings.py``); ``table`` shows them.

A scale curve repeats the test with every range and noise times each scale of `scales`
(the same seed, so the same draws scaled) and reports the success rates.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_cito.control import CONTROLLERS, make_controller
from drake_cito.control.reach import reach
from drake_cito.control.world import WORLDS, make_world, summarize
from drake_cito.perturbation import Perturbations, sample_perturbations, validate_perturbations
from drake_cito.result import plan_id, write_text

#: The small set `solve` runs on its result (samples, controllers).
SOLVE_SAMPLES = 8


def _check(controllers, engines, planner_engine):
    bad = [c for c in controllers if c not in CONTROLLERS]
    if bad or not controllers:
        raise ValueError(f"controller must be among {', '.join(CONTROLLERS)}, got {bad}")
    bad = [e for e in engines if e not in WORLDS]
    if bad or not engines:
        raise ValueError(f"engine must be among {', '.join(WORLDS)}, got {bad}")
    if planner_engine not in WORLDS:
        raise ValueError(f"planner engine must be one of {', '.join(WORLDS)}, "
                         f"got {planner_engine!r}")


def sample_seed(seed: int, index: int) -> int:
    """The seed of a controller's sampling in the test's sample `index` of the draw with
    `seed`: each sample its own noise."""
    return seed * 100_003 + index


def aggregate(rows: list[dict], *, control_period_s: float, keep_times: bool = False) -> dict:
    """success_rate, median_error_m, worst_error_m (NaN errors, diverged runs, count as
    infinitely far), contact_share (mean), and for a controller that planned,
    planning_time_median_s and planning_time_p95_s (over every replan of every sample) and
    real_time_factor (keep_times: and planning_time_s, every replan's time [s])."""
    err = np.array([r["final_error_m"] if r["finite"] else np.inf for r in rows])
    out = {"samples": len(rows),
           "success_rate": float(np.mean([r["success"] for r in rows])),
           "median_error_m": float(np.median(err)),
           "worst_error_m": float(np.max(err)),
           "contact_share": float(np.nanmean([r["contact_share"] for r in rows]))}
    times = [t for r in rows for t in r.get("_planning_time_s", [])]
    if times:
        med = float(np.median(times))
        out.update(planning_time_median_s=med,
                   planning_time_p95_s=float(np.percentile(times, 95)),
                   planning_time_max_s=float(np.max(times)),
                   real_time_factor=med / control_period_s)
        if keep_times:
            out["planning_time_s"] = [float(t) for t in times]
    return out


def robustness(*, task, settings, plan_u: np.ndarray, **kwargs) -> dict:
    """Runs the test on one plan, plan_u (N, 7) N m; returns robustness.json's content
    (``robustness_of_plans``'s keywords)."""
    return robustness_of_plans(task=task, settings=settings, plans={"plan": plan_u},
                               **kwargs)["plan"]


def robustness_of_plans(*, task, settings, plans: dict, controllers=("open-loop",),
                        engines=WORLDS, samples: int = 32, seed: int = 0,
                        perturbations: Perturbations | None = None,
                        planner_engine: str = "mujoco", scales=(1.0,), say=None,
                        planning_times: bool = False) -> dict:
    """The test on several plans of one task, {name: u (N, 7) N m}, each world built once
    for all of them; returns {name: robustness.json's content}, each naming its plan by
    ``result.plan_id`` (of u and the task). Writes no file.

    scales: the perturbations' scales; the first is the main test (its per-sample rows
    and summary), every scale gets a success rate per engine and controller in
    ``scale_curve``. say: a function printing a progress line (None: quiet).
    planning_times: each summary of a controller that planned also lists every replan's
    planning time [s] (planning_time_s), for pooling over several tests.
    """
    controllers, engines = list(controllers), list(engines)
    _check(controllers, engines, planner_engine)
    perturbations = validate_perturbations(perturbations or Perturbations())
    scales = _checked_scales(scales)
    plans = _checked_plans(plans, task)
    test = _Test(task=task, settings=settings, controllers=controllers, engines=engines,
                 samples=samples, seed=seed, planner_engine=planner_engine,
                 say=say or (lambda _msg: None), keep_times=planning_times)
    curve, main = {k: [] for k in plans}, {}
    for scale in scales:
        draws = sample_perturbations(perturbations.scaled(scale), samples=samples, seed=seed)
        rows = test.run(plans, draws, scale)
        for k in plans:
            summary = test.summarize(rows[k])
            curve[k].append({"scale": scale, **{e: {c: summary[e][c]["success_rate"]
                                                     for c in controllers} for e in engines}})
            main.setdefault(k, (rows[k], summary))
    common = {"controllers": controllers, "engines": engines, "samples": samples,
              "seed": seed, "planner_engine": planner_engine,
              "goal_position_W": [float(v) for v in task.goal_position_W()],
              "tolerances": {"position_m": task.success_tolerance_m,
                             "orientation_rad": task.orientation_tolerance_rad},
              "perturbations": {f: getattr(perturbations, f)
                                for f in perturbations.__dataclass_fields__},
              "scale": scales[0], "world_physics_step_s": settings.world_physics_step_s(),
              "planner_step_s": settings.planner_step_s(),
              "regime": reach(task=task, settings=settings).summary()}
    return {k: {**common, "plan_id": plan_id(u, task), "summary": main[k][1],
                "scale_curve": curve[k], "per_sample": main[k][0]} for k, u in plans.items()}


def _checked_scales(scales) -> list[float]:
    scales = [float(s) for s in scales]
    if not scales or any(not np.isfinite(s) or s < 0 for s in scales):
        raise ValueError(f"scales must be numbers >= 0, got {scales}")
    return scales


def _checked_plans(plans: dict, task) -> dict:
    plans = {k: np.asarray(u, dtype=float) for k, u in plans.items()}
    for k, u in plans.items():
        if u.shape != (task.num_control_steps, 7):
            raise ValueError(f"plan {k}: u must have shape ({task.num_control_steps}, 7), "
                             f"got {u.shape}")
    return plans


@dataclass
class _Test:
    """One robustness test's fixed parts; its controllers are built once, on first use."""

    task: object
    settings: object
    controllers: list
    engines: list
    samples: int
    seed: int
    planner_engine: str
    say: object
    keep_times: bool = False
    built: dict = field(default_factory=dict)

    def controller(self, name):
        if name not in self.built:
            self.built[name] = make_controller(name, task=self.task, settings=self.settings,
                                               planner_engine=self.planner_engine,
                                               seed=self.seed)
        return self.built[name]

    def run(self, plans: dict, draws: list, scale: float) -> dict:
        """{plan: per-sample rows}: each sample's perturbation and, per engine and
        controller, ``summarize``'s record of the plan executed in that sample's world
        (with its planning times under "_planning_time_s", which ``summarize`` takes)."""
        rows = {k: [{"index": i, "perturbation": s.to_json()} for i, s in enumerate(draws)]
                for k in plans}
        for engine in self.engines:
            for i, s in enumerate(draws):
                world = make_world(engine, task=self.task, settings=self.settings, sample=s)
                for k, u in plans.items():
                    rows[k][i][engine] = {}
                    for name in self.controllers:
                        c = self.controller(name)
                        if hasattr(c, "seed"):
                            c.seed = sample_seed(self.seed, i)
                        run = world.execute(c, u)
                        summ = summarize(run, task=self.task)
                        summ["_planning_time_s"] = run["stats"].get("planning_time_s", [])
                        rows[k][i][engine][name] = summ
                        self.say(f"[robustness x{scale:g}] {k} {engine} sample {i + 1}/"
                                 f"{self.samples} {name}: {summ['final_error_m'] * 100:.1f} "
                                 f"cm, {summ['final_orientation_error_rad']:.3f} rad"
                                 f"{' ok' if summ['success'] else ''}")
        return rows

    def summarize(self, rows: list) -> dict:
        """Per engine and controller ``aggregate`` of the rows; takes the planning times
        out of the rows."""
        summary = {e: {c: aggregate([r[e][c] for r in rows],
                                    control_period_s=self.task.control_period_s,
                                    keep_times=self.keep_times)
                       for c in self.controllers} for e in self.engines}
        for r in rows:
            for e in self.engines:
                for c in self.controllers:
                    r[e][c].pop("_planning_time_s")
        return summary


def json_line(res: dict) -> str:
    """The one line --json prints: per engine the success rate, median and worst error
    (a single controller flat; several: one block per controller inside each engine)."""
    keys = ("success_rate", "median_error_m", "worst_error_m")
    cs = res["controllers"]
    line = {"controller": cs[0] if len(cs) == 1 else cs, "samples": res["samples"],
            "seed": res["seed"]}
    for e in res["engines"]:
        blocks = {c: {k: res["summary"][e][c][k] for k in keys} for c in cs}
        line[e] = blocks[cs[0]] if len(cs) == 1 else blocks
    return json.dumps(line)


def regime_line(res: dict) -> str:
    """The goal's regime (``control/reach.py``), within reach or a throw and why, one line;
    "" for a file written before robustness.json recorded it."""
    r = res.get("regime")
    if not r:
        return ""
    return f"Regime: {r['regime']}" + (f" ({r['reason']})" if r["reason"] else "")


#: The labels of a throw's ceilings in the tables (``ceiling_rows``).
RELEASE_LABEL = "release ceiling (nominal launch), D = {release_m:.3f} m"
ORACLE_LABEL = "MPC, exact model"


def ceiling_rows(res: dict, engine: str) -> list[tuple[str, dict]]:
    """A throw's ceilings (``ceilings.py``) in `engine`'s world, as (label, record with
    success_rate, median_error_m and worst_error_m [m]): the release ceiling, then the
    MPC with the exact model; [] where robustness.json holds none."""
    c = res.get("ceiling") or {}
    release = c.get("release") or {}
    rows = [(RELEASE_LABEL.format(**release), release[engine])] if engine in release else []
    if engine in c.get("oracle_mpc", {}):
        rows.append((ORACLE_LABEL, c["oracle_mpc"][engine]))
    return rows


def ceiling_line(res: dict) -> str:
    """What a throw's ceiling rows are, one line; "" where robustness.json holds none."""
    c = res.get("ceiling")
    if not c:
        return ""
    r = c.get("release")
    parts = ([f"{RELEASE_LABEL.format(**r)}: the cube launched that far before the goal "
              f"(at the braking limit, its face {r['braking_reach_m']:g} m from the "
              f"arm's base) at the speed that stops the nominal world's cube at the goal, "
              f"the arm parked"] if r else [])
    if c.get("oracle_mpc"):
        parts.append(f"{ORACLE_LABEL}: the sampling MPC planning on each perturbed world "
                     f"itself (MuJoCo only)")
    return "Ceilings of the throw on the same samples: " + "; ".join(parts) + "."


def table(res: dict) -> str:
    """A Markdown table of the summary: one row per engine and controller, then that
    engine's ceilings of a throw (``ceiling_rows``)."""
    lines = ["| world | controller | success | median error | worst error | contact share "
             "| planning (median / 95th percentile) |", "|---|---|---|---|---|---|---|"]

    def rates(s):
        return (f"{s['success_rate'] * 100:.0f} % | {s['median_error_m'] * 100:.1f} cm "
                f"| {s['worst_error_m'] * 100:.1f} cm")

    for e, per in res["summary"].items():
        for c, s in per.items():
            plan = (f"{s['planning_time_median_s'] * 1e3:.1f} / "
                    f"{s.get('planning_time_p95_s', float('nan')) * 1e3:.1f} ms "
                    f"(x{s['real_time_factor']:.2f} real time)"
                    if "planning_time_median_s" in s else "-")
            lines.append(f"| {e} | {c} | {rates(s)} | {s['contact_share']:.2f} | {plan} |")
        lines += [f"| {e} | {label} | {rates(s)} | - | - |" for label, s in ceiling_rows(res, e)]
    return "\n".join(lines)


def write_robustness(out_dir: Path, res: dict) -> Path:
    """robustness.json in out_dir, written atomically."""
    path = Path(out_dir) / "robustness.json"
    write_text(path, json.dumps(res, indent=1, allow_nan=True) + "\n")
    return path


def progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)
