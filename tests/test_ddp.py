"""The DDP solver (drake_cito/solvers): its core on a problem with a known optimum, its
derivatives against the program's gradient, and solves of the paper's programs."""

import dataclasses

import numpy as np
import pytest

from drake_cito.solvers import ddp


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


def test_ddp_reaches_the_exact_optimum_of_a_box_constrained_lq_problem():
    prob, data = _lq_problem()
    w_star, c_star = _exact(data)
    assert np.any(np.isclose(np.abs(w_star), 0.6, atol=1e-6)), "no bound active"
    res = ddp.solve(prob, np.zeros_like(w_star), max_iterations=50, cost_tolerance=1e-12)
    assert res.status == "converged"
    assert res.trajectory.cost == pytest.approx(c_star, rel=1e-7)
    np.testing.assert_allclose(res.trajectory.w, w_star, atol=1e-5)
    # One derivative pass per accepted iterate; a linear model needs few.
    assert res.derivative_passes <= 10
