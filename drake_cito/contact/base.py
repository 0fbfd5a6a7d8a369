"""The interface every contact model implements.

A contact model turns the distance phi between the two contact candidates
into the magnitude gamma of the virtual normal force lambda_c = gamma n
(paper eq. 2), possibly through a parameter p_l that is a decision variable
held for control step l. Engines never see the model: the rollout asks it for
gamma and its derivatives at each simulation step.
"""

from __future__ import annotations

from abc import ABC, abstractmethod


class ContactModel(ABC):
    """gamma(phi, p) with its partial derivatives."""

    #: Short name: "cccm", "scm" or "vscm".
    name: str = ""
    #: Whether the model has one decision variable p_l per control step.
    has_parameter: bool = False
    #: Whether the program adds slack variables s_l and the relaxed
    #: complementarity constraints phi_l >= 0, phi_l gamma_l <= s_l (CCCM).
    complementarity: bool = False

    def parameter_bounds(self) -> tuple[float, float]:
        """Bounds of p_l (units of the parameter)."""
        return (0.0, 0.0)

    def parameter_initial(self) -> float:
        """The initial guess of p_l."""
        return 0.0

    @abstractmethod
    def gamma(self, phi: float, p: float) -> tuple[float, float, float]:
        """Returns (gamma [N], dgamma/dphi [N/m], dgamma/dp) at distance phi [m]."""
