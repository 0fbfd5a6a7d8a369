"""The paper's programs (Section II-D) as Drake MathematicalPrograms, single shooting.

Decision variables: u (N x 7, within the torque limits); VSCM: k_l in
[0, k_max]; CCCM: gamma_l in [0, gamma_max] and slacks s_l >= 0 with
phi_l >= 0 and phi_l gamma_l <= s_l. The cost, one binding over all of them:

    c_f = w1 ||p_err / s||^2 + w2 ||theta_err||^2
    c_i = (t_c / N) sum_l (w3 ||xdot_l||^2 + w4 gamma_l^2)
    c_s = w5 sum_l s_l^2                                   (CCCM only)

p_err is the cube centre's error at t = 1 s, s = Task.position_scale_m(), theta_err
its orientation residual (``Task.orientation_residual_rpy``), xdot_l the end-effector candidate's
velocity: c_f and c_i are the task cost of ``cost.py``, c_s the program's own.
Costs and constraints read one cached rollout per decision vector; gradients
are the rollout's forward sensitivities, never finite differences of it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.solvers import MathematicalProgram

from drake_cito.contact import make_contact_model
from drake_cito.cost import TaskCost
from drake_cito.engines.base import Engine
from drake_cito.rollout import Rollout, num_decision_variables, rollout
from drake_cito.settings import Settings
from drake_cito.task import TORQUE_LIMITS_NM, Task

#: Real progress: the cost is at most this fraction of the initial guess's. The stall rule
#: waits four windows until then (``Problem.check_stall``), and a stall counts as a
#: success only after it (``solvers/base.succeeded``).
PROGRESS_FRACTION = 0.5


class StopSolve(Exception):
    """Raised from a callback to end the solve early (stall or interrupt)."""


@dataclass
class Evaluation:
    """One decision vector x = (z, s), its rollout, cost and constraint violation."""

    x: np.ndarray
    rollout: Rollout
    cost: float
    grad: np.ndarray | None  # d cost / d x (None: evaluated without derivatives)
    violation: float      # max violation of the CCCM constraints (0 otherwise)


@dataclass
class Stats:
    """What the solve cost: evaluations and where the time went."""

    evaluations: int = 0
    rollout_time_s: float = 0.0
    # rollouts that diverged (non-finite state or an engine's instability warning)
    unstable_rollouts: int = 0
    # (evaluation, elapsed s, cost, violation) per evaluation
    history: list = field(default_factory=list)


class Problem:
    """The program of one task on one engine."""

    def __init__(self, task: Task, settings: Settings, engine: Engine, *, progress=None,
                 initial_guess: np.ndarray | None = None, pool=None):
        """initial_guess: a decision vector to start from (a warm start), shape
        (7 N + N_p + N_s,); default: u = 0 and the contact model's initial p, s = 0.
        pool: a RolloutPool that linearises the steps of each sensitivity pass."""
        self.task, self.settings, self.engine = task, settings, engine
        self.contact = make_contact_model(task)
        self.pool = pool
        self.N = task.num_control_steps
        self.spc = settings.steps_per_control(task.control_period_s)
        self.nz = num_decision_variables(self.contact, self.N)
        self.ns = self.N if self.contact.complementarity else 0
        self.w = task.weights()
        self.task_cost = TaskCost(task)
        self.p_goal = self.task_cost.goal
        self.stats = Stats()
        self.progress = progress
        self.best: Evaluation | None = None
        self._cache: Evaluation | None = None
        self._t0 = time.perf_counter()
        self.prog = MathematicalProgram()
        self._build()
        if initial_guess is not None:
            guess = np.asarray(initial_guess, dtype=float)
            if guess.shape != self.initial_guess.shape:
                raise ValueError(f"initial_guess must have shape {self.initial_guess.shape}, "
                                 f"got {guess.shape}")
            self.initial_guess = guess.copy()
            self.prog.SetInitialGuess(self.variables, self.initial_guess)

    def _build(self):
        N, prog = self.N, self.prog
        self.u = prog.NewContinuousVariables(N, 7, "u")
        lim = np.tile(TORQUE_LIMITS_NM, (N, 1)).ravel()
        prog.AddBoundingBoxConstraint(-lim, lim, self.u.ravel())
        variables, guess = [self.u.ravel()], [np.zeros(7 * N)]
        if self.contact.has_parameter:
            self.p = prog.NewContinuousVariables(N, "k" if self.contact.name == "vscm" else "gamma")
            prog.AddBoundingBoxConstraint(*self.contact.parameter_bounds(), self.p)
            variables.append(self.p)
            guess.append(np.full(N, self.contact.parameter_initial()))
        if self.ns:
            self.s = prog.NewContinuousVariables(N, "s")
            prog.AddBoundingBoxConstraint(0.0, np.inf, self.s)
            variables.append(self.s)
            guess.append(np.zeros(N))
        self.variables = np.concatenate(variables)
        self.initial_guess = np.concatenate(guess)
        if self.settings.solver.scale_variables:
            for j in range(7):
                for var in self.u[:, j]:
                    prog.SetVariableScaling(var, float(TORQUE_LIMITS_NM[j]))
            if self.contact.has_parameter:
                hi = float(self.contact.parameter_bounds()[1])
                for var in self.p:
                    prog.SetVariableScaling(var, hi)
        prog.AddCost(self._cost, self.variables)
        if self.ns:
            lo = np.concatenate([np.zeros(N), np.full(N, -np.inf)])
            hi = np.concatenate([np.full(N, np.inf), np.zeros(N)])
            prog.AddConstraint(self._complementarity, lo, hi, self.variables)
        prog.SetInitialGuess(self.variables, self.initial_guess)

    # -- evaluation -------------------------------------------------------------

    def split(self, x: np.ndarray):
        """(u (N, 7), p (N,) or None, s (N,) or empty) from a decision vector."""
        N = self.N
        u = x[:7 * N].reshape(N, 7)
        p = x[7 * N:self.nz] if self.contact.has_parameter else None
        return u, p, x[self.nz:]

    def evaluate(self, x: np.ndarray, *, derivatives: bool = True) -> Evaluation:
        """Rolls out x once; later calls with the same x reuse the result.

        derivatives: False for a plain rollout (grad None), for a solver that needs the
        plan's metrics and not its gradient (DDP's last iterate): the same states and
        outputs as with derivatives, without the derivative pass."""
        x = np.asarray(x, dtype=float)
        if (self._cache is not None and np.array_equal(self._cache.x, x)
                and (self._cache.grad is not None or not derivatives)):
            return self._cache
        u, p, s = self.split(x)
        t0 = time.perf_counter()
        r = rollout(self.engine, self.contact, u, p, steps_per_control=self.spc,
                    derivatives=derivatives, pool=self.pool if derivatives else None)
        self.stats.rollout_time_s += time.perf_counter() - t0
        if not r.finite:
            self.stats.unstable_rollouts += 1
        if derivatives:
            cost, grad = self._cost_and_gradient(r, s)
        else:
            cost, grad = self._cost_only(r, s), None
        violation = 0.0
        if self.ns and r.finite:
            violation = float(max(0.0, -r.phi.min(), (r.phi * r.gamma - s).max()))
        ev = Evaluation(x=x.copy(), rollout=r, cost=cost, grad=grad, violation=violation)
        self._cache = ev
        self._record(ev)
        return ev

    def _cost_only(self, r: Rollout, s: np.ndarray) -> float:
        """The cost of a rollout r and slacks s (N_s,): E + c_i (``cost.TaskCost``) + c_s."""
        if not r.finite:
            return float("nan")
        c = self.task_cost
        cost = c.terminal(r.p_WO, r.rpy_WO) + c.running(r.v_WE, r.gamma)
        if self.ns:
            cost += self.w.w5 * float(s @ s)
        return float(cost)

    def _cost_and_gradient(self, r: Rollout, s: np.ndarray):
        """(cost, d cost / d x (nz + N_s,)) of a rollout with derivatives and slacks s."""
        nz = self.nz
        if not r.finite:
            return float("nan"), np.full(nz + self.ns, np.nan)
        c = self.task_cost
        grad = np.zeros(nz + self.ns)
        grad[:nz] = (c.terminal_gradient(r.p_WO, r.rpy_WO, r.dp_WO, r.drpy_WO)
                     + c.running_gradient(r.v_WE, r.dv_WE, r.gamma, r.dgamma))
        if self.ns:
            grad[nz:] = 2 * self.w.w5 * s
        return self._cost_only(r, s), grad

    def _record(self, ev: Evaluation):
        st = self.stats
        st.evaluations += 1
        elapsed = time.perf_counter() - self._t0
        st.history.append((st.evaluations, elapsed, ev.cost, ev.violation))
        tol = self.settings.solver.feasibility_tolerance
        if np.isfinite(ev.cost) and ev.violation <= tol and (
                self.best is None or ev.cost < self.best.cost):
            self.best = ev
        if self.progress is not None:
            self.progress(st.evaluations, elapsed, ev.cost, ev.violation,
                          self.best.cost if self.best else float("nan"))

    def check_stall(self):
        """Raises StopSolve once the best cost has stopped improving (SolverSettings)."""
        cfg = self.settings.solver
        if cfg.stall_evaluations <= 0 or self.best is None:
            return
        window = cfg.stall_evaluations
        hist = self.stats.history
        if len(hist) <= window:
            return
        # Before a push is found (the cost has not halved from its start) progress from
        # zero torques is slow: allow four windows without improvement, not one.
        if self.best.cost > PROGRESS_FRACTION * hist[0][2]:
            window *= 4
            if len(hist) <= window:
                return
        feasible_before = [c for (_, _, c, v) in hist[:-window]
                           if np.isfinite(c) and v <= cfg.feasibility_tolerance]
        if not feasible_before:
            return
        earlier = min(feasible_before)
        if earlier - self.best.cost < cfg.stall_tolerance * max(self.best.cost, 1.0):
            raise StopSolve("stalled")

    # -- callbacks ---------------------------------------------------------------

    def _cost(self, x):
        if x.dtype != object:
            return self.evaluate(x).cost
        ev = self.evaluate(ExtractValue(x)[:, 0])
        self.check_stall()
        return AutoDiffXd(ev.cost, ev.grad @ ExtractGradient(x))

    def _complementarity(self, x):
        ad = x.dtype == object
        ev = self.evaluate(ExtractValue(x)[:, 0] if ad else x)
        N, nz, r = self.N, self.nz, ev.rollout
        _, _, s = self.split(ev.x)
        val = np.concatenate([r.phi, r.phi * r.gamma - s])
        if not ad:
            return val
        J = np.zeros((2 * N, nz + N))
        J[:N, :nz] = r.dphi
        J[N:, :nz] = r.gamma[:, None] * r.dphi + r.phi[:, None] * r.dgamma
        J[N:, nz:] = -np.eye(N)
        return InitializeAutoDiff(val, J @ ExtractGradient(x)).ravel()
