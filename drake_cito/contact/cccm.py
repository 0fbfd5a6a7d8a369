"""Relaxed complementarity constraints (CCCM): gamma_l is a decision variable.

The force does not depend on the distance; the program keeps it physical
with phi_l >= 0, gamma_l >= 0 and phi_l gamma_l <= s_l, penalising w5 s_l^2.
"""

from __future__ import annotations

from drake_cito.contact.base import ContactModel


class Cccm(ContactModel):
    name = "cccm"
    has_parameter = True
    complementarity = True

    def __init__(self, *, gamma_max_N: float = 100.0):
        # Upper bound of gamma_l [N]; the paper states none, this keeps the
        # search bounded at the SCM's stiffness.
        self.gamma_max_N = float(gamma_max_N)

    def parameter_bounds(self) -> tuple[float, float]:
        return (0.0, self.gamma_max_N)

    def gamma(self, phi: float, p: float) -> tuple[float, float, float]:
        return (float(p), 0.0, 1.0)
