"""The paper's programs (Section II-D) as Drake MathematicalPrograms, single shooting.

Decision variables: u (N x 7, within the torque limits); VSCM: k_l in
[0, k_max]; CCCM: gamma_l >= 0 and slacks s_l >= 0 with phi_l >= 0 and
phi_l gamma_l <= s_l. Costs (per the paper):

    c_f = w1 ||p_err / ||p_err,0|| ||^2 + w2 ||theta_err||^2
    c_i = (t_c / N) sum_l (w3 ||xdot_l||^2 + w4 gamma_l^2)   (+ w5 sum_l s_l^2 for CCCM)

Every cost and constraint reads one cached rollout per decision vector; its
gradients are the rollout's forward sensitivities.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.solvers import MathematicalProgram

from drake_cito.contact import make_contact_model
from drake_cito.engines.base import Engine
from drake_cito.rollout import Rollout, num_decision_variables, rollout
from drake_cito.settings import Settings
from drake_cito.task import TORQUE_LIMITS_NM, Task


@dataclass
class Evaluation:
    """The cost and constraint values of one decision vector."""

    z: np.ndarray
    rollout: Rollout
    cost: float
    cost_grad: np.ndarray
    violation: float


@dataclass
class Stats:
    """Solver statistics gathered while solving."""

    evaluations: int = 0
    rollout_time_s: float = 0.0
    history: list = field(default_factory=list)  # (evaluation, elapsed s, cost, violation)


class Problem:
    """The program of one task on one engine, with its cached rollout."""

    def __init__(self, task: Task, settings: Settings, engine: Engine, *, progress=None):
        self.task, self.settings, self.engine = task, settings, engine
        self.contact = make_contact_model(task)
        self.N = task.num_control_steps
        self.spc = settings.steps_per_control(task.control_period_s)
        self.nz = num_decision_variables(self.contact, self.N)
        self.ns = self.N if self.contact.complementarity else 0
        self.w = task.weights()
        self.p_goal = task.goal_position_W()
        self.p0_norm = float(np.linalg.norm(self.p_goal - np.asarray(task.object_position_W)))
        self.stats = Stats()
        self.progress = progress
        self._cache: Evaluation | None = None
        self.best: Evaluation | None = None
        self._t0 = time.perf_counter()
        self.prog = MathematicalProgram()
        self._build()

    # -- variables, bounds, initial guess --------------------------------------

    def _build(self):
        N, prog = self.N, self.prog
        self.u = prog.NewContinuousVariables(N, 7, "u")
        lim = np.tile(TORQUE_LIMITS_NM, (N, 1))
        prog.AddBoundingBoxConstraint(-lim.ravel(), lim.ravel(), self.u.ravel())
        zvars = list(self.u.ravel())
        guess = [np.zeros(7 * N)]
        if self.contact.has_parameter:
            self.p = prog.NewContinuousVariables(N, "k" if self.contact.name == "vscm" else "gamma")
            lo, hi = self.contact.parameter_bounds()
            prog.AddBoundingBoxConstraint(lo, hi, self.p)
            zvars += list(self.p)
            guess.append(np.full(N, self.contact.parameter_initial()))
        self.zvars = np.array(zvars)
        self.all_vars = self.zvars
        if self.ns:
            self.s = prog.NewContinuousVariables(N, "s")
            prog.AddBoundingBoxConstraint(0, np.inf, self.s)
            guess.append(np.zeros(N))
            self.all_vars = np.concatenate([self.zvars, self.s])
            prog.AddQuadraticCost(2 * self.w.w5 * np.eye(N), np.zeros(N), self.s, is_convex=True)
            # phi_l >= 0 and phi_l gamma_l - s_l <= 0
            prog.AddConstraint(self._complementarity, np.concatenate([np.zeros(N), np.full(N, -np.inf)]),
                               np.concatenate([np.full(N, np.inf), np.zeros(N)]), self.all_vars)
        prog.AddCost(self._cost, self.zvars)
        self.initial_guess = np.concatenate(guess)
        prog.SetInitialGuess(self.all_vars, self.initial_guess)

    # -- evaluation ------------------------------------------------------------

    def evaluate(self, z: np.ndarray) -> Evaluation:
        """Rolls out z (cached: the last decision vector is not rolled out twice)."""
        z = np.asarray(z, dtype=float)
        if self._cache is not None and np.array_equal(self._cache.z, z):
            return self._cache
        N = self.N
        u = z[:7 * N].reshape(N, 7)
        p = z[7 * N:] if self.contact.has_parameter else None
        t0 = time.perf_counter()
        r = rollout(self.engine, self.contact, u, p, steps_per_control=self.spc, derivatives=True)
        self.stats.rollout_time_s += time.perf_counter() - t0
        cost, grad = self._task_cost(r)
        ev = Evaluation(z=z.copy(), rollout=r, cost=cost, cost_grad=grad, violation=0.0)
        self._cache = ev
        self.stats.evaluations += 1
        return ev

    def _task_cost(self, r: Rollout):
        w, tc, N = self.w, self.task.control_period_s, self.N
        if not r.finite:
            return float("nan"), np.full(self.nz, np.nan)
        e = (r.p_WO - self.p_goal) / self.p0_norm
        cost = w.w1 * e @ e + w.w2 * r.rpy_WO @ r.rpy_WO
        grad = 2 * w.w1 * (e @ r.dp_WO) / self.p0_norm + 2 * w.w2 * (r.rpy_WO @ r.drpy_WO)
        a = tc / N
        cost += a * (w.w3 * np.sum(r.v_WE ** 2) + w.w4 * np.sum(r.gamma ** 2))
        grad += a * (2 * w.w3 * np.einsum("li,lij->j", r.v_WE, r.dv_WE)
                     + 2 * w.w4 * r.gamma @ r.dgamma)
        return float(cost), grad

    def _report(self, ev: Evaluation):
        total = ev.cost + (self.w.w5 * float(np.sum(self._slack ** 2)) if self.ns else 0.0)
        elapsed = time.perf_counter() - self._t0
        self.stats.history.append((self.stats.evaluations, elapsed, total, ev.violation))
        if self.best is None or (ev.violation <= 1e-4 and total < self._best_total):
            self.best, self._best_total = ev, total
        if self.progress is not None:
            self.progress(self.stats.evaluations, elapsed, total, ev.violation)

    _slack = np.zeros(0)
    _best_total = np.inf

    def _cost(self, z):
        if z.dtype == object:
            zv = ExtractValue(z)[:, 0]
            ev = self.evaluate(zv)
            self._report(ev)
            dz = ExtractGradient(z)
            return AutoDiffXd(ev.cost, ev.cost_grad @ dz)
        return self.evaluate(z).cost

    def _complementarity(self, x):
        ad = x.dtype == object
        xv = ExtractValue(x)[:, 0] if ad else np.asarray(x, dtype=float)
        N, nz = self.N, self.nz
        ev = self.evaluate(xv[:nz])
        s = xv[nz:]
        self._slack = s
        r = ev.rollout
        val = np.concatenate([r.phi, r.phi * r.gamma - s])
        ev.violation = float(max(0.0, -r.phi.min(), (r.phi * r.gamma - s).max()))
        if not ad:
            return val
        J = np.zeros((2 * N, nz + N))
        J[:N, :nz] = r.dphi
        J[N:, :nz] = r.gamma[:, None] * r.dphi + r.phi[:, None] * r.dgamma
        J[N:, nz:] = -np.eye(N)
        return InitializeAutoDiff(val, J @ ExtractGradient(x)).ravel()
