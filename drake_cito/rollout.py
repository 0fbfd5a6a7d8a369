"""Rollouts of the control law under a contact model, with forward sensitivities.

Decision vector layout, z of size 7 N + (N if the model has a parameter):
    z[7 l + j] = u[l, j]  (torque of joint j during control step l) [N m]
    z[7 N + l] = p_l      (gamma_l [N] for CCCM, k_l [N] for VSCM)

Per simulation step the engine returns the linearisation of
x' = Phi(x, u, gamma); the contact model gives gamma = Gamma(phi(x), p). The
chain rule then propagates S = dx/dz:

    S' = A S + G (dGamma/dphi phi_x S) + B e_u(l) + G dGamma/dp e_p(l).

Outputs are sampled at the end of each control step l = 1 ... N.
"""

from __future__ import annotations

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
      derivatives: also return the sensitivities of the outputs to z.
      x0: the engine state to start from (default: engine.initial_state()).
      pool: a RolloutPool (``stages/pool.py``) of the same task and settings. With it
        and derivatives, a plain forward pass gives the states first, then the pool's
        workers linearise the steps in parallel; the chain rule runs here, in order.
        The derivatives agree with the serial ones to rounding.
    """
    u = np.asarray(u, dtype=float)
    if u.ndim != 2 or u.shape[1] != 7:
        raise ValueError(f"u must have shape (N, 7), got {u.shape}")
    N = u.shape[0]
    if contact.has_parameter:
        if p is None or np.shape(p) != (N,):
            raise ValueError(f"p must have shape ({N},) for contact model {contact.name}")
        p = np.asarray(p, dtype=float)
    else:
        p = np.zeros(N)
    if steps_per_control < 1:
        raise ValueError("steps_per_control must be >= 1")
    m = int(steps_per_control)
    K = N * m
    nz = num_decision_variables(contact, N)
    ndx = engine.ndx

    x = engine.initial_state() if x0 is None else np.array(x0, dtype=float)
    engine.reset()
    xs = np.empty((K + 1, CANONICAL_SIZE))
    xs[0] = engine.to_canonical(x)
    phi_sim = np.empty(K)
    gamma_sim = np.empty(K)
    x_ctrl = np.empty((N + 1, CANONICAL_SIZE))
    x_ctrl[0] = xs[0]
    phi = np.empty(N)
    gamma = np.empty(N)
    v_WE = np.empty((N, 3))
    p_WE = np.empty((N, 3))
    if derivatives:
        S = np.zeros((ndx, nz))
        dphi = np.zeros((N, nz))
        dgamma = np.zeros((N, nz))
        dv = np.zeros((N, 3, nz))
    p_col0 = 7 * N

    lins = None
    if derivatives and pool is not None:
        raw = _plain_states(engine, contact, u, p, m, x)
        if raw is not None:  # (a diverging rollout takes the serial path and its NaNs)
            ends = [raw[k + 1] if (k + 1) % m == 0 else None for k in range(K)]
            lins = iter(pool.linearize(engine.name, contact, raw[:-1],
                                       np.repeat(u, m, axis=0), np.repeat(p, m),
                                       ends=ends, local=engine))
            states = iter(raw[1:])
            engine.reset()

    k = 0
    for l in range(N):
        # Columns that can be nonzero so far: u of steps 0..l and p of 0..l.
        active = np.r_[0:7 * (l + 1), p_col0:p_col0 + (l + 1)] if contact.has_parameter \
            else np.arange(7 * (l + 1))
        ucols = slice(7 * l, 7 * l + 7)
        for _ in range(m):
            grad = {}

            def gamma_of_phi(ph, _l=l, _grad=grad):
                g, dg_dphi, dg_dp = contact.gamma(ph, p[_l])
                _grad["dphi"], _grad["dp"] = dg_dphi, dg_dp
                return g

            if lins is None:
                res = engine.step(x, u[l], gamma_of_phi, derivatives=derivatives)
            else:  # linearised by the pool at the forward pass's state
                res = next(lins)
                res.x_next = next(states)
                gamma_of_phi(res.phi)
            phi_sim[k], gamma_sim[k] = res.phi, res.gamma
            if derivatives:
                Sa = S[:, active]
                dgam = grad["dphi"] * (res.phi_x @ Sa)
                Snew = res.A @ Sa + np.outer(res.G, dgam)
                S[:, active] = Snew
                S[:, ucols] += res.B
                if contact.has_parameter:
                    S[:, p_col0 + l] += res.G * grad["dp"]
            x = res.x_next
            k += 1
            if not np.all(np.isfinite(x)):  # diverged: the rest of the rollout is undefined
                return _diverged(engine, N, K, derivatives, nz, xs[:k], phi_sim[:k],
                                 gamma_sim[:k])
            xs[k] = engine.to_canonical(x)
        obs = res.observation if lins is not None else engine.observe(x, derivatives=derivatives)
        g, dg_dphi, dg_dp = contact.gamma(obs.phi, p[l])
        phi[l], gamma[l] = obs.phi, g
        v_WE[l], p_WE[l] = obs.v_WE, obs.p_WE
        x_ctrl[l + 1] = xs[k]
        if derivatives:
            dphi[l] = obs.phi_x @ S
            dgamma[l] = dg_dphi * dphi[l]
            if contact.has_parameter:
                dgamma[l, p_col0 + l] += dg_dp
            dv[l] = obs.v_WE_x @ S

    out = Rollout(
        t=np.arange(K + 1) * engine.time_step, x=xs, phi_sim=phi_sim, gamma_sim=gamma_sim,
        x_ctrl=x_ctrl, phi=phi, gamma=gamma, v_WE=v_WE, p_WE=p_WE,
        p_WO=obs.p_WO.copy(), rpy_WO=obs.rpy_WO.copy())
    if derivatives:
        out.dphi, out.dgamma, out.dv_WE = dphi, dgamma, dv
        out.dp_WO = obs.p_WO_x @ S
        out.drpy_WO = obs.rpy_WO_x @ S
    return out


def _plain_states(engine, contact, u, p, m, x) -> list | None:
    """The engine states x_0 ... x_K of a plain forward pass, None if it diverged."""
    engine.reset()
    states = [x]
    for l in range(u.shape[0]):
        xs = engine.steps(x, u[l], lambda ph, _l=l: contact.gamma(ph, p[_l])[0], m)
        if not np.all(np.isfinite(xs[-1])):
            return None
        states.extend(xs)
        x = xs[-1]
    return states


def _diverged(engine, N, K, derivatives, nz, xs, phi_sim, gamma_sim) -> Rollout:
    """A rollout that diverged after len(xs) - 1 steps: the states so far, NaN after."""
    def nan(*shape):
        return np.full(shape, np.nan)

    x = nan(K + 1, CANONICAL_SIZE)
    x[:len(xs)] = xs
    ph, ga = nan(K), nan(K)
    ph[:len(phi_sim)], ga[:len(gamma_sim)] = phi_sim, gamma_sim
    out = Rollout(t=np.arange(K + 1) * engine.time_step, x=x, phi_sim=ph, gamma_sim=ga,
                  x_ctrl=nan(N + 1, CANONICAL_SIZE), phi=nan(N), gamma=nan(N), v_WE=nan(N, 3),
                  p_WE=nan(N, 3), p_WO=nan(3), rpy_WO=nan(3))
    if derivatives:
        out.dphi, out.dgamma, out.dv_WE = nan(N, nz), nan(N, nz), nan(N, 3, nz)
        out.dp_WO, out.drpy_WO = nan(3, nz), nan(3, nz)
    return out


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
                            steps_per_control: int, pool=None) -> ControlStepLinearization:
    """Chains the simulation steps' Jacobians into per-control-step ones.

    states: (K+1, nx) the engine states of a forward pass (K = N steps_per_control)
    under u (N, 7) [N m] and p (N,) (as for ``rollout``); each simulation step is
    linearised at its state, M_k = A_k + G_k dGamma/dphi phi_x,k, and then
    A_l = M_{k_l + m - 1} ... M_{k_l}, B_l the same chain of [B_k, G_k dGamma/dp].
    pool: a RolloutPool that linearises the steps in parallel (as in ``rollout``).
    """
    u = np.asarray(u, dtype=float)
    N, m = u.shape[0], int(steps_per_control)
    K = N * m
    states = np.asarray(states, dtype=float)
    if states.shape[0] != K + 1:
        raise ValueError(f"states must have {K + 1} rows (N steps_per_control + 1), "
                         f"got {states.shape[0]}")
    p = np.asarray(p, dtype=float) if contact.has_parameter else np.zeros(N)
    nw = 7 + (1 if contact.has_parameter else 0)
    ndx = engine.ndx
    ends = [states[k + 1] if (k + 1) % m == 0 else None for k in range(K)]
    u_rep, p_rep = np.repeat(u, m, axis=0), np.repeat(p, m)
    if pool is not None:
        lins = pool.linearize(engine.name, contact, states[:-1], u_rep, p_rep, ends=ends,
                              local=engine)
    else:
        engine.reset()
        lins = []
        for k in range(K):
            res = engine.step(states[k], u_rep[k], lambda ph, _p=p_rep[k]:
                              contact.gamma(ph, _p)[0], derivatives=True)
            res.observation = None if ends[k] is None else engine.observe(
                ends[k], derivatives=True)
            lins.append(res)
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
