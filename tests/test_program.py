"""The assembled programs: gradients, short solves, result files, failure handling."""

import dataclasses
import json
import re

import numpy as np
import pytest

from drake_cito.engines import make_engine
from drake_cito.program import Problem
from drake_cito.result import RESULT_KEYS, _atomic_write, load_result
from drake_cito.settings import Settings, SolverSettings
from drake_cito.solve import solve
from drake_cito.task import Task, load_task


@pytest.fixture(scope="module")
def mujoco7():
    return make_engine("mujoco", Task(beta=7.0), Settings())


def _problem(engine, model, iterations=3, **solver):
    task = Task(beta=7.0, contact_model=model)
    settings = Settings(solver=SolverSettings(max_iterations=iterations, **solver))
    return Problem(task, settings, engine)


def _random_point(problem, rng):
    x = problem.initial_guess.copy()
    x[:7 * problem.N] = 0.5 * rng.standard_normal(7 * problem.N)
    if problem.contact.name == "vscm":
        x[7 * problem.N:problem.nz] = rng.uniform(20, 80, problem.N)
    elif problem.contact.name == "cccm":  # a gentle virtual push, gamma_l in [0, 0.3] N
        x[7 * problem.N:problem.nz] = rng.uniform(0, 0.3, problem.N)
    if problem.ns:
        x[problem.nz:] = rng.uniform(0, 1, problem.N)
    return x


@pytest.mark.parametrize("model", ["cccm", "scm", "vscm"])
def test_cost_gradient_matches_central_differences(mujoco7, model):
    rng = np.random.default_rng(1)
    problem = _problem(mujoco7, model)
    x = _random_point(problem, rng)
    ev = problem.evaluate(x)
    for _ in range(2):
        d = rng.standard_normal(x.size)
        d /= np.linalg.norm(d)
        h = 1e-5
        fd = (problem.evaluate(x + h * d).cost - problem.evaluate(x - h * d).cost) / (2 * h)
        assert ev.grad @ d == pytest.approx(fd, rel=1e-4, abs=1e-7)


def test_cccm_constraint_jacobian_matches_central_differences(mujoco7):
    from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff

    rng = np.random.default_rng(2)
    problem = _problem(mujoco7, "cccm")
    x = _random_point(problem, rng)
    J = ExtractGradient(problem._complementarity(InitializeAutoDiff(x)[:, 0]))
    d = rng.standard_normal(x.size)
    d /= np.linalg.norm(d)
    h = 1e-5
    fd = (problem._complementarity(x + h * d) - problem._complementarity(x - h * d)) / (2 * h)
    np.testing.assert_allclose(J @ d, fd, rtol=1e-4, atol=1e-7)


@pytest.mark.parametrize("model", ["cccm", "scm", "vscm"])
def test_a_few_iterations_lower_the_cost(mujoco7, model):
    problem = _problem(mujoco7, model, iterations=4)
    initial = problem.evaluate(problem.initial_guess).cost
    sol = solve(problem)
    assert sol.cost < initial
    assert sol.evaluation.violation <= problem.settings.solver.feasibility_tolerance


def test_cccm_constraints_hold_at_the_solution(mujoco7):
    problem = _problem(mujoco7, "cccm", iterations=8)
    sol = solve(problem)
    r = sol.evaluation.rollout
    _, _, s = problem.split(sol.evaluation.x)
    tol = problem.settings.solver.feasibility_tolerance
    assert r.phi.min() >= -tol
    assert np.max(r.phi * r.gamma - s) <= tol


def test_result_files_have_every_key_and_reload(tmp_path):
    from drake_cito.run import run

    task = Task(beta=7.0, contact_model="vscm")
    settings = Settings(solver=SolverSettings(max_iterations=2))
    run(task=task, settings=settings, engine="mujoco", output=tmp_path, method="paper",
        progress=False)
    info = json.loads((tmp_path / "result.json").read_text())
    assert all(k in info for k in RESULT_KEYS)
    assert load_task(tmp_path / "task.yaml") == task
    _, arrays, task2, settings2 = load_result(tmp_path)
    assert task2 == task and settings2 == settings
    assert arrays["u"].shape == (20, 7) and arrays["x"].shape == (101, 27)
    log = (tmp_path / "solver.log").read_text(errors="replace")
    # SNOPT took the settings' line-search tolerance (its own default is 0.9).
    assert re.search(r"Linesearch tolerance\.*\s+0\.99", log), log[:3000]


def test_settings_reject_a_line_search_tolerance_outside_0_1():
    from drake_cito.settings import validate_settings

    for bad in (0.0, 1.0, -0.5, float("nan")):
        with pytest.raises(ValueError, match="snopt_linesearch_tolerance"):
            validate_settings(Settings(solver=SolverSettings(snopt_linesearch_tolerance=bad)))


def test_result_loading_rejects_bad_directories(tmp_path):
    with pytest.raises(ValueError, match="no result"):
        load_result(tmp_path)
    (tmp_path / "result.json").write_text(json.dumps({"task_version": 0}))
    with pytest.raises(ValueError, match="task version"):
        load_result(tmp_path)


def test_unavailable_solver_names_the_other(monkeypatch):
    import drake_cito.solve as solve_module

    class Missing:
        def available(self):
            return False

        def enabled(self):
            return False

    monkeypatch.setattr(solve_module, "SnoptSolver", Missing)
    with pytest.raises(ValueError, match="--solver ipopt"):
        solve_module.make_solver("snopt")


def test_interrupt_keeps_the_best_iterate(mujoco7):
    calls = []

    def interrupt(evaluation, *_):
        calls.append(evaluation)
        if evaluation == 6:
            raise KeyboardInterrupt

    task = Task(beta=7.0, contact_model="scm")
    problem = Problem(task, Settings(), mujoco7, progress=interrupt)
    sol = solve(problem)
    assert sol.status == "interrupted" and not sol.success
    assert sol.cost == min(c for (_, _, c, _) in problem.stats.history)


def test_nan_rollout_is_an_undefined_point_not_a_crash(mujoco7, monkeypatch):
    problem = _problem(mujoco7, "scm", iterations=5)
    # A step with a torque above 3 N m diverges, in the forward passes (steps) and in
    # the plain rollouts (step) alike (measured: 10 of the 18 evaluations go bad, the
    # cost still falls from 787 to 187).
    engine = problem.engine
    steps, step = engine.steps, engine.step

    def nan_steps(x, u, g, count):
        return steps(x, u, g, count) * (np.nan if np.abs(u).max() > 3.0 else 1.0)

    def nan_step(x, u, g, derivatives=False):
        res = step(x, u, g, derivatives=derivatives)
        if np.abs(u).max() > 3.0:
            res.x_next = res.x_next * np.nan
        return res

    monkeypatch.setattr(engine, "steps", nan_steps)
    monkeypatch.setattr(engine, "step", nan_step)
    sol = solve(problem)
    assert any(np.isnan(c) for (_, _, c, _) in problem.stats.history)  # it did go bad
    assert np.isfinite(sol.cost)


def test_interrupted_write_leaves_no_file(tmp_path):
    target = tmp_path / "result.json"

    def fail(f):
        f.write(b"{")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        _atomic_write(target, fail)
    assert list(tmp_path.iterdir()) == []


def test_settings_reject_bad_solver():
    from drake_cito.settings import validate_settings

    with pytest.raises(ValueError, match="solver"):
        validate_settings(dataclasses.replace(Settings(), solver=SolverSettings(solver="lbfgs")))


@pytest.mark.parametrize("solver", ["snopt", "ipopt"])
def test_stall_rule_ends_the_solve_with_the_best_iterate(mujoco7, solver):
    problem = _problem(mujoco7, "scm", iterations=150, solver=solver, stall_evaluations=5)
    sol = solve(problem)
    assert sol.status == "stalled" and sol.success
    assert sol.cost == min(c for (_, _, c, _) in problem.stats.history)


def test_a_solve_cut_at_two_iterations_is_not_a_success(mujoco7):
    problem = _problem(mujoco7, "vscm", iterations=2, stall_evaluations=0)
    sol = solve(problem)
    assert sol.status == "iteration_limit" and sol.solver_code == 32
    assert sol.success is False


def test_solver_codes_map_to_outcomes():
    from drake_cito.solve import STATUSES, classify

    assert classify("snopt", 1) == "converged"
    assert classify("snopt", 32) == "iteration_limit"
    assert classify("snopt", 34) == "time_limit"
    assert classify("snopt", 41) == "numerical_error"
    assert classify("snopt", 13) == "failed"  # infeasible
    assert classify("snopt", 999) == "failed"  # a code SNOPT does not document
    # Every code maps into STATUSES, and the two tables reach every outcome but our own
    # stall rule (a misspelt outcome or a dropped row would show here); Ipopt's codes
    # are checked against its own wording in test_ipopt_status.py.
    seen = {classify(s, c) for s in ("snopt", "ipopt") for c in range(-5, 100)}
    assert seen <= set(STATUSES)
    assert seen == set(STATUSES) - {"stalled"}


def test_a_warm_start_never_comes_back_worse(mujoco7):
    """A feasible initial guess is a floor: whatever SNOPT does, the plan reported costs
    no more than the one it was given."""
    task = Task(beta=7.0, contact_model="vscm")
    settings = Settings(solver=SolverSettings(max_iterations=3, stall_evaluations=0))
    first = solve(Problem(task, settings, mujoco7))
    warm = Problem(task, settings, mujoco7, initial_guess=first.evaluation.x)
    # A bad final iterate from the solver: the choice must still be the warm start.
    from drake_cito import solve as solve_module

    given = warm.evaluate(warm.initial_guess)
    worse = warm.initial_guess.copy()
    worse[:7] += 5.0
    assert warm.evaluate(worse).cost > given.cost
    chosen = solve_module._choose(warm, worse, given)
    assert chosen.cost <= given.cost
    sol = solve(Problem(task, settings, mujoco7, initial_guess=first.evaluation.x))
    assert sol.cost <= first.cost


def test_a_diverging_mujoco_rollout_is_unstable_not_finite(mujoco7):
    from drake_cito.contact import make_contact_model
    from drake_cito.rollout import rollout

    x0 = mujoco7.initial_state()
    x0[14 + 3] = 1e200  # MuJoCo would reset this silently with its auto-reset on
    task = Task(beta=7.0, contact_model="scm")
    r = rollout(mujoco7, make_contact_model(task), np.zeros((20, 7)), steps_per_control=5,
                x0=x0)
    assert not r.finite
    assert np.isnan(r.p_WO).all()
    # The next rollout is clean again: nothing of the blow-up is inherited.
    r2 = rollout(mujoco7, make_contact_model(task), np.zeros((20, 7)), steps_per_control=5)
    assert r2.finite


def test_unstable_rollouts_are_counted(mujoco7, monkeypatch):
    problem = _problem(mujoco7, "scm", iterations=5)
    x = problem.initial_guess.copy()
    x[:7] = 1e300  # torques no engine survives
    ev = problem.evaluate(x)
    assert np.isnan(ev.cost) and problem.stats.unstable_rollouts == 1


def test_two_identical_solves_give_identical_files(tmp_path):
    from drake_cito.run import run

    task = Task(beta=7.0, contact_model="vscm")
    settings = Settings(solver=SolverSettings(max_iterations=4))
    infos, arrays = [], []
    for name in ("a", "b"):
        run(task=task, settings=settings, engine="mujoco", output=tmp_path / name,
            method="paper", progress=False)
        info, arr, _, _ = load_result(tmp_path / name)
        infos.append(info)
        arrays.append(arr)
    np.testing.assert_array_equal(arrays[0]["u"], arrays[1]["u"])
    np.testing.assert_array_equal(arrays[0]["x"], arrays[1]["x"])
    timing = ("solve_time_s", "time_share", "ms_per_evaluation", "stages", "total_time_s",
              "discovery")
    assert {k: v for k, v in infos[0].items() if k not in timing} == \
        {k: v for k, v in infos[1].items() if k not in timing}
    assert {k: v for k, v in infos[0]["discovery"].items() if k not in timing} == \
        {k: v for k, v in infos[1]["discovery"].items() if k not in timing}


def _paper_cost(task, p_WO, rpy, v_WE, gamma) -> float:
    """Paper Section II-D's c_f + c_i written out here: w1 ||(p - p_goal) / d0||^2 +
    w2 ||rpy||^2 + (t_c / N) sum_l (w3 ||v_l||^2 + w4 gamma_l^2), d0 the start's distance
    to the goal."""
    w = task.weights()
    d0 = np.linalg.norm(np.asarray(task.goal_offset_m))
    e = (np.asarray(p_WO) - task.goal_position_W()) / d0
    a = task.control_period_s / task.num_control_steps
    return float(w.w1 * np.sum(e ** 2) + w.w2 * np.sum(np.asarray(rpy) ** 2)
                 + a * (w.w3 * np.sum(np.asarray(v_WE) ** 2)
                        + w.w4 * np.sum(np.asarray(gamma) ** 2)))


def test_the_task_cost_is_the_papers_and_its_derivatives_are_exact():
    """cost.TaskCost on observations affine in n variables z (so that the cost is a
    quadratic in z): its value is the paper's formula, its gradients are central
    differences of it (exact for a quadratic, to rounding) and its Gauss-Newton Hessians
    the central differences of the gradients (the exact Hessian of affine residuals)."""
    from drake_cito.cost import TaskCost

    task = Task(beta=7.0, contact_model="vscm", goal_offset_m=[0.2, -0.1])
    c = TaskCost(task)
    assert c.scale == pytest.approx(np.hypot(0.2, 0.1), rel=1e-15)
    rng = np.random.default_rng(7)
    n, L = 5, task.num_control_steps
    p0, Jp = task.goal_position_W() + rng.normal(0, 0.05, 3), rng.normal(0, 0.1, (3, n))
    r0, Jr = rng.normal(0, 0.1, 3), rng.normal(0, 0.1, (3, n))
    v0, Jv = rng.normal(0, 0.5, (L, 3)), rng.normal(0, 0.5, (L, 3, n))
    g0, Jg = rng.uniform(0, 50, L), rng.normal(0, 10, (L, n))

    def observed(z):
        return p0 + Jp @ z, r0 + Jr @ z, v0 + Jv @ z, g0 + Jg @ z

    def cost(z):
        p, r, v, g = observed(z)
        return c.terminal(p, r) + c.running(v, g)

    def gradient(z):
        p, r, v, g = observed(z)
        return c.terminal_gradient(p, r, Jp, Jr) + c.running_gradient(v, Jv, g, Jg)

    z = rng.normal(0, 0.3, n)
    assert cost(z) == pytest.approx(_paper_cost(task, *observed(z)), rel=1e-13)
    h, eye = 1e-4, np.eye(n)
    fd = np.array([(cost(z + h * d) - cost(z - h * d)) / (2 * h) for d in eye])
    np.testing.assert_allclose(gradient(z), fd, rtol=1e-7, atol=1e-9 * np.abs(fd).max())
    hess = c.terminal_hessian(Jp, Jr) + c.running_hessian(Jv, Jg)
    fd = np.array([(gradient(z + h * d) - gradient(z - h * d)) / (2 * h) for d in eye])
    np.testing.assert_allclose(hess, fd, rtol=1e-7, atol=1e-9 * np.abs(fd).max())
    # Poses in a batch cost what each costs alone, to the last bit.
    P, R = p0 + rng.normal(0, 0.05, (4, 2, 3)), rng.normal(0, 0.1, (4, 2, 3))
    assert np.array_equal(c.terminal(P, R), [[c.terminal(p, r) for p, r in zip(ps, rs)]
                                             for ps, rs in zip(P, R)])


def test_every_user_of_the_task_cost_is_the_one_definition(mujoco7, b7_plan, settings):
    """One rollout (a real push, VSCM beta = 7 on MuJoCo) costed by each of the task
    cost's users: the program, DDP's forward pass and its cost derivatives, the physical
    method's objective (its extra terms weighted 0) over the nominal and a batch of
    scene poses, and the MPC. Each is cost.TaskCost's number to the last bit, and that
    is the paper's formula."""
    from drake_cito.control.mpc import PredictiveSampling
    from drake_cito.cost import TaskCost
    from drake_cito.solvers.program_ddp import ProgramDdp
    from drake_cito.stages.objective import ExecutionObjective

    task = Task(beta=7.0, contact_model="vscm")
    c = TaskCost(task)
    problem = Problem(task, Settings(workers=1), mujoco7)
    k = np.linspace(30.0, 90.0, problem.N)
    ev = problem.evaluate(np.concatenate([b7_plan.ravel(), k]))
    r = ev.rollout
    assert np.linalg.norm(r.p_WO - r.x[0, 11:14]) > 0.1  # the cube was pushed
    E = c.terminal(r.p_WO, r.rpy_WO)
    assert ev.cost == E + c.running(r.v_WE, r.gamma)
    assert ev.cost == pytest.approx(_paper_cost(task, r.p_WO, r.rpy_WO, r.v_WE, r.gamma),
                                    rel=1e-13)
    np.testing.assert_array_equal(
        ev.grad, c.terminal_gradient(r.p_WO, r.rpy_WO, r.dp_WO, r.drpy_WO)
        + c.running_gradient(r.v_WE, r.dv_WE, r.gamma, r.dgamma))

    adapter = ProgramDdp(problem)
    w = adapter.scaled(b7_plan, k)
    traj = adapter.forward(lambda l, x: w[l])
    seen = [mujoco7.observe(x) for x in traj.xs[1:]]  # its own states, at the steps' ends
    gamma = [problem.contact.gamma(o.phi, k_l)[0] for o, k_l in zip(seen, k)]
    assert traj.cost == c.terminal(seen[-1].p_WO, seen[-1].rpy_WO) + c.running(
        np.array([o.v_WE for o in seen]), np.array(gamma))
    assert traj.cost == pytest.approx(ev.cost, rel=1e-12)  # the same physics, stepped apart
    lin = adapter.linearize(traj)
    obs = mujoco7.observe(traj.xs[-1], derivatives=True)
    np.testing.assert_array_equal(lin.cx, c.terminal_gradient(
        obs.p_WO, obs.rpy_WO, obs.p_WO_x, obs.rpy_WO_x))
    np.testing.assert_array_equal(lin.cxx, c.terminal_hessian(obs.p_WO_x, obs.rpy_WO_x))

    off = dataclasses.replace(settings, physical=dataclasses.replace(
        settings.physical, ee_speed_weight=0.0, stray_contact_weight=0.0))
    objective = ExecutionObjective(task, off, [mujoco7])
    executed = {"p_WO": r.p_WO, "rpy_WO": r.rpy_WO, "v_WE": r.v_WE, "phi": r.phi,
                "stray_contacts": np.zeros(problem.N, dtype=int)}
    terms = objective._terms(executed, 0)
    assert terms["task_cost"] == terms["cost"] == E
    poses = np.stack([r.p_WO, r.p_WO + [0.01, -0.02, 0.0]])[None]
    turns = np.stack([r.rpy_WO, r.rpy_WO + [0.0, 0.0, 0.1]])[None]
    scene = objective._scene_costs(poses, turns, 0)
    assert scene[0, 0] == E
    assert scene[0, 1] == c.terminal(poses[0, 1], turns[0, 1])

    mpc = PredictiveSampling(task=task, settings=settings, samples=0)
    assert mpc.cost(executed) == E
