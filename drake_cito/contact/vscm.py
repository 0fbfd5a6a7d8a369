"""The variable smooth contact model (VSCM): k_l is a decision variable.

gamma = k exp(-(c / k) phi) with k in [0, k_max]. As k -> 0 the force
vanishes for any phi > 0; below K_EPS the model returns exactly zero, so
there is no division by zero.
"""

from __future__ import annotations

import math

from drake_cito.contact.base import ContactModel

#: Stiffness below which the force and its derivatives are zero [N].
K_EPS = 1e-9


class Vscm(ContactModel):
    name = "vscm"
    has_parameter = True

    def __init__(self, *, stiffness_max_N: float, curvature_c: float):
        self.k_max = float(stiffness_max_N)
        self.c = float(curvature_c)

    def parameter_bounds(self) -> tuple[float, float]:
        return (0.0, self.k_max)

    def parameter_initial(self) -> float:
        return self.k_max

    def gamma(self, phi: float, p: float) -> tuple[float, float, float]:
        k = float(p)
        if k < K_EPS:
            return (0.0, 0.0, 0.0)
        a = self.c * phi / k
        if a > 700.0:  # exp underflows: no force, no gradient
            return (0.0, 0.0, 0.0)
        e = math.exp(-a)
        # d/dk [k e^{-c phi / k}] = e^{-a} (1 + a)
        return (k * e, -self.c * e, e * (1.0 + a))
