"""The smooth contact model (SCM): gamma = k exp(-alpha phi), alpha = c / k fixed."""

from __future__ import annotations

import math

from drake_cito.contact.base import ContactModel


class Scm(ContactModel):
    name = "scm"

    def __init__(self, *, stiffness_N: float, curvature_c: float):
        # Stiffness k [N] and curvature constant c [N/m].
        self.k = float(stiffness_N)
        self.alpha = float(curvature_c) / self.k

    def gamma(self, phi: float, p: float) -> tuple[float, float, float]:
        g = self.k * math.exp(-self.alpha * phi)
        return (g, -self.alpha * g, 0.0)
