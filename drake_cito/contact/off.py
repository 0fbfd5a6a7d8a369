"""No virtual force: gamma = 0 whatever the distance.

What a robot can execute is tau = u + C_hat with the engine's own contacts; this
model rolls a plan out that way (execution, and the physical method's stages).
"""

from __future__ import annotations

from drake_cito.contact.base import ContactModel


class NoForce(ContactModel):
    name = "off"

    def gamma(self, phi: float, p: float) -> tuple[float, float, float]:
        return (0.0, 0.0, 0.0)
