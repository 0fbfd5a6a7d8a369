"""Rollout and derivative timings of both engines, measured in one run.

Prints, per engine, microseconds per simulation step, milliseconds per 1 s
rollout and per full derivative pass (rollout with sensitivities of every
output to every decision variable), serially and with the steps linearised by a
pool of worker processes (Settings.workers, default one per core); the cost of a
derivative pass in plain rollouts for both; and the Drake / MuJoCo ratios.
"""

import drake_cito  # noqa: F401, I001  (first: it limits BLAS threads before numpy loads)

import argparse
import time

import numpy as np

from drake_cito.contact import make_contact_model
from drake_cito.engines import make_engine
from drake_cito.rollout import rollout
from drake_cito.settings import Settings
from drake_cito.stages.pool import RolloutPool, available_cores
from drake_cito.task import Task


def _best_of(fn, repeats):
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--beta", type=float, default=7.0)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--workers", type=int, default=available_cores())
    args = parser.parse_args()
    task = Task(beta=args.beta)
    settings = Settings()
    contact = make_contact_model(task)
    N = task.num_control_steps
    spc = settings.steps_per_control(task.control_period_s)
    rng = np.random.default_rng(0)
    u = 0.3 * rng.standard_normal((N, 7))
    k = np.full(N, 60.0)
    pool = RolloutPool(task, settings, args.workers) if args.workers >= 2 else None
    rows = {}
    try:
        for name in ("drake", "mujoco"):
            engine = make_engine(name, task, settings)
            x = engine.initial_state()
            step = _best_of(lambda: [engine.step(x, u[0], lambda p: 1.0) for _ in range(100)],
                            args.repeats) / 100
            roll = _best_of(lambda: rollout(engine, contact, u, k, steps_per_control=spc),
                            args.repeats)
            der = _best_of(lambda: rollout(engine, contact, u, k, steps_per_control=spc,
                                           derivatives=True), args.repeats)
            par = float("nan")
            if pool is not None:
                rollout(engine, contact, u, k, steps_per_control=spc, derivatives=True,
                        pool=pool)  # the workers build their engines once
                par = _best_of(lambda: rollout(engine, contact, u, k, steps_per_control=spc,
                                               derivatives=True, pool=pool), args.repeats)
            rows[name] = (step * 1e6, roll * 1e3, der * 1e3, par * 1e3)
    finally:
        if pool is not None:
            pool.close()
    print(f"{N * spc} steps of {settings.time_step_s * 1e3:g} ms per rollout, "
          f"{7 * N + N} decision variables, pool of {args.workers} workers")
    print(f"{'':8s} {'us/step':>9s} {'ms/rollout':>11s} {'ms/deriv 1 worker':>18s} "
          f"{'ms/deriv pool':>14s} {'rollouts/deriv 1 worker':>24s} {'rollouts/deriv pool':>20s}")
    for name, (a, b, c, d) in rows.items():
        print(f"{name:8s} {a:9.1f} {b:11.2f} {c:18.1f} {d:14.1f} {c / b:24.1f} {d / b:20.1f}")
    d, m = rows["drake"], rows["mujoco"]
    print(f"{'ratio':8s} {d[0] / m[0]:9.2f} {d[1] / m[1]:11.2f} {d[2] / m[2]:18.2f} "
          f"{d[3] / m[3]:14.2f}   (Drake / MuJoCo)")


if __name__ == "__main__":
    main()
