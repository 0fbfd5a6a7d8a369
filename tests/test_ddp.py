"""The DDP solver (drake_cito/solvers): its core on a problem with a known optimum, its
derivatives against the program's gradient, and solves of the paper's programs."""

import dataclasses

import numpy as np
import pytest

from drake_cito.solvers import ddp
from drake_cito.task import TORQUE_LIMITS_NM, Task


def _lq_problem(seed=0, N=12, n=4, nw=2, bound=0.6):
    """x_{l+1} = A x_l + B w_l, sum_l (x_{l+1}' Q x_{l+1} + w_l' R w_l) + x_N' Qf x_N,
    |w| <= bound, from x0 = (1, 0, ...): the bound is active at the optimum."""
    rng = np.random.default_rng(seed)
    h = 0.1
    A = np.eye(n) + h * rng.normal(size=(n, n)) * 0.5
    B = h * rng.normal(size=(n, nw))
    Q, R, Qf = np.eye(n), 0.01 * np.eye(nw), 50 * np.eye(n)
    x0 = np.zeros(n)
    x0[0] = 3.0
    lo, hi = -bound * np.ones(nw), bound * np.ones(nw)

    def cost(xs, W):
        return float(sum(xs[l + 1] @ Q @ xs[l + 1] + W[l] @ R @ W[l] for l in range(N))
                     + xs[N] @ Qf @ xs[N])

    def forward(policy):
        xs, W = np.zeros((N + 1, n)), np.zeros((N, nw))
        xs[0] = x0
        for l in range(N):
            W[l] = policy(l, xs[l])
            xs[l + 1] = A @ xs[l] + B @ W[l]
        return ddp.Trajectory(xs=xs, w=W, cost=cost(xs, W))

    def linearize(traj):
        xs, W = traj.xs, traj.w
        return ddp.Linearization(
            A=np.repeat(A[None], N, 0), B=np.repeat(B[None], N, 0),
            cy=np.array([2 * Q @ xs[l + 1] for l in range(N)]),
            cw=np.array([2 * R @ W[l] for l in range(N)]),
            cyy=np.repeat(2 * Q[None], N, 0), cyw=np.zeros((N, n, nw)),
            cww=np.repeat(2 * R[None], N, 0), cx=2 * Qf @ xs[N], cxx=2 * Qf)

    prob = ddp.DdpProblem(forward=forward, linearize=linearize,
                          difference=lambda x, r: x - r, lo=lo, hi=hi)
    return prob, (A, B, Q, R, Qf, x0, lo, hi, N)


def _exact(data):
    """The same problem as one QP over all controls (the states eliminated), solved by
    Drake's Clarabel."""
    from pydrake.solvers import ClarabelSolver, MathematicalProgram

    A, B, Q, R, Qf, x0, lo, hi, N = data
    n, nw = B.shape
    # x_{l+1} = F[l] x0 + G[l] w (w stacked), then cost = w'Hw + 2 f'w + const.
    F, G = np.eye(n), np.zeros((n, N * nw))
    H, f = np.zeros((N * nw, N * nw)), np.zeros(N * nw)
    for l in range(N):
        F, G = A @ F, A @ G
        G[:, l * nw:(l + 1) * nw] += B
        Ql = Qf + Q if l == N - 1 else Q
        H += G.T @ Ql @ G
        f += G.T @ Ql @ F @ x0
        H[l * nw:(l + 1) * nw, l * nw:(l + 1) * nw] += R
    prog = MathematicalProgram()
    w = prog.NewContinuousVariables(N * nw, "w")
    prog.AddQuadraticCost(2 * H, 2 * f, w, is_convex=True)
    prog.AddBoundingBoxConstraint(np.tile(lo, N), np.tile(hi, N), w)
    res = ClarabelSolver().Solve(prog)
    assert res.is_success()
    w_star = res.GetSolution(w).reshape(N, nw)
    x, cost = x0.copy(), 0.0
    for l in range(N):
        x = A @ x + B @ w_star[l]
        cost += x @ Q @ x + w_star[l] @ R @ w_star[l]
    return w_star, cost + x @ Qf @ x


def test_box_qp_matches_the_clamped_optimum():
    # min 0.5 x'Hx + g'x on [-1, 1]^2 with H = diag(1, 4), g = (-3, 2): the first
    # coordinate clamps at 1 (unconstrained 3), the second is free at -0.5.
    x, free, _ = ddp.box_qp(np.diag([1.0, 4.0]), np.array([-3.0, 2.0]), -np.ones(2),
                            np.ones(2))
    np.testing.assert_allclose(x, [1.0, -0.5], atol=1e-12)
    assert free.tolist() == [False, True]


def test_regularization_schedule():
    """Failures compound the factor (Tassa's delta); a full step lowers mu, compounding
    over consecutive full steps; a short accepted step raises mu by one factor and
    resets it, so runs of short steps cannot compound mu upwards."""
    f0 = ddp.MU_FACTOR
    mu, factor = ddp.MU_START, 1.0
    mu, factor = ddp._increase(mu, factor)          # failure
    assert mu == pytest.approx(ddp.MU_START * f0)
    mu, factor = ddp._increase(mu, factor)          # second failure in a row
    assert mu == pytest.approx(ddp.MU_START * f0 ** 3)
    for _ in range(3):                              # short accepted steps: x f0 each
        mu, factor = ddp._after_step(mu, factor, ddp.STEP_SIZES[-1])
    assert mu == pytest.approx(ddp.MU_START * f0 ** 6) and factor == 1.0
    mu, factor = ddp._increase(mu, factor)          # a failure starts again at f0
    assert mu == pytest.approx(ddp.MU_START * f0 ** 7)
    mu, factor = ddp._after_step(mu, factor, ddp.STEP_SIZES[1])  # intermediate: kept
    assert mu == pytest.approx(ddp.MU_START * f0 ** 7) and factor == 1.0
    mu, factor = ddp._after_step(mu, factor, 1.0)   # full steps: down, compounding
    assert mu == pytest.approx(ddp.MU_START * f0 ** 6)
    mu, factor = ddp._after_step(mu, factor, 1.0)
    assert mu == pytest.approx(ddp.MU_START * f0 ** 4)
    for _ in range(10):                             # floored at MU_MIN
        mu, factor = ddp._after_step(mu, factor, 1.0)
    assert mu == ddp.MU_MIN


def test_mu_stays_within_its_largest_value():
    """Accepted short steps raise mu by one factor each, and compounding failures by
    more, but neither beyond MU_MAX. (Before, runs of short steps took mu to 1e12-1e14
    at the end of MuJoCo SCM beta = 5 and 6, the solver crawling with steps the
    regularization made negligible.)"""
    mu, factor = ddp.MU_MAX / ddp.MU_FACTOR, 1.0
    for _ in range(3):
        mu, factor = ddp._after_step(mu, factor, ddp.STEP_SIZES[-1])
        assert mu == ddp.MU_MAX and factor == 1.0
    mu, factor = ddp._increase(ddp.MU_MAX / ddp.MU_FACTOR, ddp.MU_FACTOR)  # x 100
    assert mu == ddp.MU_MAX


def _solve_that_fails(cww: float):
    """DDP from w = 0 on a problem whose cost is sum w^2 (its minimum is the start) but
    whose linearisation claims a gradient of 1 and a control Hessian of cww I: no step
    can lower the cost, and with cww very negative no Q_ww + mu I is positive definite."""
    N, n, nw = 5, 2, 2

    def forward(policy):
        xs, W = np.zeros((N + 1, n)), np.zeros((N, nw))
        for l in range(N):
            W[l] = policy(l, xs[l])
        return ddp.Trajectory(xs=xs, w=W, cost=float(np.sum(W ** 2)))

    def linearize(traj):
        return ddp.Linearization(
            A=np.repeat(np.eye(n)[None], N, 0), B=np.zeros((N, n, nw)),
            cy=np.zeros((N, n)), cw=np.ones((N, nw)), cyy=np.zeros((N, n, n)),
            cyw=np.zeros((N, n, nw)), cww=np.repeat(cww * np.eye(nw)[None], N, 0),
            cx=np.zeros(n), cxx=np.zeros((n, n)))

    prob = ddp.DdpProblem(forward=forward, linearize=linearize,
                          difference=lambda x, r: x - r, lo=-np.ones(nw), hi=np.ones(nw))
    return ddp.solve(prob, np.zeros((N, nw)), max_iterations=100, cost_tolerance=1e-9,
                     gradient_tolerance=1e-9)


def test_a_solve_that_never_descends_stalls_after_trying_the_largest_mu():
    """A linearisation that points the wrong way (the cost is sum w^2, at its minimum
    w = 0, but the model's gradient is 1): no step is ever accepted, mu rises, compounding,
    and the solve ends as stalled once a step at MU_MAX has failed too, at the start."""
    res = _solve_that_fails(cww=1.0)
    assert res.status == "stalled"
    tried = [mu for (_, mu, *_) in res.log]
    assert max(tried) == ddp.MU_MAX and tried[-1] == ddp.MU_MAX
    assert all(a < b for a, b in zip(tried, tried[1:]))  # every iteration a failure
    assert res.derivative_passes == 1 and res.trajectory.cost == 0.0


def test_a_solve_whose_q_ww_is_never_positive_definite_stalls_after_the_largest_mu():
    """The other failure: Q_ww + mu I not positive definite at every mu up to MU_MAX
    (cww = -2 MU_MAX I). mu rises as after rejected steps, 1e10 is tried, and the solve
    stalls without a rollout beyond the start's."""
    res = _solve_that_fails(cww=-2 * ddp.MU_MAX)
    assert res.status == "stalled"
    assert [mu for (_, mu, *_) in res.log] == [
        ddp.MU_START * f for f in (1, 10, 1e3, 1e6, 1e8)]
    assert res.rollouts == 1


def test_ddp_reaches_the_exact_optimum_of_a_box_constrained_lq_problem():
    """With a cost tolerance of 0 only the first-order condition can stop the solve: it
    converges, the projected gradient at most 1e-10, at the QP's optimum."""
    prob, data = _lq_problem()
    w_star, c_star = _exact(data)
    assert np.any(np.isclose(np.abs(w_star), 0.6, atol=1e-6)), "no bound active"
    res = ddp.solve(prob, np.zeros_like(w_star), max_iterations=50, cost_tolerance=0.0,
                    gradient_tolerance=1e-10)
    assert res.status == "converged" and res.gradient <= 1e-10
    assert res.trajectory.cost == pytest.approx(c_star, rel=1e-7)
    np.testing.assert_allclose(res.trajectory.w, w_star, atol=1e-5)
    # One derivative pass per accepted iterate; a linear model needs few.
    assert res.derivative_passes <= 10


def test_the_projected_gradient_is_the_costs_gradient_by_finite_differences():
    """Inside the box (bounds far away) the projected gradient is max |dJ/dw|, the
    adjoint recursion's gradient: central differences of the LQ problem's cost agree."""
    prob, data = _lq_problem(bound=1e3)
    N, nw = data[-1], data[1].shape[1]
    w = np.random.default_rng(2).uniform(-0.5, 0.5, (N, nw))
    traj = prob.forward(lambda l, x: w[l])
    h, fd = 1e-6, np.zeros_like(w)
    for l in range(N):
        for i in range(nw):
            d = np.zeros_like(w)
            d[l, i] = h
            fd[l, i] = (prob.forward(lambda j, x: (w + d)[j]).cost
                        - prob.forward(lambda j, x: (w - d)[j]).cost) / (2 * h)
    g = ddp.projected_gradient(prob.linearize(traj), w, prob.lo, prob.hi)
    assert np.abs(fd).max() > 1.0
    assert g == pytest.approx(np.abs(fd).max(), rel=1e-7)


def _program(model, beta=7.0, engine="mujoco", **solver):
    from drake_cito.engines import make_engine
    from drake_cito.program import Problem
    from drake_cito.settings import Settings, SolverSettings
    from drake_cito.task import Task

    task = Task(beta=beta, contact_model=model)
    settings = Settings(workers=1, solver=SolverSettings(solver="ddp", **solver))
    return Problem(task, settings, make_engine(engine, task, settings))


@pytest.mark.parametrize("model", ["scm", "vscm"])
def test_ddp_cost_and_derivatives_are_the_programs(model):
    """The forward pass' cost is Problem.evaluate's to rounding, and the control-step
    Jacobians and cost derivatives, chained backwards (the costates), give the program's
    own gradient (rollout.py's forward sensitivities) to rounding."""
    from drake_cito.solvers.program_ddp import ProgramDdp

    problem = _program(model)
    adapter = ProgramDdp(problem)
    rng = np.random.default_rng(1)
    u = rng.uniform(-0.3, 0.3, (problem.N, 7)) * adapter.scale[:7]
    p = rng.uniform(20.0, 90.0, problem.N) if model == "vscm" else None
    w = adapter.scaled(u, p)
    traj = adapter.forward(lambda l, x: w[l])
    ev = problem.evaluate(np.concatenate([u.ravel()] + ([p] if p is not None else [])))
    assert traj.cost == pytest.approx(ev.cost, rel=1e-12)
    lin = adapter.linearize(traj)
    lam, grad = lin.cx, np.zeros_like(w)
    for l in range(problem.N - 1, -1, -1):
        vy = lam + lin.cy[l]
        grad[l] = lin.B[l].T @ vy + lin.cw[l]
        lam = lin.A[l].T @ vy
    g = ev.grad[:7 * problem.N].reshape(problem.N, 7)
    if p is not None:
        g = np.column_stack([g, ev.grad[7 * problem.N:]])
    np.testing.assert_allclose(grad, g * adapter.scale, rtol=0,
                               atol=1e-9 * np.abs(g * adapter.scale).max())


def test_ddp_solves_vscm_on_mujoco_to_the_papers_criterion(tmp_path):
    """VSCM, beta = 7, MuJoCo, from zero torques, through run() as `solve --solver ddp
    --method paper` does. SNOPT's plan on this case costs 0.0175 (bench_solve: 55
    evaluations); DDP's 0.0014 in 10 iterations. The bound below is SNOPT's cost: DDP
    must not end above it. It stops as stalled, a success after its progress: the cost
    stops falling while the projected gradient is still about 0.2, not below the
    optimality tolerance."""
    from drake_cito.result import load_result
    from drake_cito.run import PAPER_SUCCESS_POSITION_ERROR_M, run
    from drake_cito.settings import Settings, SolverSettings
    from drake_cito.task import Task

    settings = Settings(workers=1, solver=SolverSettings(solver="ddp"))
    res = run(task=Task(beta=7.0, contact_model="vscm"), settings=settings, engine="mujoco",
              output=tmp_path, method="paper", progress=False)
    assert res["solver"] == "ddp" and res["solver_status"] == "stalled"
    assert res["success"] and res["paper_success"]
    assert res["position_error_m"] < PAPER_SUCCESS_POSITION_ERROR_M
    assert res["cost"] < 0.0175
    # What it cost: at most one derivative pass per iteration and one for the last plan
    # (its gradient names the stop), none for the final evaluation (a plain rollout
    # counted with the others); every rollout in the history.
    assert 2 <= res["derivative_passes"] <= res["iterations"] + 1
    assert res["evaluations"] == res["plain_rollouts"]
    info, arrays, _, _ = load_result(tmp_path)
    assert info["cost"] == res["cost"]
    hist = arrays["discovery_cost_history"]
    assert hist.shape == (res["evaluations"], 4)
    assert hist[-1, 2] == pytest.approx(res["cost"], rel=1e-12) and hist[0, 2] > 100 * res["cost"]
    assert np.all(np.abs(arrays["u"]) <= TORQUE_LIMITS_NM + 1e-12)
    assert np.all((arrays["k"] >= 0) & (arrays["k"] <= Task().stiffness_N))


def test_ddp_settings_are_validated(tmp_path):
    from drake_cito.settings import Settings, SolverSettings, load_settings, validate_settings

    f = tmp_path / "s.yaml"
    f.write_text("solver:\n  solver: ddp\n  ddp:\n    cost_tolerance: 0.01\n")
    assert load_settings(f).solver.ddp.cost_tolerance == 0.01
    for bad in (0.0, 1.0, float("nan")):
        with pytest.raises(ValueError, match="solver.ddp.cost_tolerance"):
            validate_settings(Settings(solver=SolverSettings(
                ddp=dataclasses.replace(SolverSettings().ddp, cost_tolerance=bad))))
    f.write_text("solver:\n  ddp:\n    tolerance: 0.01\n")
    with pytest.raises(ValueError, match="tolerance"):
        load_settings(f)


def test_ddp_refuses_cccm(tmp_path):
    """In one line, exit 2, naming the solvers that take it; and from the library."""
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-m", "drake_cito.cli", "solve", "--contact-model",
                        "cccm", "--solver", "ddp", "--output", str(tmp_path / "r")],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1
    assert "snopt" in p.stderr and "ipopt" in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "r").exists()
    from drake_cito.solve import solve

    with pytest.raises(ValueError, match="cccm"):
        solve(_program("cccm"))


@pytest.mark.parametrize("engine", ["mujoco", "drake"])
def test_an_evaluation_without_derivatives_is_the_same_plan(engine):
    """Problem.evaluate(x, derivatives=False) (DDP's report of its last iterate): the
    cost and every output of the evaluation with derivatives, to rounding, no gradient;
    and a later evaluate(x) that needs the gradient rolls out again instead of taking
    the gradient-free one from the cache."""
    problem = _program("vscm", beta=7.0, engine=engine)
    rng = np.random.default_rng(1)
    N = problem.N
    u = rng.uniform(-0.2, 0.2, size=(N, 7)) * TORQUE_LIMITS_NM
    x = np.concatenate([u.ravel(), np.full(N, 0.5 * Task().stiffness_N)])
    plain = problem.evaluate(x, derivatives=False)
    assert plain.grad is None and np.isfinite(plain.cost)
    full = problem.evaluate(x)
    assert full is not plain and full.grad is not None and np.all(np.isfinite(full.grad))
    assert plain.cost == pytest.approx(full.cost, rel=1e-12)
    for name in ("p_WO", "rpy_WO", "phi", "gamma", "v_WE", "x"):
        np.testing.assert_allclose(getattr(plain.rollout, name), getattr(full.rollout, name),
                                   rtol=1e-12, atol=1e-12, err_msg=name)
    assert problem.evaluate(x, derivatives=False) is full  # the cache serves both now
