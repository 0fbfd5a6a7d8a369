"""Rollouts of the control law under a contact model, with forward sensitivities.

Decision vector layout, z of size 7 N + (N if the model has a parameter):
    z[7 l + j] = u[l, j]  (torque of joint j during control step l) [N m]
    z[7 N + l] = p_l      (gamma_l [N] for CCCM, k_l [N] for VSCM)

A derivative pass is a plain forward pass (``forward_pass``: the states, and the
engine's warm start at each control step's start), then each simulation step linearised
at its state (``linearize_steps``, here or on a pool's workers): the engine returns the
linearisation of x' = Phi(x, u, gamma); the contact model gives gamma = Gamma(phi(x), p).
The chain rule then propagates S = dx/dz:

    S' = A S + G (dGamma/dphi phi_x S) + B e_u(l) + G dGamma/dp e_p(l).

Outputs are sampled at the end of each control step l = 1 ... N.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from drake_cito.contact.base import ContactModel
from drake_cito.engines.base import CANONICAL_SIZE, Engine


@dataclass
class Rollout:
    """One rollout. Shapes use K simulation steps and N control steps.

    t: (K+1,) s; x: (K+1, CANONICAL_SIZE) canonical states; phi_sim, gamma_sim: (K,)
    at the start of each simulation step [m], [N]; per control step (end of step l):
    x_ctrl (N+1, CANONICAL_SIZE) (row 0 is x0), phi (N,) m, gamma (N,) N,
    v_WE (N, 3) m/s, p_WE (N, 3) m; the final cube pose p_WO (3,) m and rpy_WO (3,) rad.
    Derivatives with respect to z (None unless asked for): dphi (N, nz),
    dgamma (N, nz), dv_WE (N, 3, nz), dp_WO (3, nz), drpy_WO (3, nz).
    """

    t: np.ndarray
    x: np.ndarray
    phi_sim: np.ndarray
    gamma_sim: np.ndarray
    x_ctrl: np.ndarray
    phi: np.ndarray
    gamma: np.ndarray
    v_WE: np.ndarray
    p_WE: np.ndarray
    p_WO: np.ndarray
    rpy_WO: np.ndarray
    dphi: np.ndarray | None = None
    dgamma: np.ndarray | None = None
    dv_WE: np.ndarray | None = None
    dp_WO: np.ndarray | None = None
    drpy_WO: np.ndarray | None = None

    @property
    def finite(self) -> bool:
        """Whether every state and output is finite (NaN marks a failed rollout)."""
        return bool(np.all(np.isfinite(self.x)) and np.all(np.isfinite(self.gamma)))


def num_decision_variables(contact: ContactModel, N: int) -> int:
    """Size of z for a contact model and N control steps."""
    return 7 * N + (N if contact.has_parameter else 0)


def rollout(engine: Engine, contact: ContactModel, u: np.ndarray,
            p: np.ndarray | None = None, *, steps_per_control: int,
            derivatives: bool = False, x0: np.ndarray | None = None,
            pool=None) -> Rollout:
    """Simulates N control steps of u under the contact model.

    Args:
      engine: the scene.
      contact: the contact model.
      u: (N, 7) control torques [N m], held over each control step.
      p: (N,) contact parameter per control step (required iff
        contact.has_parameter: gamma_l [N] for CCCM, k_l [N] for VSCM).
      steps_per_control: simulation steps per control step (>= 1).
      derivatives: also return the sensitivities of the outputs to z. A plain forward
        pass gives the states (``forward_pass``), each step is linearised at its state
        (``linearize_steps``) and the chain rule runs here, in order.
      x0: the engine state to start from (default: engine.initial_state()).
      pool: a RolloutPool (``stages/pool.py``) of the same task and settings that
        linearises the steps in parallel; the result is the same, to the bit, as
        without it, whatever its number of workers.
    """
    u, p = _checked_controls(contact, u, p)
    if steps_per_control < 1:
        raise ValueError("steps_per_control must be >= 1")
    m = int(steps_per_control)
    x = engine.initial_state() if x0 is None else np.array(x0, dtype=float)
    if derivatives:
        forward = forward_pass(engine, contact, u, p, m, x)
        if forward is not None:
            states, warm_starts = forward
            lins = _linearized(engine, contact, states, u, p, warm_starts, pool, 1)
            return _chained(engine, contact, u, p, states, lins)
    out = _plain(engine, contact, u, p, m, x)
    if derivatives:  # it diverged: the derivatives are undefined too
        _fill_derivatives(out, num_decision_variables(contact, u.shape[0]))
    return out


def _checked_controls(contact: ContactModel, u, p) -> tuple[np.ndarray, np.ndarray]:
    """u as an (N, 7) array and p as (N,) (zeros for a model without a parameter)."""
    u = np.asarray(u, dtype=float)
    if u.ndim != 2 or u.shape[1] != 7:
        raise ValueError(f"u must have shape (N, 7), got {u.shape}")
    N = u.shape[0]
    if not contact.has_parameter:
        return u, np.zeros(N)
    if p is None or np.shape(p) != (N,):
        raise ValueError(f"p must have shape ({N},) for contact model {contact.name}")
    return u, np.asarray(p, dtype=float)


class _Outputs:
    """A rollout's outputs (``Rollout``'s shapes), filled in step by step."""

    def __init__(self, engine: Engine, N: int, m: int, x0: np.ndarray):
        K = N * m
        self.engine = engine
        self.x = np.empty((K + 1, CANONICAL_SIZE))
        self.x[0] = engine.to_canonical(x0)
        self.phi_sim, self.gamma_sim = np.empty(K), np.empty(K)
        self.x_ctrl = np.empty((N + 1, CANONICAL_SIZE))
        self.x_ctrl[0] = self.x[0]
        self.phi, self.gamma = np.empty(N), np.empty(N)
        self.v_WE, self.p_WE = np.empty((N, 3)), np.empty((N, 3))

    def control_step(self, l: int, k: int, obs, gamma: float) -> None:
        """Control step l ended after simulation step k - 1, observed as obs."""
        self.phi[l], self.gamma[l] = obs.phi, gamma
        self.v_WE[l], self.p_WE[l] = obs.v_WE, obs.p_WE
        self.x_ctrl[l + 1] = self.x[k]

    def rollout(self, obs) -> Rollout:
        """The Rollout, ending with observation obs (of the last state)."""
        return Rollout(
            t=np.arange(len(self.x)) * self.engine.time_step, x=self.x,
            phi_sim=self.phi_sim, gamma_sim=self.gamma_sim, x_ctrl=self.x_ctrl,
            phi=self.phi, gamma=self.gamma, v_WE=self.v_WE, p_WE=self.p_WE,
            p_WO=obs.p_WO.copy(), rpy_WO=obs.rpy_WO.copy())


def _plain(engine, contact, u, p, m, x) -> Rollout:
    """The rollout without derivatives, one ``Engine.step`` at a time from x."""
    N = u.shape[0]
    engine.reset()
    out = _Outputs(engine, N, m, x)
    k = 0
    for l in range(N):
        for _ in range(m):
            res = engine.step(x, u[l], lambda ph, _l=l: contact.gamma(ph, p[_l])[0])
            out.phi_sim[k], out.gamma_sim[k] = res.phi, res.gamma
            x = res.x_next
            k += 1
            if not np.all(np.isfinite(x)):  # diverged: the rest of the rollout is undefined
                return _diverged(engine, N, N * m, out.x[:k], out.phi_sim[:k],
                                 out.gamma_sim[:k])
            out.x[k] = engine.to_canonical(x)
        obs = engine.observe(x)
        out.control_step(l, k, obs, contact.gamma(obs.phi, p[l])[0])
    return out.rollout(obs)


def _chained(engine, contact, u, p, states, lins) -> Rollout:
    """The rollout through the engine states (K+1, nx) of a forward pass with the
    sensitivities S = dx/dz chained through its steps' linearisations lins (K
    StepResults, a control step's last with its end's observation)."""
    N = u.shape[0]
    m = (len(states) - 1) // N
    nz = num_decision_variables(contact, N)
    out = _Outputs(engine, N, m, states[0])
    S = np.zeros((engine.ndx, nz))
    dphi, dgamma, dv = np.zeros((N, nz)), np.zeros((N, nz)), np.zeros((N, 3, nz))
    p_col0 = 7 * N
    for l in range(N):
        # Columns that can be nonzero so far: u of steps 0..l and p of 0..l.
        active = np.r_[0:7 * (l + 1), p_col0:p_col0 + (l + 1)] if contact.has_parameter \
            else np.arange(7 * (l + 1))
        ucols = slice(7 * l, 7 * l + 7)
        for k in range(l * m, (l + 1) * m):
            res = lins[k]
            _, dg_dphi, dg_dp = contact.gamma(res.phi, p[l])
            Sa = S[:, active]
            dgam = dg_dphi * (res.phi_x @ Sa)
            S[:, active] = res.A @ Sa + np.outer(res.G, dgam)
            S[:, ucols] += res.B
            if contact.has_parameter:
                S[:, p_col0 + l] += res.G * dg_dp
            out.phi_sim[k], out.gamma_sim[k] = res.phi, res.gamma
            out.x[k + 1] = engine.to_canonical(states[k + 1])
        obs = res.observation
        g, dg_dphi, dg_dp = contact.gamma(obs.phi, p[l])
        out.control_step(l, (l + 1) * m, obs, g)
        dphi[l] = obs.phi_x @ S
        dgamma[l] = dg_dphi * dphi[l]
        if contact.has_parameter:
            dgamma[l, p_col0 + l] += dg_dp
        dv[l] = obs.v_WE_x @ S
    r = out.rollout(obs)
    r.dphi, r.dgamma, r.dv_WE = dphi, dgamma, dv
    r.dp_WO, r.drpy_WO = obs.p_WO_x @ S, obs.rpy_WO_x @ S
    return r


def forward_pass(engine: Engine, contact: ContactModel, u: np.ndarray, p: np.ndarray,
                 m: int, x: np.ndarray) -> tuple[np.ndarray, list] | None:
    """A plain forward pass of u (N, 7) [N m] and p (N,) from a reset engine at state x,
    m simulation steps per control step (``Engine.steps``): its engine states (N m + 1,
    nx) and, per control step, the engine's warm start at its start
    (``Engine.warm_start``); None if it diverged."""
    engine.reset()
    states, warm_starts = [x], []
    for l in range(u.shape[0]):
        warm_starts.append(engine.warm_start())
        xs = engine.steps(x, u[l], lambda ph, _l=l: contact.gamma(ph, p[_l])[0], m)
        if not np.all(np.isfinite(xs[-1])):
            return None
        states.extend(xs)
        x = xs[-1]
    return np.array(states), warm_starts


def _linearized(engine, contact, states, u, p, warm_starts, pool, stride) -> list:
    """``linearize_steps`` here, or on the pool (which takes the first chunk itself)."""
    if pool is None:
        return linearize_steps(engine, contact, states, u, p, warm_starts, stride=stride)
    return pool.linearize(engine.name, contact, states, u, p, warm_starts, local=engine,
                          stride=stride)


def linearize_steps(engine: Engine, contact: ContactModel, states: np.ndarray,
                    u: np.ndarray, p: np.ndarray, warm_starts, *, stride: int = 1) -> list:
    """StepResults with Jacobians (x_next left out) of the simulation steps of a forward
    pass: states (n m + 1, nx) its engine states over n control steps of u (n, 7) [N m]
    and p (n,), warm_starts (n,) the engine's warm start at each control step's start
    (``forward_pass``). Each control step starts from its state and warm start, so the
    result does not depend on what the engine ran before, nor on where a pass is split
    (the pool's workers take whole control steps). A control step's last step carries
    the observation of its end (``Engine.observe`` with derivatives) as
    ``StepResult.observation``.

    stride: within each control step, steps j = 0, stride, 2 stride, ... are linearised
    and each of the next stride - 1 steps gets a copy of that step's result (its
    Jacobians, phi and gamma): a cheaper, approximate pass for an engine stepping finer
    than its dynamics need differentiating (``control/contact_mpc.py``); 1 is exact."""
    if isinstance(stride, bool) or not isinstance(stride, int) or stride < 1:
        raise ValueError(f"stride must be an integer >= 1, got {stride!r}")
    n = u.shape[0]
    m = (len(states) - 1) // n
    engine.reset()
    out = []
    for l in range(n):
        engine.set_warm_start(warm_starts[l])
        def gamma(ph, _l=l):
            return contact.gamma(ph, p[_l])[0]

        for j, k in enumerate(range(l * m, (l + 1) * m)):
            if j % stride == 0:
                res = engine.step(states[k], u[l], gamma, derivatives=True)
                res.x_next = None  # the caller has the forward pass's states
                out.append(res)
            else:  # the last linearised step's Jacobians stand for this one; the plain
                # step carries the engine's warm start on as the exact pass does
                engine.step(states[k], u[l], gamma)
                out.append(copy.copy(res))
        out[-1].observation = engine.observe(states[(l + 1) * m], derivatives=True)
    return out


def _fill_derivatives(r: Rollout, nz: int) -> None:
    """Sets r's derivatives with respect to z (size nz) to NaN (a diverged rollout's)."""
    N = r.phi.shape[0]
    r.dphi, r.dgamma = np.full((N, nz), np.nan), np.full((N, nz), np.nan)
    r.dv_WE = np.full((N, 3, nz), np.nan)
    r.dp_WO, r.drpy_WO = np.full((3, nz), np.nan), np.full((3, nz), np.nan)


def _diverged(engine, N, K, xs, phi_sim, gamma_sim) -> Rollout:
    """A rollout of N control steps, K simulation steps, that diverged after len(xs) - 1
    steps: the states so far, NaN after (phi_sim and gamma_sim: those of the steps it
    took, the diverging one's included)."""
    def nan(*shape):
        return np.full(shape, np.nan)

    x = nan(K + 1, CANONICAL_SIZE)
    x[:len(xs)] = xs
    ph, ga = nan(K), nan(K)
    ph[:len(phi_sim)], ga[:len(gamma_sim)] = phi_sim, gamma_sim
    return Rollout(t=np.arange(K + 1) * engine.time_step, x=x, phi_sim=ph, gamma_sim=ga,
                   x_ctrl=nan(N + 1, CANONICAL_SIZE), phi=nan(N), gamma=nan(N),
                   v_WE=nan(N, 3), p_WE=nan(N, 3), p_WO=nan(3), rpy_WO=nan(3))


@dataclass
class ControlStepLinearization:
    """The Jacobians of each control step's map x_l -> x_{l+1}, in the engine's tangent
    coordinates (size ndx), and the costs' inputs at each control step's end.

    A (N, ndx, ndx) = dx_{l+1}/dx_l; B (N, ndx, nw) = dx_{l+1}/d(u_l, p_l), nw = 7
    (+1 if the model has a parameter; columns per N m, then per unit of p);
    observations: N Observations of x_{l+1} with their Jacobians (ndx columns);
    dgamma_dphi (N,) [N/m], dgamma_dp (N,): the contact model's partial derivatives of
    gamma_l = Gamma(phi_l, p_l) at each control step's end.
    """

    A: np.ndarray
    B: np.ndarray
    observations: list
    dgamma_dphi: np.ndarray
    dgamma_dp: np.ndarray


def linearize_control_steps(engine: Engine, contact: ContactModel, states: np.ndarray,
                            u: np.ndarray, p: np.ndarray | None = None, *,
                            warm_starts, steps_per_control: int,
                            pool=None, stride: int = 1) -> ControlStepLinearization:
    """Chains the simulation steps' Jacobians into per-control-step ones.

    states: (K+1, nx) the engine states of a forward pass (K = N steps_per_control)
    under u (N, 7) [N m] and p (N,) (as for ``rollout``), warm_starts (N,) the engine's
    warm start at each control step's start in that pass (``Engine.warm_start``); each
    simulation step is linearised at its state (``linearize_steps``),
    M_k = A_k + G_k dGamma/dphi phi_x,k, and then A_l = M_{k_l + m - 1} ... M_{k_l},
    B_l the same chain of [B_k, G_k dGamma/dp].
    pool: a RolloutPool that linearises the steps in parallel (as in ``rollout``).
    stride: steps each linearisation stands for (``linearize_steps``; 1: exact).
    """
    u = np.asarray(u, dtype=float)
    N, m = u.shape[0], int(steps_per_control)
    states = np.asarray(states, dtype=float)
    if states.shape[0] != N * m + 1:
        raise ValueError(f"states must have {N * m + 1} rows (N steps_per_control + 1), "
                         f"got {states.shape[0]}")
    if len(warm_starts) != N:
        raise ValueError(f"warm_starts must have {N} entries, got {len(warm_starts)}")
    p = np.asarray(p, dtype=float) if contact.has_parameter else np.zeros(N)
    nw = 7 + (1 if contact.has_parameter else 0)
    ndx = engine.ndx
    lins = _linearized(engine, contact, states, u, p, warm_starts, pool, stride)
    A = np.empty((N, ndx, ndx))
    B = np.empty((N, ndx, nw))
    observations, dg_dphi, dg_dp = [], np.empty(N), np.empty(N)
    for l in range(N):
        Al, Bl = np.eye(ndx), np.zeros((ndx, nw))
        for k in range(l * m, (l + 1) * m):
            res = lins[k]
            _, gphi, gp = contact.gamma(res.phi, p[l])
            M = res.A + np.outer(res.G, gphi * res.phi_x)
            Al, Bl = M @ Al, M @ Bl
            Bl[:, :7] += res.B
            if contact.has_parameter:
                Bl[:, 7] += res.G * gp
        A[l], B[l] = Al, Bl
        obs = lins[(l + 1) * m - 1].observation
        observations.append(obs)
        _, dg_dphi[l], dg_dp[l] = contact.gamma(obs.phi, p[l])
    return ControlStepLinearization(A=A, B=B, observations=observations,
                                    dgamma_dphi=dg_dphi, dgamma_dp=dg_dp)
