"""Box-constrained differential dynamic programming (iLQR with Gauss-Newton costs).

The algorithm of Tassa, Mansard and Todorov, "Control-limited differential dynamic
programming" (ICRA 2014), for a problem of N control steps

    x_{l+1} = f(x_l, w_l),   J = sum_l c_l(x_{l+1}, w_l) + c_f(x_N),   lo <= w_l <= hi,

where the running cost of step l reads the state that step ends in. The caller gives
the problem through two functions (``DdpProblem``): a forward pass under a policy
(a plain rollout) and a linearisation of a trajectory (the control-step Jacobians
A_l, B_l and the cost's derivatives). Nothing here knows about engines or contact.

Each iteration: one linearisation; a backward pass whose Q_ww solve is the box-QP of
the paper (projected Newton: the clamped controls get no feedback); a line search on
plain rollouts over step sizes 1, 10^-1/2, ..., 10^-3, accepting the first whose decrease
is at least ARMIJO times the predicted one. The regularization mu (added to Q_ww)
follows the paper's schedule (section II-F: a growing factor on failure, a shrinking
one on success), lowered after a full step; an accepted step of SHORT_STEP or less
raises it by one factor, not compounded (the model was not trusted to its full step).
mu never exceeds MU_MAX; a failure at MU_MAX ends the solve as stalled.

Two ways to stop, told apart. Converged: the first-order condition of the box-constrained
problem holds, ``projected_gradient`` (from the linearisation of each accepted plan) at
most the gradient tolerance. Stalled: the cost stopped falling (WINDOW accepted
iterations together gained less than the cost tolerance, the model at MU_MIN predicts
less, or a failure at MU_MAX) while the gradient is not that small; whether a stall is
a success is the caller's to judge (``solvers/base.succeeded``: only after progress).
Controls are used as the caller scales them: give bounds of order one so that mu means
the same for every control.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

#: Step sizes of the line search, tried in order: 1 down to 1e-3 in seven.
STEP_SIZES = tuple(10 ** (-i / 2) for i in range(7))
#: Accept a step when (actual decrease) / (predicted decrease) exceeds this.
ARMIJO = 1e-4
#: An accepted step this short (or shorter) raises mu by one MU_FACTOR, not compounded,
#: to MU_MAX at most; the stall test spans WINDOW accepted iterations.
SHORT_STEP, WINDOW = 0.1, 5
#: The regularization mu added to Q_ww (in the caller's scaled controls): factor,
#: smallest, largest, start. The start matters on the paper's program: from mu = 1e-3 or
#: 1 the first full steps fling the arm to its torque limits and DDP ends in a local
#: minimum 8-10 times SNOPT's cost (MuJoCo, beta = 7); from 100 it ended below SNOPT's
#: cost in all six SCM and VSCM cases (docs/alternatives.md, "DDP").
MU_FACTOR, MU_MIN, MU_MAX, MU_START = 10.0, 1e-6, 1e10, 100.0


@dataclass
class Trajectory:
    """A forward pass: states xs (N+1, nx) in the caller's coordinates, controls
    w (N, nw), its cost (inf or NaN if it diverged) and whatever the caller needs
    again to linearise it (data)."""

    xs: np.ndarray
    w: np.ndarray
    cost: float
    data: object = None


@dataclass
class Linearization:
    """Derivatives along a trajectory, in tangent coordinates of size ndx.

    A (N, ndx, ndx) = dx_{l+1}/dx_l; B (N, ndx, nw) = dx_{l+1}/dw_l; the running cost
    c_l(y = x_{l+1}, w_l): cy (N, ndx), cw (N, nw), cyy (N, ndx, ndx), cyw (N, ndx, nw),
    cww (N, nw, nw); the final cost: cx (ndx,), cxx (ndx, ndx).
    """

    A: np.ndarray
    B: np.ndarray
    cy: np.ndarray
    cw: np.ndarray
    cyy: np.ndarray
    cyw: np.ndarray
    cww: np.ndarray
    cx: np.ndarray
    cxx: np.ndarray


@dataclass
class DdpProblem:
    """What the solver calls.

    forward(policy) -> Trajectory: simulates from the fixed start with
      w_l = policy(l, x_l) (a plain rollout, no derivatives);
    linearize(trajectory) -> Linearization: one derivative pass;
    difference(x, x_ref) -> (ndx,): x - x_ref in tangent coordinates;
    lo, hi (nw,): the control bounds.
    """

    forward: Callable
    linearize: Callable
    difference: Callable
    lo: np.ndarray
    hi: np.ndarray


@dataclass
class DdpResult:
    """The outcome: the last accepted trajectory and how the iterations ended.

    status: "converged" (the projected gradient at most the gradient tolerance),
    "stalled" (WINDOW accepted iterations together gained less than the cost tolerance,
    the model at MU_MIN predicts less, or a failure at MU_MAX: no step size accepted, or
    Q_ww + MU_MAX I not positive definite), "iteration_limit", "time_limit",
    "interrupted" or "numerical_error" (the start diverged). history: (rollouts so far,
    elapsed s, cost) per accepted iterate. gradient: the projected gradient of the
    reported trajectory, if it was linearised (else NaN).
    """

    trajectory: Trajectory
    status: str
    iterations: int = 0
    derivative_passes: int = 0
    rollouts: int = 0
    time_s: float = 0.0
    history: list = field(default_factory=list)
    # (iteration, mu, accepted step size or 0, cost after, predicted decrease at step 1,
    # the projected gradient before the step)
    log: list = field(default_factory=list)
    gradient: float = float("nan")
    # The feedback gains K (N, nw, ndx) of the backward pass whose step gave the reported
    # trajectory (None while no step was accepted): the policy w_l + K_l dx_l about it.
    gains: np.ndarray | None = None


def projected_gradient(lin: Linearization, w: np.ndarray, lo: np.ndarray,
                       hi: np.ndarray) -> float:
    """The first-order optimality measure of the box-constrained problem at controls w
    (N, nw): max over l, i of |P(w - grad J)_li - w_li|, P the projection onto
    lo <= w <= hi, grad J (N, nw) the exact gradient of J in the controls, by the
    adjoint recursion on lin (lambda_N = cx; per step g_l = B_l' (lambda_{l+1} + cy_l)
    + cw_l, lambda_l = A_l' (lambda_{l+1} + cy_l)). Zero exactly at a KKT point; on a
    free control it is |dJ/dw_li|, on one at its bound the part of the gradient that
    points into the box. In the caller's units: cost per unit of (scaled) control,
    capped by the box's width."""
    N = len(w)
    lam, grad = lin.cx, np.empty_like(w, dtype=float)
    for l in range(N - 1, -1, -1):
        vy = lam + lin.cy[l]
        grad[l] = lin.B[l].T @ vy + lin.cw[l]
        lam = lin.A[l].T @ vy
    return float(np.max(np.abs(np.clip(w - grad, lo, hi) - w), initial=0.0))


def box_qp(H: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray,
           x0: np.ndarray | None = None, *, iterations: int = 50, tol: float = 1e-9):
    """min 0.5 x'Hx + g'x subject to lo <= x <= hi, by projected Newton (Tassa 2014's
    box-QP: Newton steps on the free set, the clamped ones held). H (n, n) symmetric.

    Returns (x (n,), free (n,) bool: the controls not clamped at the solution,
    L: the Cholesky factor of H on the free set, or None if H is not positive definite
    there).
    """
    n = len(g)
    x = np.clip(np.zeros(n) if x0 is None else np.asarray(x0, dtype=float), lo, hi)
    free = np.ones(n, dtype=bool)
    L = None
    value = 0.5 * x @ H @ x + g @ x
    for _ in range(iterations):
        grad = g + H @ x
        clamped = ((x <= lo) & (grad > 0)) | ((x >= hi) & (grad < 0))
        free = ~clamped
        if not free.any():
            return x, free, np.zeros((0, 0))
        try:
            L = np.linalg.cholesky(H[np.ix_(free, free)])
        except np.linalg.LinAlgError:
            return x, free, None
        # Newton step on the free set, the clamped ones held.
        step = np.zeros(n)
        rhs = grad[free]
        step[free] = -np.linalg.solve(L.T, np.linalg.solve(L, rhs))
        if np.linalg.norm(step[free]) < tol * max(1.0, np.linalg.norm(x)):
            break
        # Backtracking along the projected step.
        t = 1.0
        while t > 1e-10:
            xn = np.clip(x + t * step, lo, hi)
            vn = 0.5 * xn @ H @ xn + g @ xn
            if vn < value:  # any decrease (the QP is convex; the step descends)
                break
            t *= 0.5
        else:
            break
        if value - vn < tol * max(1.0, abs(value)):
            x, value = xn, vn
            break
        x, value = xn, vn
    grad = g + H @ x
    free = ~(((x <= lo) & (grad > 0)) | ((x >= hi) & (grad < 0)))
    try:
        L = np.linalg.cholesky(H[np.ix_(free, free)]) if free.any() else np.zeros((0, 0))
    except np.linalg.LinAlgError:
        L = None
    return x, free, L


def backward_pass(lin: Linearization, w: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                  mu: float, k_prev: np.ndarray | None = None):
    """Feedforward k (N, nw), gains K (N, nw, ndx) and the predicted decrease terms
    (dV1, dV2) with J(alpha) - J ~ alpha dV1 + alpha^2 dV2; None if Q_ww + mu I is
    not positive definite on a free set (the caller raises mu)."""
    N, ndx, nw = lin.B.shape
    k = np.zeros((N, nw))
    K = np.zeros((N, nw, ndx))
    Vx, Vxx = lin.cx.copy(), lin.cxx.copy()
    dV1 = dV2 = 0.0
    for l in range(N - 1, -1, -1):
        A, B = lin.A[l], lin.B[l]
        Vy = Vx + lin.cy[l]
        Vyy = Vxx + lin.cyy[l]
        Qx = A.T @ Vy
        Qw = B.T @ Vy + lin.cw[l]
        VB = Vyy @ B
        Qxx = A.T @ Vyy @ A
        Qww = B.T @ VB + B.T @ lin.cyw[l] + lin.cyw[l].T @ B + lin.cww[l]
        Qwx = VB.T @ A + lin.cyw[l].T @ A
        Qww = 0.5 * (Qww + Qww.T)
        H = Qww + mu * np.eye(nw)
        kl, free, L = box_qp(H, Qw, lo - w[l], hi - w[l],
                             None if k_prev is None else k_prev[l])
        if L is None:
            return None
        if free.any():
            Kf = -np.linalg.solve(L.T, np.linalg.solve(L, Qwx[free]))
            K[l][free] = Kf
        k[l] = kl
        Kl = K[l]
        dV1 += kl @ Qw
        dV2 += 0.5 * kl @ Qww @ kl
        Vx = Qx + Kl.T @ Qww @ kl + Kl.T @ Qw + Qwx.T @ kl
        Vxx = Qxx + Kl.T @ Qww @ Kl + Kl.T @ Qwx + Qwx.T @ Kl
        Vxx = 0.5 * (Vxx + Vxx.T)
    return k, K, dV1, dV2


def solve(problem: DdpProblem, w0: np.ndarray, *, max_iterations: int,
          cost_tolerance: float, gradient_tolerance: float, time_limit_s: float = 0.0,
          progress=None, mu_start: float = MU_START) -> DdpResult:
    """Runs DDP from the controls w0 (N, nw) (clipped into the bounds).

    max_iterations: backward passes at most; gradient_tolerance: stop ("converged") once
    ``projected_gradient`` of the current trajectory is at most this (cost per unit of
    scaled control); cost_tolerance: stop ("stalled") once WINDOW accepted steps lower
    the cost by less than this fraction of max(cost, 1), or the model at MU_MIN predicts
    less; time_limit_s: stop after this wall-clock [s] (0: none); progress(rollouts,
    elapsed_s, cost, best_cost) is called after every rollout; mu_start: the first
    regularization (MU_START unless a caller warm-starts it, in [0, MU_MAX]). Ctrl-C ends it with
    status "interrupted" and the last accepted trajectory (the start's once its rollout
    has ended); within the first rollout, with no plan yet, it propagates.
    """
    t0 = time.perf_counter()
    lo, hi = np.asarray(problem.lo, float), np.asarray(problem.hi, float)
    if not 0.0 <= mu_start <= MU_MAX:
        raise ValueError(f"mu_start must be in [0, {MU_MAX:g}], got {mu_start!r}")
    out = DdpResult(trajectory=None, status="numerical_error")

    def forward(policy):
        traj = problem.forward(policy)
        out.rollouts += 1
        if out.rollouts == 1 and np.isfinite(traj.cost):  # the start: the plan until a step
            out.trajectory = traj
            out.history.append((out.rollouts, time.perf_counter() - t0, traj.cost))
        if progress is not None:
            best = min(out.trajectory.cost if out.trajectory is not None else traj.cost,
                       traj.cost)
            progress(out.rollouts, time.perf_counter() - t0, traj.cost, best)
        return traj

    w0 = np.clip(np.asarray(w0, dtype=float), lo, hi)
    try:
        forward(lambda l, x: w0[l])
        if out.trajectory is not None:
            out.status = "iteration_limit"
            _iterate(problem, forward, out, t0, mu_start, max_iterations=max_iterations,
                     cost_tolerance=cost_tolerance, gradient_tolerance=gradient_tolerance,
                     time_limit_s=time_limit_s)
    except KeyboardInterrupt:
        if out.trajectory is None:  # within the first rollout: no plan to keep
            raise
        out.status = "interrupted"
    out.time_s = time.perf_counter() - t0
    return out


def _iterate(problem: DdpProblem, forward, out: DdpResult, t0: float, mu_start: float, *,
             max_iterations: int, cost_tolerance: float, gradient_tolerance: float,
             time_limit_s: float) -> None:
    """The iterations from out.trajectory (``solve``'s arguments); each accepted step
    updates out, and out.status is set when they stop before max_iterations."""
    lo, hi = np.asarray(problem.lo, float), np.asarray(problem.hi, float)
    traj, lin, k = out.trajectory, None, None
    mu, factor = mu_start, 1.0

    def linearize(traj):  # every linearisation checks the first-order condition
        lin = problem.linearize(traj)
        out.derivative_passes += 1
        out.gradient = projected_gradient(lin, traj.w, lo, hi)
        return lin

    while out.iterations < max_iterations:
        if time_limit_s > 0 and time.perf_counter() - t0 > time_limit_s:
            out.status = "time_limit"
            return
        if lin is None:
            lin = linearize(traj)
            if out.gradient <= gradient_tolerance:
                out.status = "converged"
                return
        out.iterations += 1
        scale = cost_tolerance * max(abs(traj.cost), 1.0)
        bp = backward_pass(lin, traj.w, lo, hi, mu, k)
        accepted = None
        if bp is None:  # not positive definite: more regularization, same point
            out.log.append((out.iterations, mu, 0.0, traj.cost, float("nan"), out.gradient))
        else:
            k, K, dV1, dV2 = bp
            if mu <= MU_MIN and -(dV1 + dV2) < scale:  # the least regularized model: no gain
                out.log.append((out.iterations, mu, 0.0, traj.cost, -(dV1 + dV2), out.gradient))
                out.status = "stalled"
                return
            accepted, alpha = _line_search(problem.difference, forward, traj, k, K,
                                           dV1, dV2, lo, hi)
            out.log.append((out.iterations, mu, alpha, (accepted or traj).cost,
                            -(dV1 + dV2), out.gradient))
        if accepted is None:  # a failure: either case above
            if mu >= MU_MAX:  # at the largest regularization
                out.status = "stalled"
                return
            mu, factor = _increase(mu, factor)
            continue
        traj, lin = accepted, None
        out.trajectory, out.gradient, out.gains = traj, float("nan"), K  # not linearised yet
        out.history.append((out.rollouts, time.perf_counter() - t0, traj.cost))
        mu, factor = _after_step(mu, factor, alpha)
        past = [c for (_, _, c) in out.history[-WINDOW - 1:]]
        if len(out.history) > WINDOW and past[0] - past[-1] < scale:
            # The last WINDOW accepted iterations together gained less than the
            # tolerance: the gradient at the plan says whether that is a minimum.
            linearize(traj)
            out.status = "converged" if out.gradient <= gradient_tolerance else "stalled"
            return


def _line_search(difference, forward, traj, k, K, dV1, dV2, lo, hi):
    """The first of STEP_SIZES whose rollout under the policy w_l + alpha k_l + K_l dx_l
    lowers the cost by ARMIJO of the predicted decrease: (trajectory, alpha), or
    (None, 0.0) if none does."""
    w_ref, xs_ref = traj.w, traj.xs
    for alpha in STEP_SIZES:
        def policy(l, x):
            return np.clip(w_ref[l] + alpha * k[l] + K[l] @ difference(x, xs_ref[l]), lo, hi)

        cand = forward(policy)
        predicted = -(alpha * dV1 + alpha ** 2 * dV2)
        if np.isfinite(cand.cost) and cand.cost < traj.cost and (
                predicted <= 0 or (traj.cost - cand.cost) > ARMIJO * predicted):
            return cand, alpha
    return None, 0.0


def _increase(mu: float, factor: float) -> tuple[float, float]:
    """A failure (Q_ww + mu I not positive definite, or no step size accepted): the
    factor grows while failures follow each other (Tassa's delta); mu stops at MU_MAX,
    where the next failure ends the solve as stalled."""
    factor = max(MU_FACTOR, factor * MU_FACTOR)
    return min(MU_MAX, max(MU_MIN, mu * factor)), factor


def _after_step(mu: float, factor: float, alpha: float) -> tuple[float, float]:
    """An accepted step of size alpha. A full step: the model held, lower mu (the
    factor shrinks while full steps follow each other, Tassa's schedule). A step of
    SHORT_STEP or less: the model was not trusted to its full step, so mu rises by
    one MU_FACTOR, to MU_MAX at most; an intermediate one keeps mu. Either resets the
    factor: only consecutive failures compound it. (Raising mu on a short step as a
    failure does, compounding, took mu from 100 to ~1e11 on Drake VSCM beta 6: gradient
    steps too small to progress, which the stopping rule took for convergence. Not
    raising it at all left MuJoCo VSCM beta 6 at 0.053 against 0.016 with the
    compounding rise.)"""
    if alpha == STEP_SIZES[0]:
        factor = min(factor / MU_FACTOR, 1.0 / MU_FACTOR)
        return (mu * factor if mu * factor > MU_MIN else MU_MIN), factor
    if alpha <= SHORT_STEP:
        return min(MU_MAX, max(MU_MIN, mu * MU_FACTOR)), 1.0
    return mu, 1.0
