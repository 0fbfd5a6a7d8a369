"""Rollout and derivative timings of both engines, measured in one run.

Prints, per engine, microseconds per simulation step, milliseconds per 1 s
rollout and per full derivative pass (rollout with sensitivities of every
output to every decision variable), and the Drake / MuJoCo ratio of each.
"""

import drake_cito  # noqa: F401, I001  (first: it limits BLAS threads before numpy loads)

import argparse
import time

import numpy as np

from drake_cito.contact import make_contact_model
from drake_cito.engines import make_engine
from drake_cito.rollout import rollout
from drake_cito.settings import Settings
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
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    task = Task(beta=args.beta)
    settings = Settings()
    contact = make_contact_model(task)
    N = task.num_control_steps
    spc = settings.steps_per_control(task.control_period_s)
    u = np.zeros((N, 7))
    u[:, 0] = 0.3
    k = np.full(N, 100.0)
    rows = {}
    for name in ("drake", "mujoco"):
        engine = make_engine(name, task, settings)
        engine.initial_state()
        x = engine.initial_state()
        step = _best_of(lambda: [engine.step(x, u[0], lambda p: 1.0) for _ in range(100)],
                        args.repeats) / 100
        roll = _best_of(lambda: rollout(engine, contact, u, k, steps_per_control=spc),
                        args.repeats)
        der = _best_of(lambda: rollout(engine, contact, u, k, steps_per_control=spc,
                                       derivatives=True), args.repeats)
        rows[name] = (step * 1e6, roll * 1e3, der * 1e3)
    print(f"{N * spc} steps of {settings.time_step_s * 1e3:g} ms per rollout, "
          f"{7 * N + N} decision variables")
    print(f"{'':8s} {'us/step':>10s} {'ms/rollout':>12s} {'ms/deriv pass':>14s}")
    for name, (a, b, c) in rows.items():
        print(f"{name:8s} {a:10.1f} {b:12.2f} {c:14.1f}")
    d, m = rows["drake"], rows["mujoco"]
    print(f"{'ratio':8s} {d[0] / m[0]:10.2f} {d[1] / m[1]:12.2f} {d[2] / m[2]:14.2f}"
          "   (Drake / MuJoCo)")


if __name__ == "__main__":
    main()
