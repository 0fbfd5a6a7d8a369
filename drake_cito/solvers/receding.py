"""Receding-horizon DDP to a fixed end time: the optimizer in a closed loop.

A plan covers the control steps l ... N - 1 left to the horizon. At each control step the
caller gives the problem over what is left, from the state it observed, and ``replan``
runs a fixed number of DDP iterations (``ddp.solve``) warm-started from the last plan's
remaining steps (its first step, now past, dropped), each replan from the
regularization mu_start. Between replans the plan is followed with its own feedback:

    w = clip(w_0 + K_0 (x - x_ref), lo, hi)

w_0 and K_0 the plan's first control and gains (``ddp.DdpResult.gains``), x_ref the plan's
predicted state at the same time (``feedback``). No wall-clock enters: the same
observations give the same controls.

On a linear-quadratic problem without active bounds one Newton step is exact: with
mu_start = 0 every replan is the problem's optimum from the observed state, and the
closed loop is the finite-horizon LQR's (``tests/test_receding.py`` checks it against
the Riccati solution).
"""

from __future__ import annotations

import numpy as np

from drake_cito.solvers import ddp


class RecedingHorizon:
    """The plan of a receding-horizon DDP and its replans (module notes)."""

    def __init__(self, *, first_iterations: int, iterations: int,
                 mu_start: float = ddp.MU_START):
        """first_iterations: DDP iterations of the first replan (from the caller's warm
        start); iterations: of every later one; mu_start: each replan's first
        regularization (``ddp.solve``). Starting a replan from the mu the last one ended
        with instead did worse (docs/robustness.md, "Contact-implicit MPC")."""
        for name, n in (("first_iterations", first_iterations), ("iterations", iterations)):
            if isinstance(n, bool) or not isinstance(n, int) or n < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {n!r}")
        self.first_iterations, self.iterations = first_iterations, iterations
        self.mu_start = float(mu_start)
        self.reset()

    def reset(self) -> None:
        """Forgets the plan: the next replan is a first one."""
        # The plan's scaled controls (n, nw) and feedback gains (n, nw, ndx) (None: no
        # step accepted) over the control steps it covers; no clock (a copy of the
        # controller in a cloned Drake Context must stay in the same state).
        self.w: np.ndarray | None = None
        self.gains: np.ndarray | None = None

    def replan(self, problem: ddp.DdpProblem, *, warm: np.ndarray | None = None
               ) -> ddp.DdpResult:
        """A plan of problem (the steps left, from the observed state): DDP from `warm`
        (n, nw) scaled controls at the first replan, from the last plan's steps after its
        first later (then `warm` is ignored). Returns the DDP's result; a start that
        diverged (no trajectory) keeps the plan's controls, without gains."""
        if self.w is None:
            if warm is None:
                raise ValueError("the first replan needs a warm start")
            w0, iterations = np.asarray(warm, dtype=float), self.first_iterations
        else:
            w0, iterations = self.w[1:], self.iterations
        if len(w0) == 0:
            raise ValueError("replan past the last control step")
        # No tolerance ends it early: a fixed number of iterations (a stall still stops).
        res = ddp.solve(problem, w0, max_iterations=iterations, cost_tolerance=0.0,
                        gradient_tolerance=0.0, mu_start=self.mu_start)
        if res.trajectory is None:
            self.w, self.gains = np.clip(w0, problem.lo, problem.hi), None
        else:
            self.w, self.gains = res.trajectory.w, res.gains
        return res

    def feedback(self, difference, x: np.ndarray, x_ref: np.ndarray, lo: np.ndarray,
                 hi: np.ndarray) -> np.ndarray:
        """The control (nw,) now: the plan's first control plus its gains times the
        deviation difference(x, x_ref) of the state x from the plan's x_ref, within lo, hi
        (without gains, e.g. no step accepted yet, the first control alone)."""
        if self.gains is None:
            return np.clip(self.w[0], lo, hi)
        return np.clip(self.w[0] + self.gains[0] @ difference(x, x_ref), lo, hi)
