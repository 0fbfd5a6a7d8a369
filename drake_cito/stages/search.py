"""A sampling search over the controls u, for costs without useful gradients.

Real contact makes the execution cost (virtual force off) piecewise smooth at
best: SNOPT on its gradients jumps off contact. A sampling search needs only
cost values, and a batch of rollouts is cheap (MuJoCo: milliseconds each).

The search is an elitist evolution strategy: the mean is the best plan so far,
and the spread grows after an iteration that improved on it and shrinks after
one that did not. (A cross-entropy update, restarts and elite averaging were
measured and left out: docs/alternatives.md.)
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from drake_cito.settings import SearchSettings

__all__ = ["SearchSettings", "SearchResult", "elitist_search"]


@dataclass
class SearchResult:
    """The best controls found and what it took."""

    u: np.ndarray          # (N, 7) [N m]
    cost: float
    initial_cost: float
    iterations: int
    rollouts: int
    time_s: float
    status: str            # "target_met" (stop said so), "stalled" (no progress over
                           # stall_iterations), "iteration_limit" or "interrupted"
    history: list = field(default_factory=list)  # (iteration, elapsed s, best cost)


def elitist_search(cost_batch, u0: np.ndarray, limits: np.ndarray, *,
                   settings: SearchSettings, progress=None, stop=None) -> SearchResult:
    """Minimises cost_batch over u within |u| <= limits, starting around u0.

    Args:
      cost_batch: maps U (S, N, 7) to costs (S,); non-finite costs lose. If it has
        ``supports_bound``, it is called with bound=the best cost so far: the search
        uses a sample only if it beats the best, so costs at or above it need not be
        exact (only be at least it).
      u0: (N, 7) starting controls [N m].
      limits: (7,) torque limits [N m].
      settings: the search options.
      progress: called as progress(iteration, elapsed_s, best_cost) after each iteration.
      stop: called as stop(j) when sample j of the batch just evaluated (0: the mean,
        and the starting plan before the first iteration) is a new best; True ends the
        search with status "target_met".
    """
    u0 = np.asarray(u0, dtype=float)
    lim = np.broadcast_to(np.asarray(limits, dtype=float), u0.shape)
    rng = np.random.default_rng(settings.seed)
    lazy = getattr(cost_batch, "supports_bound", False)
    N = u0.shape[0]
    knots = max(2, min(settings.knots, N))
    # Linear interpolation from the knots to the N control steps, (N, knots).
    basis = np.array([np.interp(np.arange(N), np.linspace(0, N - 1, knots), row)
                      for row in np.eye(knots)]).T
    a_s = float(np.clip(settings.smooth_fraction, 0.0, 1.0))
    t0 = time.perf_counter()
    mean = np.clip(u0, -lim, lim)
    sigma0 = settings.sigma_fraction * lim
    sigma, sigma_min = sigma0.copy(), settings.sigma_min_fraction * lim
    best_u = mean.copy()
    best = initial = float(np.nan_to_num(cost_batch(mean[None])[0], nan=np.inf))
    rollouts, history, status, it = 1, [], "iteration_limit", 0
    if stop is not None and np.isfinite(best) and stop(0):
        return SearchResult(u=best_u, cost=best, initial_cost=initial, iterations=0,
                            rollouts=rollouts, time_s=time.perf_counter() - t0,
                            status="target_met", history=history)
    try:
        for it in range(1, settings.iterations + 1):
            S = settings.samples - 1
            white = rng.standard_normal((S, *mean.shape))
            smooth = np.einsum("nk,skj->snj", basis, rng.standard_normal((S, knots, 7)))
            eps = np.sqrt(1 - a_s ** 2) * white + a_s * smooth
            U = np.concatenate([mean[None], np.clip(mean + sigma * eps, -lim, lim)])
            c = cost_batch(U, bound=best) if lazy else cost_batch(U)
            c = np.nan_to_num(np.asarray(c, dtype=float), nan=np.inf)
            rollouts += len(U)
            j = int(np.argmin(c))  # the first of equal costs
            improved = c[j] < best
            if improved:
                best, best_u = float(c[j]), U[j].copy()
            mean = best_u.copy()
            sigma = np.clip(sigma * (1.2 if improved else 0.8), sigma_min, sigma0)
            history.append((it, time.perf_counter() - t0, best))
            if progress is not None:
                progress(it, time.perf_counter() - t0, best)
            if improved and stop is not None and stop(j):
                status = "target_met"
                break
            w = settings.stall_iterations
            if w > 0 and it > w and history[-1 - w][2] - best <= 1e-3 * abs(best):
                status = "stalled"
                break
    except KeyboardInterrupt:
        status = "interrupted"
    return SearchResult(u=best_u, cost=best, initial_cost=initial, iterations=it,
                        rollouts=rollouts, time_s=time.perf_counter() - t0, status=status,
                        history=history)
