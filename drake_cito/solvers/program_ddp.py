"""DDP on the paper's program (``program.Problem``): its dynamics, cost and bounds.

The controls of control step l are w_l = (u_l / tau_max, k_l / k_max) (VSCM) or
u_l / tau_max (SCM), so that every bound is -1 ... 1 or 0 ... 1. The cost is
program.py's, term for term:

    c_l = (t_c / N) (w3 ||v_WE(x_{l+1})||^2 + w4 Gamma(phi(x_{l+1}), p_l)^2)
    c_f = w1 ||(p_WO(x_N) - p_goal) / ||p_err,0|| ||^2 + w2 ||rpy_WO(x_N)||^2

with Gauss-Newton Hessians (the squared residuals' Jacobians, no second derivatives
of the dynamics or the observations). A forward pass is a plain rollout; the
derivative pass is ``rollout.linearize_control_steps`` (the pool's workers on it).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from drake_cito.rollout import linearize_control_steps
from drake_cito.solvers import ddp
from drake_cito.solvers.base import Solution, check_solver_takes, succeeded
from drake_cito.task import TORQUE_LIMITS_NM


def state_difference(engine):
    """x - x_ref in the engine's tangent coordinates (ndx), as its Jacobians use them."""
    if engine.ndx == engine.nx:  # Drake: the state itself (the quaternion's 4 numbers)
        return lambda x, x_ref: x - x_ref
    import mujoco  # MuJoCo: positions on the manifold (the free joint's quaternion)

    model, nq = engine.model, engine.model.nq
    dq = np.zeros(engine.model.nv)

    def diff(x, x_ref):
        mujoco.mj_differentiatePos(model, dq, 1.0, x_ref[:nq], x[:nq])
        return np.concatenate([dq, x[nq:] - x_ref[nq:]])

    return diff


class ProgramDdp:
    """The Problem's program as a ``ddp.DdpProblem``, from x0 (default: the engine's
    initial state). Counts rollouts and their time into problem.stats and calls
    problem.progress like Problem.evaluate does."""

    def __init__(self, problem, *, x0: np.ndarray | None = None):
        self.problem = problem
        self.engine, self.contact = problem.engine, problem.contact
        self.N, self.m = problem.N, problem.spc
        self.x0 = (problem.engine.initial_state() if x0 is None
                   else np.array(x0, dtype=float))
        self.has_p = self.contact.has_parameter
        scale = list(TORQUE_LIMITS_NM)
        lo, hi = [-1.0] * 7, [1.0] * 7
        if self.has_p:
            p_lo, p_hi = self.contact.parameter_bounds()
            scale.append(p_hi)
            lo.append(p_lo / p_hi)
            hi.append(1.0)
        self.scale = np.asarray(scale, dtype=float)
        self.a = problem.task.control_period_s / self.N
        self.ddp_problem = ddp.DdpProblem(forward=self.forward, linearize=self.linearize,
                                          difference=state_difference(self.engine),
                                          lo=np.array(lo), hi=np.array(hi))

    # -- conversions ---------------------------------------------------------------

    def controls(self, w: np.ndarray):
        """(u (N, 7) N m, p (N,) or None) of scaled controls w (N, nw)."""
        v = np.asarray(w) * self.scale
        return v[:, :7], (v[:, 7] if self.has_p else None)

    def scaled(self, u: np.ndarray, p: np.ndarray | None) -> np.ndarray:
        """Scaled controls w (N, nw) of u (N, 7) [N m] and p (N,)."""
        v = u if not self.has_p else np.column_stack([u, p])
        return np.asarray(v, dtype=float) / self.scale

    # -- the two passes --------------------------------------------------------------

    def forward(self, policy) -> ddp.Trajectory:
        """A plain rollout with w_l = policy(l, x_l); the cost as program.py's."""
        t0 = time.perf_counter()
        eng, contact, N, m = self.engine, self.contact, self.N, self.m
        eng.reset()
        x = self.x0.copy()
        states = np.empty((N * m + 1, len(x)))
        states[0] = x
        W = np.empty((N, len(self.scale)))
        run_cost, k, obs = 0.0, 0, None
        w = self.problem.w
        for l in range(N):
            W[l] = policy(l, x)
            v = W[l] * self.scale
            u, pl = v[:7], (v[7] if self.has_p else 0.0)
            states[k + 1:k + m + 1] = eng.steps(
                x, u, lambda ph, _p=pl: contact.gamma(ph, _p)[0], m)
            k += m
            x = states[k]
            if not np.all(np.isfinite(x)):
                self._count(t0, np.nan)
                return ddp.Trajectory(xs=states[::m], w=W, cost=np.nan)
            obs = eng.observe(x)
            g = contact.gamma(obs.phi, pl)[0]
            run_cost += w.w3 * float(obs.v_WE @ obs.v_WE) + w.w4 * g * g
        e = (obs.p_WO - self.problem.p_goal) / self.problem.p0_norm
        cost = float(w.w1 * e @ e + w.w2 * obs.rpy_WO @ obs.rpy_WO + self.a * run_cost)
        self._count(t0, cost)
        return ddp.Trajectory(xs=states[::m], w=W, cost=cost, data=states)

    def linearize(self, traj: ddp.Trajectory) -> ddp.Linearization:
        """One derivative pass along traj: control-step Jacobians and cost derivatives in
        the scaled controls."""
        t0 = time.perf_counter()
        u, p = self.controls(traj.w)
        lin = linearize_control_steps(self.engine, self.contact, traj.data, u, p,
                                      steps_per_control=self.m, pool=self.problem.pool)
        N, ndx, nw = self.N, self.engine.ndx, len(self.scale)
        w, a, S = self.problem.w, self.a, self.scale
        out = ddp.Linearization(
            A=lin.A, B=lin.B * S, cy=np.zeros((N, ndx)), cw=np.zeros((N, nw)),
            cyy=np.zeros((N, ndx, ndx)), cyw=np.zeros((N, ndx, nw)),
            cww=np.zeros((N, nw, nw)), cx=None, cxx=None)
        for l, obs in enumerate(lin.observations):
            pl = p[l] if self.has_p else 0.0
            g = self.contact.gamma(obs.phi, pl)[0]
            gy = lin.dgamma_dphi[l] * obs.phi_x           # d gamma_l / d x_{l+1}
            Jv = obs.v_WE_x
            out.cy[l] = 2 * a * (w.w3 * Jv.T @ obs.v_WE + w.w4 * g * gy)
            out.cyy[l] = 2 * a * (w.w3 * Jv.T @ Jv + w.w4 * np.outer(gy, gy))
            if self.has_p:
                gp = lin.dgamma_dp[l] * S[7]               # d gamma_l / d w_l[7]
                out.cw[l, 7] = 2 * a * w.w4 * g * gp
                out.cww[l, 7, 7] = 2 * a * w.w4 * gp * gp
                out.cyw[l, :, 7] = 2 * a * w.w4 * gy * gp
        obs = lin.observations[-1]
        Jp = obs.p_WO_x / self.problem.p0_norm
        e = (obs.p_WO - self.problem.p_goal) / self.problem.p0_norm
        Jr = obs.rpy_WO_x
        out.cx = 2 * w.w1 * Jp.T @ e + 2 * w.w2 * Jr.T @ obs.rpy_WO
        out.cxx = 2 * w.w1 * Jp.T @ Jp + 2 * w.w2 * Jr.T @ Jr
        self.problem.stats.rollout_time_s += time.perf_counter() - t0
        return out

    def _count(self, t0: float, cost: float) -> None:
        st = self.problem.stats
        st.rollout_time_s += time.perf_counter() - t0
        st.evaluations += 1
        if not np.isfinite(cost):
            st.unstable_rollouts += 1
        st.history.append((st.evaluations, time.perf_counter() - self.problem._t0, cost, 0.0))


def solve_ddp(problem, *, log_file=None):
    """Solves the Problem by DDP from its initial guess; a Solution like SNOPT's.

    The reported evaluation is Problem.evaluate of the last accepted plan without
    derivatives (a plain rollout: the metrics and the files downstream are computed as
    for SNOPT, and no gradient is needed); the iterations' rollouts are problem.stats'
    evaluations, their costs its history.
    """
    check_solver_takes("ddp", problem.contact.name)
    cfg = problem.settings.solver
    t0 = time.perf_counter()
    adapter = ProgramDdp(problem)
    u0, p0, _ = problem.split(problem.initial_guess)
    progress = None
    if problem.progress is not None:
        def progress(n, elapsed, cost, best):
            problem.progress(problem.stats.evaluations, elapsed, cost, 0.0, best)
    res = ddp.solve(adapter.ddp_problem, adapter.scaled(u0, p0),
                    max_iterations=cfg.max_iterations,
                    cost_tolerance=cfg.ddp.cost_tolerance, time_limit_s=cfg.time_limit_s,
                    progress=progress)
    # The plan's metrics need no gradient: a plain rollout (the forward pass' states).
    if res.trajectory is None:  # the initial guess diverged
        ev = problem.evaluate(problem.initial_guess, derivatives=False)
    else:
        u, p = adapter.controls(res.trajectory.w)
        ev = problem.evaluate(np.concatenate([u.ravel()] + ([p] if p is not None else [])),
                              derivatives=False)
    elapsed = time.perf_counter() - t0
    status = res.status if np.isfinite(ev.cost) else "numerical_error"
    message = (f"DDP {status}: {res.iterations} iterations, {res.derivative_passes} "
               f"derivative passes, {res.rollouts} plain rollouts")
    if log_file is not None:
        # Written beside the log and renamed into place, as solve.py does SNOPT's.
        log_file = Path(log_file)
        tmp = log_file.with_name(f".{log_file.name}.tmp")
        tmp.write_text("\n".join([message, *_log_lines(res)]) + "\n")
        tmp.replace(log_file)
    return Solution(solver="ddp", status=status, solver_code=None, solver_message=message,
                    # as SNOPT's: converged, or stalled after real progress from the start
                    success=succeeded(status, cost=ev.cost, violation=ev.violation,
                                      initial_cost=problem.stats.history[0][2],
                                      tolerance=cfg.feasibility_tolerance),
                    solve_time_s=elapsed, iterations=res.iterations, evaluation=ev,
                    derivative_passes=res.derivative_passes, plain_rollouts=res.rollouts + 1)


def _log_lines(res) -> list[str]:
    """The iterations as text: regularization, step size (0: none accepted), cost."""
    return ["iteration  mu          step      cost             predicted decrease"] + [
        f"{i:9d}  {mu:.3e}  {a:8.5f}  {c:15.9g}  {d:.4g}" for i, mu, a, c, d in res.log]
