"""The same numbers whatever the number of worker processes (Settings.workers).

A derivative pass splits its control steps among the pool's workers. Each control step
is linearised from its forward pass's state and engine warm start (MuJoCo's
qacc_warmstart, ``rollout.linearize_steps``), so the serial pass and the pooled ones
agree to the last bit with any number of workers, and so do the plans solved with them.
(Before, each worker's chunk started from a reset MuJoCo engine and the serial Drake pass
took its states from the AutoDiffXd step, both about 1e-9 apart, enough to move a plan.)
"""

import dataclasses
import json

import numpy as np
import pytest

from drake_cito.contact import make_contact_model
from drake_cito.engines import make_engine
from drake_cito.rollout import forward_pass, linearize_control_steps, rollout
from drake_cito.settings import Settings
from drake_cito.stages.pool import RolloutPool
from drake_cito.task import Task

#: The Rollout fields a derivative pass returns.
_FIELDS = ("x", "phi_sim", "gamma_sim", "x_ctrl", "phi", "gamma", "v_WE", "p_WE", "p_WO",
           "rpy_WO", "dphi", "dgamma", "dv_WE", "dp_WO", "drpy_WO")


def _with_workers(settings: Settings, workers: int, **solver) -> Settings:
    return dataclasses.replace(settings, workers=workers, solver=dataclasses.replace(
        settings.solver, **solver))


#: The first 0.4 s of the physical method's VSCM beta = 7 task (8 control steps).
_SHORT = dataclasses.replace(Task(beta=7.0, contact_model="vscm"), horizon_s=0.4,
                             num_control_steps=8)


@pytest.fixture(scope="module")
def pools():
    """Pools of 2 and 3 workers for _SHORT and the default settings."""
    made = {w: RolloutPool(_SHORT, Settings(), w) for w in (2, 3)}
    yield made
    for pool in made.values():
        pool.close()


@pytest.mark.parametrize("engine_name", ["mujoco", "drake"])
def test_a_derivative_pass_is_the_same_serially_and_with_2_or_3_workers(engine_name,
                                                                         b7_plan, pools):
    """rollout with derivatives and linearize_control_steps (DDP's pass) of the first
    control steps of the physical method's beta = 7 plan with VSCM stiffnesses: every
    output equal to the bit, serially and through pools of 2 and 3 workers (before:
    MuJoCo's derivatives 1e-9 apart, Drake's states 1e-14)."""
    task, settings = _SHORT, Settings()
    engine = make_engine(engine_name, task, settings)
    contact = make_contact_model(task)
    m = settings.steps_per_control(task.control_period_s)
    u = b7_plan[:task.num_control_steps]
    p = np.linspace(20.0, 80.0, task.num_control_steps)
    states, warm = forward_pass(engine, contact, u, p, m, engine.initial_state())
    runs, lins = [], []
    for pool in (None, pools[2], pools[3]):
        runs.append(rollout(engine, contact, u, p, steps_per_control=m, derivatives=True,
                            pool=pool))
        lins.append(linearize_control_steps(engine, contact, states, u, p, warm_starts=warm,
                                            steps_per_control=m, pool=pool))
    assert runs[0].finite and np.any(runs[0].dp_WO != 0)
    for r, lin in zip(runs[1:], lins[1:]):
        for f in _FIELDS:
            assert np.array_equal(getattr(r, f), getattr(runs[0], f)), f
        assert np.array_equal(lin.A, lins[0].A) and np.array_equal(lin.B, lins[0].B)
        for a, b in zip(lin.observations, lins[0].observations):
            assert np.array_equal(a.rpy_WO_x, b.rpy_WO_x)
            assert np.array_equal(a.v_WE_x, b.v_WE_x)
    # The pass goes through the forward pass's states: the plain rollout's, to the bit.
    plain = rollout(engine, contact, u, p, steps_per_control=m)
    assert np.array_equal(plain.x, runs[0].x)


def test_executions_are_the_same_serially_and_with_2_or_3_workers(b7_plan, pools):
    """The pool's executions (the searches' batches) and final states in perturbed scenes
    (the robust stage's): each plan starts from a reset engine, so a chunk's earlier plans
    leave nothing behind: the same numbers, to the bit, as one at a time here, with 2 and
    3 workers."""
    from drake_cito.stages.scenes import SceneSet, scene_samples

    task, settings = _SHORT, Settings()
    m = settings.steps_per_control(task.control_period_s)
    rng = np.random.default_rng(0)
    u = b7_plan[:task.num_control_steps]
    U = u + rng.normal(scale=0.5, size=(4, *u.shape))
    for name in ("mujoco", "drake"):
        engine = make_engine(name, task, settings)
        alone = [engine.execute(v, steps_per_control=m) for v in U]
        for pool in pools.values():
            for a, b in zip(pool.execute(name, U, steps_per_control=m), alone):
                assert all(np.array_equal(a[k], b[k]) for k in b), name
    samples = scene_samples(2)
    alone = SceneSet("mujoco", samples, task=task, settings=settings).final_states(U)
    assert np.all(np.isfinite(alone))
    for pool in pools.values():
        assert np.array_equal(pool.final_states("mujoco", samples, U), alone)


def test_the_paper_methods_plan_is_the_same_with_1_2_and_3_workers():
    """MuJoCo VSCM beta = 6 by the paper's program (SNOPT from zero torques, five major
    iterations): the same plan, to the bit, serially and with 2 and 3 workers (before: 3e-3
    N m apart after these five iterations, up to 3.9 N m after a full solve)."""
    from drake_cito.method import run_method

    task = Task(beta=6.0, contact_model="vscm")
    plans = []
    for workers in (1, 2, 3):
        out = run_method(method="paper", task=task, engine="mujoco", say=False,
                         settings=_with_workers(Settings(), workers, max_iterations=5))
        plans.append(out.plan)
        assert out.discovery.problem.stats.evaluations > 10
    assert np.abs(plans[0].u).max() > 0.1  # it moved from zero torques
    for plan in plans[1:]:
        assert np.array_equal(plan.u, plans[0].u) and np.array_equal(plan.p, plans[0].p)


#: result.json's wall-clock keys (exact names: the physical times, first contact and the
#: cube's first motion, are compared like every other number, and so is plan_id).
_CLOCKS = {"solve_time_s", "total_time_s", "time_s", "time_share", "ms_per_evaluation"}


def _numbers(info, path=""):
    """result.json's numbers and strings by path, the _CLOCKS left out."""
    if isinstance(info, dict):
        out = {}
        for k, v in info.items():
            if k not in _CLOCKS:
                out.update(_numbers(v, f"{path}/{k}"))
        return out
    if isinstance(info, list):
        out = {}
        for i, v in enumerate(info):
            out.update(_numbers(v, f"{path}/{i}"))
        return out
    return {path: repr(info)}  # NaN equals NaN as text


@pytest.mark.slow
def test_make_runs_solve_is_the_same_with_1_2_and_3_workers(tmp_path):
    """`make run`'s solve (solve --contact-model vscm --beta 7 --engine drake: the physical
    method on Drake, MuJoCo's searches, both engines' executions): the same plan and the
    same result.json numbers, to the bit, with 1, 2 and 3 workers."""
    from drake_cito.run import run

    task = Task(beta=7.0, contact_model="vscm")
    results, plans = [], []
    for workers in (1, 2, 3):
        out = tmp_path / f"workers{workers}"
        run(task=task, settings=_with_workers(Settings(), workers), engine="drake",
            output=out, progress=False)
        results.append(_numbers(json.loads((out / "result.json").read_text())))
        with np.load(out / "trajectory.npz") as z:
            plans.append({k: z[k] for k in z.files})
        # the solver's history: (evaluation, elapsed s, cost, violation); not the clock
        plans[-1]["discovery_cost_history"] = np.delete(
            plans[-1]["discovery_cost_history"], 1, axis=1)
    assert {"u", "stage_u", "x"} <= set(plans[0])
    for r, plan in zip(results[1:], plans[1:]):
        assert r == results[0]
        for k, v in plans[0].items():
            assert np.array_equal(plan[k], v, equal_nan=v.dtype.kind == "f"), k
