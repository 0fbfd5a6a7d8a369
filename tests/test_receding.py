"""The receding-horizon DDP (solvers/receding.py) on a linear-quadratic problem, against
the finite-horizon LQR of its Riccati recursion."""

import numpy as np
import pytest

from drake_cito.solvers import ddp
from drake_cito.solvers.receding import RecedingHorizon

# A double integrator stepped at 0.1 s, steered by a force; the running cost reads the
# state each step ends in (ddp.py's convention), the final cost the last state.
DT = 0.1
A = np.array([[1.0, DT], [0.0, 1.0]])
B = np.array([[0.5 * DT ** 2], [DT]])
Q, R, F = np.diag([1.0, 0.1]), np.array([[0.01]]), np.diag([100.0, 10.0])
N = 12
WIDE = 1e6  # bounds that never bind


def lq_problem(x0: np.ndarray, n: int) -> ddp.DdpProblem:
    """The LQ problem over n steps from x0 as ddp.py takes it."""
    def forward(policy):
        xs, w = np.empty((n + 1, 2)), np.empty((n, 1))
        xs[0] = x0
        cost = 0.0
        for l in range(n):
            w[l] = policy(l, xs[l])
            xs[l + 1] = A @ xs[l] + B @ w[l]
            cost += 0.5 * xs[l + 1] @ Q @ xs[l + 1] + 0.5 * w[l] @ R @ w[l]
        cost += 0.5 * xs[n] @ F @ xs[n]
        return ddp.Trajectory(xs=xs, w=w, cost=float(cost))

    def linearize(traj):
        return ddp.Linearization(
            A=np.tile(A, (n, 1, 1)), B=np.tile(B, (n, 1, 1)), cy=traj.xs[1:] @ Q,
            cw=traj.w @ R, cyy=np.tile(Q, (n, 1, 1)), cyw=np.zeros((n, 2, 1)),
            cww=np.tile(R, (n, 1, 1)), cx=F @ traj.xs[n], cxx=F)

    return ddp.DdpProblem(forward=forward, linearize=linearize,
                          difference=lambda x, x_ref: x - x_ref,
                          lo=np.full(1, -WIDE), hi=np.full(1, WIDE))


def riccati_gains() -> list[np.ndarray]:
    """K_l (1, 2) of the optimal policy w_l = K_l x_l, l = 0 ... N - 1."""
    P, gains = F, []
    for _ in range(N):
        S = Q + P  # the Hessian of what follows a step, in the state the step ends in
        K = -np.linalg.solve(R + B.T @ S @ B, B.T @ S @ A)
        P = A.T @ S @ A + A.T @ S @ B @ K
        gains.append(K)
    return gains[::-1]


def test_replans_from_disturbed_states_are_the_lqr_policy():
    """One Newton step per replan (mu_start = 0), the world pushed off the plan after every
    step: each replan's first control is the LQR's K_l x_l of the state it observed, and
    its gains are K_l, to rounding. A replan from a state other than the observed one, over
    the wrong number of steps or with regularization left in its step changes both."""
    rng = np.random.default_rng(3)
    K = riccati_gains()
    horizon = RecedingHorizon(first_iterations=1, iterations=1, mu_start=0.0)
    x = np.array([1.0, -0.5])
    for l in range(N):
        problem = lq_problem(x, N - l)
        plan = horizon.replan(problem, warm=np.zeros((N, 1)) if l == 0 else None)
        assert len(plan.trajectory.w) == N - l
        w = horizon.feedback(problem.difference, x, plan.trajectory.xs[0], problem.lo,
                             problem.hi)
        np.testing.assert_allclose(w, K[l] @ x, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(horizon.gains[0], K[l], rtol=1e-9, atol=1e-12)
        x = A @ x + B @ w + rng.normal(0.0, 0.05, 2)


def test_the_feedback_between_replans_is_the_plans_gain_times_the_deviation():
    """Off the plan's predicted state by dx, the control is w_0 + K_0 dx (the LQR's
    K_0 x as well, the policy being linear)."""
    x0 = np.array([0.3, 0.2])
    horizon = RecedingHorizon(first_iterations=1, iterations=1, mu_start=0.0)
    problem = lq_problem(x0, N)
    plan = horizon.replan(problem, warm=np.zeros((N, 1)))
    dx = np.array([0.01, -0.02])
    w = horizon.feedback(problem.difference, x0 + dx, x0, problem.lo, problem.hi)
    np.testing.assert_allclose(w, riccati_gains()[0] @ (x0 + dx), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(w, plan.trajectory.w[0] + plan.gains[0] @ dx, rtol=1e-12)


def test_a_later_replan_starts_from_the_last_plans_remaining_steps():
    """The warm start of replan l + 1 is plan l without its first step: the first rollout
    of the replan applies exactly those controls (regularized steps, far from the
    optimum, so that the warm start matters)."""
    horizon = RecedingHorizon(first_iterations=2, iterations=1)
    first = horizon.replan(lq_problem(np.array([1.0, 0.0]), N), warm=np.full((N, 1), 0.5))
    problem = lq_problem(first.trajectory.xs[1] + 0.01, N - 1)
    started, forward = [], problem.forward

    def recording(policy):
        traj = forward(policy)
        if not started:
            started.append(traj.w.copy())
        return traj

    problem.forward = recording
    horizon.replan(problem)
    np.testing.assert_array_equal(started[0], first.trajectory.w[1:])


def test_the_iteration_counts_are_fixed():
    """The first replan runs first_iterations backward passes, the later ones iterations,
    even past the optimum: on the LQ problem the first Newton step (mu_start = 0) is exact,
    so any gradient tolerance (the solvers' default 1e-4 included) would end the replan
    there as converged after one."""
    horizon = RecedingHorizon(first_iterations=3, iterations=2, mu_start=0.0)
    x = np.array([1.0, 0.0])
    first = horizon.replan(lq_problem(x, N), warm=np.zeros((N, 1)))
    later = horizon.replan(lq_problem(first.trajectory.xs[1], N - 1))
    assert (first.iterations, later.iterations) == (3, 2)
    assert first.status != "converged" and later.status != "converged"
    # the optimum was reached by the first step, and the later iterations kept it
    np.testing.assert_allclose(first.trajectory.w[0], riccati_gains()[0] @ x, rtol=1e-9)


def test_bad_use_is_refused():
    horizon = RecedingHorizon(first_iterations=1, iterations=1)
    with pytest.raises(ValueError, match="warm start"):
        horizon.replan(lq_problem(np.zeros(2), 1))
    horizon.replan(lq_problem(np.ones(2), 1), warm=np.zeros((1, 1)))
    with pytest.raises(ValueError, match="past the last"):
        horizon.replan(lq_problem(np.ones(2), 1))
    with pytest.raises(ValueError, match="iterations"):
        RecedingHorizon(first_iterations=0, iterations=1)
