"""stages/pool.py: the worker pool's start before the first pass."""

import dataclasses
import time

import numpy as np

from drake_cito.contact.scm import Scm
from drake_cito.engines import make_engine
from drake_cito.rollout import forward_pass, linearize_control_steps
from drake_cito.settings import Settings
from drake_cito.stages.pool import RolloutPool, _built
from drake_cito.task import Task


def test_start_builds_the_engine_in_a_worker_and_changes_no_result():
    """start spawns the workers a pass uses beside this process (workers - 1: one) and
    builds the engine there before any job needs it (a pool not started has built
    nothing); a second start adds nothing; a pool started so gives the same executions
    and the same control-step Jacobians to the last bit as one that was not."""
    task, settings = Task(beta=7.0), Settings()
    rng = np.random.default_rng(0)
    U = rng.normal(scale=2.0, size=(2, task.num_control_steps, 7))
    engine = make_engine("mujoco", task, settings)
    contact = Scm(stiffness_N=task.stiffness_N, curvature_c=task.curvature_c)
    m = settings.steps_per_control(task.control_period_s)
    N = task.num_control_steps
    states, warm = forward_pass(engine, contact, U[0], np.zeros(N), m, engine.initial_state())
    runs, lins = [], []
    for start in (True, False):
        pool = RolloutPool(task, settings, 2)
        try:
            if start:
                pool.start("mujoco")
                first = pool._starting["mujoco"]
                pool.start("mujoco")  # a second start of the same engine adds nothing
                assert pool._starting["mujoco"] is first and len(first) == 1
                pool.wait_started()
                (pid,) = [f.result() for f in first]
                assert list(pool._pool._processes) == [pid]  # the one worker
                # The executor marks a worker idle just after its job's result is set: give
                # it that moment, or the next submit may spawn a second process.
                time.sleep(0.2)
                # the one worker holds the engine before any job asked for it
                assert pool._pool.submit(_built).result() == (pid, ["mujoco"])
                assert list(pool._pool._processes) == [pid]
            else:
                pool.wait_started()  # nothing started: returns at once
                assert pool._pool.submit(_built).result()[1] == []
            runs.append(pool.execute("mujoco", U, steps_per_control=m))
            lins.append(linearize_control_steps(engine, contact, states, U[0],
                                                warm_starts=warm, steps_per_control=m,
                                                pool=pool))
        finally:
            pool.close()
        assert pool._starting == {}
    for a, b in zip(*runs):
        assert np.array_equal(a["p_WO"], b["p_WO"]) and np.array_equal(a["phi"], b["phi"])
    assert np.array_equal(lins[0].A, lins[1].A) and np.array_equal(lins[0].B, lins[1].B)


def test_discovery_through_the_started_pool_solves_as_before(monkeypatch):
    """Discovery starts the pool's worker before it builds its engine and waits for it
    before the solve: two DDP iterations give the same plan, to the last bit, as with the
    start left out (the worker then built on the first pass, as before)."""
    from drake_cito.stages.base import StageContext
    from drake_cito.stages.discovery import Discovery

    task = dataclasses.replace(Task(beta=7.0), contact_model="vscm")
    base = Settings()
    s = dataclasses.replace(base, workers=2, solver=dataclasses.replace(
        base.solver, solver="ddp", max_iterations=2))
    plans, started = [], []
    for start in (True, False):
        if not start:
            monkeypatch.setattr(RolloutPool, "start", lambda self, engine: None)
        ctx = StageContext(task=task, settings=s, engine="mujoco", progress=False)
        try:
            plan, _ = Discovery().run(None, ctx)
            started.append(dict(ctx._pool._starting))
        finally:
            ctx.close()
        plans.append(plan)
    assert list(started[0]) == ["mujoco"] and started[1] == {}
    assert np.array_equal(plans[0].u, plans[1].u) and np.array_equal(plans[0].p, plans[1].p)


def test_discovery_starts_the_worker_before_its_engine_and_waits_before_the_solve(
        monkeypatch):
    """The order the solve time depends on: the worker starts before this process builds
    its engine (the two overlap) and the solve begins once the worker is ready."""
    import drake_cito.solve as solve_module
    from drake_cito.stages.base import StageContext
    from drake_cito.stages.discovery import Discovery

    calls = []
    for cls, name in ((RolloutPool, "start"), (RolloutPool, "wait_started"),
                      (StageContext, "engine")):
        real = getattr(cls, name)

        def spy(self, *a, _real=real, _name=name, **k):
            calls.append(_name)
            return _real(self, *a, **k)
        monkeypatch.setattr(cls, name, spy)
    real_solve = solve_module.solve

    def solve_spy(*a, **k):
        calls.append("solve")
        return real_solve(*a, **k)
    monkeypatch.setattr(solve_module, "solve", solve_spy)
    task = dataclasses.replace(Task(beta=7.0), contact_model="vscm")
    base = Settings()
    s = dataclasses.replace(base, workers=2, solver=dataclasses.replace(
        base.solver, solver="ddp", max_iterations=1))
    ctx = StageContext(task=task, settings=s, engine="mujoco", progress=False)
    try:
        Discovery().run(None, ctx)
    finally:
        ctx.close()
    assert calls == ["start", "engine", "wait_started", "solve"]
