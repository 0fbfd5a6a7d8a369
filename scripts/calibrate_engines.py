"""How far apart the two engines end a family of scripted arm pushes, per parameter set.

Each push drives the shoulder down and the elbow out (right_j1 +a, right_j3 -a N m) for
d control steps, brakes for four, optionally with a wrist torque (right_j5) while it
pushes: a = 3, 4, 5 N m, d = 8, 10, 12 steps of 50 ms, wrist 0 or +-0.5 N m, beta = 7,
executed with the virtual force off (tau = u + C_hat). Pushes that move the cube by
less than 2 cm in both engines with the defaults are left out. For the defaults and for
each variation of one contact parameter (MuJoCo's solref, solimp and cone, Drake's point
stiffness and dissipation) it prints the median and mean distance between the engines'
final cube positions [m] and the norm of the difference of their roll-pitch-yaw [rad].
--settings FILE adds a parameter set of your own. Deterministic: the same numbers each run.
"""

import drake_cito  # noqa: F401, I001  (first: it limits BLAS threads before numpy loads)

import argparse
from dataclasses import replace

import numpy as np

from drake_cito.engines import make_engine
from drake_cito.settings import Settings, load_settings
from drake_cito.task import Task

TASK = Task(beta=7.0)


def pushes() -> list[tuple[str, np.ndarray]]:
    """(label, u (N, 7) [N m]) of the scripted family, N the task's control steps."""
    N = TASK.num_control_steps
    out = []
    for a in (3.0, 4.0, 5.0):
        for d in (8, 10, 12):
            for wrist in (0.0, 0.5, -0.5):
                u = np.zeros((N, 7))
                u[:d, 1], u[:d, 3], u[:d, 5] = a, -a, wrist
                u[d:d + 4, 1], u[d:d + 4, 3] = -a, a
                out.append((f"a={a:g} d={d} wrist={wrist:g}", u))
    return out


def execute_all(settings: Settings, plans) -> dict:
    """Final cube pose per engine and plan: {label: {engine: (p_WO, rpy_WO)}}."""
    engines = {n: make_engine(n, TASK, settings) for n in ("drake", "mujoco")}
    spc = settings.steps_per_control(TASK.control_period_s)
    out = {}
    for label, u in plans:
        runs = {n: e.execute(u, steps_per_control=spc) for n, e in engines.items()}
        out[label] = {n: (r["p_WO"], r["rpy_WO"]) for n, r in runs.items()}
    return out


def disagreement(poses: dict) -> tuple[float, float, float, float]:
    """(median, mean) position gap [m] and (median, mean) orientation gap [rad]; a run
    that diverged in either engine counts as 1 m and 3 rad."""
    dp, dr = [], []
    for runs in poses.values():
        (p_d, r_d), (p_m, r_m) = runs["drake"], runs["mujoco"]
        if not (np.all(np.isfinite(p_d)) and np.all(np.isfinite(p_m))):
            dp.append(1.0)
            dr.append(3.0)
            continue
        dp.append(float(np.linalg.norm(p_d - p_m)))
        dr.append(float(np.linalg.norm(r_d - r_m)))
    return np.median(dp), np.mean(dp), np.median(dr), np.mean(dr)


def variations() -> list[tuple[str, dict]]:
    out = [("defaults", {})]
    for tc, zeta in ((0.02, 0.7), (0.02, 1.5), (0.03, 1.0), (0.04, 1.0), (0.05, 1.0), (0.08, 1.0)):
        out.append((f"mujoco_solref {tc:g} {zeta:g}", {"mujoco_solref": [tc, zeta]}))
    for width in (0.0005, 0.002, 0.005):
        out.append((f"mujoco_solimp width {width:g}",
                    {"mujoco_solimp": [0.9, 0.95, width, 0.5, 2.0]}))
    for dmin, dmax in ((0.95, 0.99), (0.8, 0.9)):
        out.append((f"mujoco_solimp {dmin:g} / {dmax:g}",
                    {"mujoco_solimp": [dmin, dmax, 0.001, 0.5, 2.0]}))
    out.append(("mujoco_cone pyramidal", {"mujoco_cone": "pyramidal"}))
    for k in (1e4, 5e4):
        out.append((f"drake stiffness {k:g}", {"point_contact_stiffness_N_per_m": k}))
    for c in (3.0, 30.0):
        out.append((f"drake dissipation {c:g}", {"hunt_crossley_dissipation_s_per_m": c}))
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--settings", action="append", default=[],
                        help="a settings YAML file to compare as well (repeatable)")
    args = parser.parse_args()
    try:
        extra = [(f, load_settings(f)) for f in args.settings]
    except (OSError, ValueError) as e:
        parser.error(str(e))  # one line and exit code 2
    base = Settings()
    plans = pushes()
    poses = execute_all(base, plans)
    start = TASK.object_position_W[0]
    kept = [(label, u) for label, u in plans
            if max(abs(poses[label][n][0][0] - start) for n in poses[label]) > 0.02]
    print(f"{len(kept)} of {len(plans)} scripted pushes move the cube by more than 2 cm")
    print(f"{'parameters':32s} {'position gap median / mean [m]':>32s} "
          f"{'orientation gap median / mean [rad]':>38s}")
    sets = [(name, replace(base, **kw)) for name, kw in variations()] + extra
    for name, settings in sets:
        # The defaults' executions are the ones that chose the pushes: not run again.
        runs = ({label: poses[label] for label, _ in kept} if settings == base
                else execute_all(settings, kept))
        pm, pa, rm, ra = disagreement(runs)
        print(f"{name:32s} {pm:15.4f} / {pa:.4f} {'':10s} {rm:15.3f} / {ra:.3f}", flush=True)


if __name__ == "__main__":
    main()
