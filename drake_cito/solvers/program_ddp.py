"""DDP on the paper's program (``program.Problem``): its dynamics, cost and bounds.

The controls of control step l are w_l = (u_l / tau_max, k_l / k_max) (VSCM) or
u_l / tau_max (SCM), so that every bound is -1 ... 1 or 0 ... 1. The cost is the
program's, the task cost of ``cost.py`` (its values, gradients and Gauss-Newton
Hessians: the squared residuals' Jacobians, no second derivatives of the dynamics or
the observations):

    c_l = (t_c / N) (w3 ||v_WE(x_{l+1})||^2 + w4 Gamma(phi(x_{l+1}), p_l)^2)
    c_f = w1 ||(p_WO(x_N) - p_goal) / s||^2 + w2 ||e(rpy_WO(x_N))||^2

with e the cube's orientation residual (``Task.orientation_residual_rpy``, d e / d rpy_WO = I).
A forward pass is a plain rollout; the derivative pass is
``rollout.linearize_control_steps`` (the pool's workers on it).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from drake_cito.interrupts import interrupts_deferred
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
    initial state); stride: the engine's steps each linearisation of the derivative pass
    stands for (``rollout.linearize_steps``; 1, exact, for the solvers). Counts rollouts
    and their time into problem.stats and calls problem.progress like Problem.evaluate
    does."""

    def __init__(self, problem, *, x0: np.ndarray | None = None, stride: int = 1):
        self.problem = problem
        self.engine, self.contact = problem.engine, problem.contact
        self.N, self.m = problem.N, problem.spc
        self.stride = stride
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
        """A plain rollout with w_l = policy(l, x_l); its cost the program's
        (``cost.TaskCost``)."""
        t0 = time.perf_counter()
        eng, contact, N, m = self.engine, self.contact, self.N, self.m
        eng.reset()
        x = self.x0.copy()
        states = np.empty((N * m + 1, len(x)))
        states[0] = x
        W = np.empty((N, len(self.scale)))
        V, G = np.empty((N, 3)), np.empty(N)  # v_WE and gamma at each step's end
        k, obs = 0, None
        warm = []  # the engine's warm start at each control step's start
        for l in range(N):
            W[l] = policy(l, x)
            v = W[l] * self.scale
            u, pl = v[:7], (v[7] if self.has_p else 0.0)
            warm.append(eng.warm_start())
            states[k + 1:k + m + 1] = eng.steps(
                x, u, lambda ph, _p=pl: contact.gamma(ph, _p)[0], m)
            k += m
            x = states[k]
            if not np.all(np.isfinite(x)):
                self._count(t0, np.nan)
                return ddp.Trajectory(xs=states[::m], w=W, cost=np.nan)
            obs = eng.observe(x)
            V[l], G[l] = obs.v_WE, contact.gamma(obs.phi, pl)[0]
        c = self.problem.task_cost
        cost = c.terminal(obs.p_WO, obs.rpy_WO) + c.running(V, G)
        self._count(t0, cost)
        return ddp.Trajectory(xs=states[::m], w=W, cost=cost, data=(states, warm))

    def linearize(self, traj: ddp.Trajectory) -> ddp.Linearization:
        """One derivative pass along traj: control-step Jacobians and cost derivatives in
        the scaled controls."""
        t0 = time.perf_counter()
        u, p = self.controls(traj.w)
        states, warm = traj.data
        lin = linearize_control_steps(self.engine, self.contact, states, u, p,
                                      warm_starts=warm, steps_per_control=self.m,
                                      pool=self.problem.pool, stride=self.stride)
        N, ndx, nw = self.N, self.engine.ndx, len(self.scale)
        out = ddp.Linearization(
            A=lin.A, B=lin.B * self.scale, cy=np.zeros((N, ndx)), cw=np.zeros((N, nw)),
            cyy=np.zeros((N, ndx, ndx)), cyw=np.zeros((N, ndx, nw)),
            cww=np.zeros((N, nw, nw)), cx=None, cxx=None)
        for l, obs in enumerate(lin.observations):
            self._running_derivatives(out, l, obs, lin, p)
        c, obs = self.problem.task_cost, lin.observations[-1]
        out.cx = c.terminal_gradient(obs.p_WO, obs.rpy_WO, obs.p_WO_x, obs.rpy_WO_x)
        out.cxx = c.terminal_hessian(obs.p_WO_x, obs.rpy_WO_x)
        self.problem.stats.rollout_time_s += time.perf_counter() - t0
        return out

    def _running_derivatives(self, out: ddp.Linearization, l: int, obs, lin, p) -> None:
        """Step l's running cost derivatives into out: in y = x_{l+1} (cy, cyy) and, with
        a parameter, in w_l[7] (cw, cyw, cww), from the task cost's derivatives in
        (y, w_l[7]) (``cost.TaskCost``; gamma_l depends on both, v_WE on y alone)."""
        ndx, c = self.engine.ndx, self.problem.task_cost
        n = ndx + 1 if self.has_p else ndx
        dv, dg = np.zeros((1, 3, n)), np.zeros((1, n))
        dv[0, :, :ndx] = obs.v_WE_x
        dg[0, :ndx] = lin.dgamma_dphi[l] * obs.phi_x           # d gamma_l / d x_{l+1}
        if self.has_p:
            dg[0, ndx] = lin.dgamma_dp[l] * self.scale[7]      # d gamma_l / d w_l[7]
        g = np.array([self.contact.gamma(obs.phi, p[l] if self.has_p else 0.0)[0]])
        grad = c.running_gradient(obs.v_WE[None], dv, g, dg)
        hess = c.running_hessian(dv, dg)
        out.cy[l], out.cyy[l] = grad[:ndx], hess[:ndx, :ndx]
        if self.has_p:
            out.cw[l, 7], out.cyw[l, :, 7], out.cww[l, 7, 7] = (
                grad[ndx], hess[:ndx, ndx], hess[ndx, ndx])

    def _count(self, t0: float, cost: float) -> None:
        st = self.problem.stats
        st.rollout_time_s += time.perf_counter() - t0
        st.evaluations += 1
        if not np.isfinite(cost):
            st.unstable_rollouts += 1
        st.history.append((st.evaluations, time.perf_counter() - self.problem._t0, cost, 0.0))


def solve_ddp(problem, *, log_file=None):
    """Solves the Problem by DDP from its initial guess; a Solution like SNOPT's.

    Converged: the projected gradient (``ddp.projected_gradient``, in the scaled controls)
    at most solver.optimality_tolerance; stalled: the cost stopped falling first
    (solver.ddp.cost_tolerance), a success only after progress (``succeeded``). The
    reported evaluation is Problem.evaluate of the last accepted plan without
    derivatives (a plain rollout: the metrics and the files downstream are computed as
    for SNOPT, and no gradient is needed); the iterations' rollouts are problem.stats'
    evaluations, their costs its history. Ctrl-C during the first rollout (no plan yet)
    propagates; during the iterations it ends them with the last accepted plan; from
    then on a Ctrl-C is noted while that plan is evaluated and the log written, and the
    status is "interrupted" (as solve.py's for SNOPT and Ipopt); a second one abandons it.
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
                    cost_tolerance=cfg.ddp.cost_tolerance,
                    gradient_tolerance=cfg.optimality_tolerance,
                    time_limit_s=cfg.time_limit_s, progress=progress)
    with interrupts_deferred("finishing the solve") as noted:
        ev = _report(problem, adapter, res)
        status = res.status if np.isfinite(ev.cost) else "numerical_error"
        if noted["n"]:
            status = "interrupted"
        message = (f"DDP {status}: {res.iterations} iterations, {res.derivative_passes} "
                   f"derivative passes, {res.rollouts} plain rollouts, projected gradient "
                   f"{res.gradient:.3g} (tolerance {cfg.optimality_tolerance:g})")
        if log_file is not None:
            # Written beside the log and renamed into place, as solve.py does SNOPT's.
            log_file = Path(log_file)
            tmp = log_file.with_name(f".{log_file.name}.tmp")
            tmp.write_text("\n".join([message, *_log_lines(res)]) + "\n")
            tmp.replace(log_file)
    elapsed = time.perf_counter() - t0
    return Solution(solver="ddp", status=status, solver_code=None, solver_message=message,
                    # as SNOPT's: converged, or stalled after real progress from the start
                    success=succeeded(status, cost=ev.cost, violation=ev.violation,
                                      initial_cost=problem.stats.history[0][2],
                                      tolerance=cfg.feasibility_tolerance),
                    solve_time_s=elapsed, iterations=res.iterations, evaluation=ev,
                    derivative_passes=res.derivative_passes, plain_rollouts=res.rollouts + 1)


def stopping_rule(cfg) -> str:
    """How a DDP solve with the SolverSettings cfg stops, in words, from the values the
    solve uses (for a benchmark's reader)."""
    return (f"ddp: converged when the projected gradient (controls scaled by their bounds) "
            f"is at most {cfg.optimality_tolerance:g}; stalled when {ddp.WINDOW} accepted "
            f"iterations together gain less than {cfg.ddp.cost_tolerance:g} x max(cost, 1), "
            f"when the model at mu = {ddp.MU_MIN:g} predicts less, or when no step is "
            f"accepted at mu = {ddp.MU_MAX:g}; max_iterations ({cfg.max_iterations}) counts "
            f"backward passes, each after at most one derivative pass and with up to "
            f"{len(ddp.STEP_SIZES)} plain rollouts; mu starts at {ddp.MU_START:g}, chosen on "
            f"the paper's cases")


def _report(problem, adapter: ProgramDdp, res: ddp.DdpResult):
    """Problem.evaluate of the plan to report, a plain rollout (its metrics need no
    gradient): the last accepted trajectory's controls, or the initial guess if the
    start diverged."""
    if res.trajectory is None:
        return problem.evaluate(problem.initial_guess, derivatives=False)
    u, p = adapter.controls(res.trajectory.w)
    return problem.evaluate(np.concatenate([u.ravel()] + ([p] if p is not None else [])),
                            derivatives=False)


def _log_lines(res) -> list[str]:
    """The iterations as text: regularization, step size (0: none accepted), cost after,
    the model's predicted decrease and the projected gradient before the step."""
    return ["iteration  mu          step      cost             predicted decrease  "
            "projected gradient"] + [
        f"{i:9d}  {mu:.3e}  {a:8.5f}  {c:15.9g}  {d:<18.4g}  {g:.4g}"
        for i, mu, a, c, d, g in res.log]
