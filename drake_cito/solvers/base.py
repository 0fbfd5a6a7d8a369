"""What every solver of the program reports: its outcomes, the Solution, and the rule
that says whether an outcome is a success (solve.py's SNOPT and Ipopt, and DDP in
program_ddp.py, use it; drake_cito.solve re-exports it)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_cito.program import PROGRESS_FRACTION, Evaluation

#: The outcomes a solve can report (Solution.status).
STATUSES = ("converged", "stalled", "iteration_limit", "time_limit", "interrupted", "failed",
            "numerical_error")
#: The outcomes that can count as success when the reported iterate is feasible
#: ("stalled" only after real progress: ``succeeded``).
SUCCESS_STATUSES = ("converged", "stalled")


@dataclass
class Solution:
    """The outcome of a solve: the chosen iterate and how the solver ended."""

    solver: str
    status: str          # one of STATUSES
    solver_code: int | None  # the solver's own exit code (SNOPT info, Ipopt status);
                         # None when the solve ended by our stall rule or an interrupt
    solver_message: str  # the solver's own wording of its exit
    success: bool        # ``succeeded``: converged, or stalled after real progress, with a
                         # feasible reported iterate
    solve_time_s: float  # wall-clock of the solve [s]
    iterations: int      # major iterations (SNOPT) or iterations (Ipopt); -1 if unknown
    evaluation: Evaluation
    # Rollouts with derivatives, and plain ones: SNOPT's and Ipopt's evaluations are all
    # derivative passes (None: as many as the evaluations); DDP's line searches are plain.
    derivative_passes: int | None = None
    plain_rollouts: int = 0

    @property
    def cost(self) -> float:
        return self.evaluation.cost


def check_solver_takes(solver: str, contact_model: str) -> None:
    """ValueError if the solver cannot take the contact model's program: DDP has box
    constraints only, CCCM's complementarity constraints need SNOPT or Ipopt."""
    if solver == "ddp" and contact_model == "cccm":
        raise ValueError("solver ddp does not take contact model cccm (its complementarity "
                         "constraints); use --solver snopt or ipopt")


def succeeded(status: str, *, cost: float, violation: float, initial_cost: float,
              tolerance: float) -> bool:
    """Whether a solve's outcome counts as success: the reported iterate is feasible
    (violation <= tolerance) and the solver converged (its first-order test: SNOPT's and
    Ipopt's own, DDP's projected gradient), or a stall rule (ours for SNOPT and Ipopt,
    DDP's own) stopped it after real progress (cost <= PROGRESS_FRACTION * initial_cost;
    a cost that never moved from the initial guess's is a stall, not a success)."""
    if not (np.isfinite(cost) and violation <= tolerance):
        return False
    if status == "converged":
        return True
    return status == "stalled" and bool(np.isfinite(initial_cost)) and \
        cost <= PROGRESS_FRACTION * initial_cost
