"""Contact models behind one interface (``ContactModel``)."""

from __future__ import annotations

from drake_cito.contact.base import ContactModel
from drake_cito.contact.cccm import Cccm
from drake_cito.contact.off import NoForce
from drake_cito.contact.scm import Scm
from drake_cito.contact.vscm import Vscm

__all__ = ["ContactModel", "Cccm", "NoForce", "Scm", "Vscm", "make_contact_model"]


def make_contact_model(task) -> ContactModel:
    """The contact model named by ``task.contact_model``, with the task's constants."""
    name = task.contact_model
    if name == "cccm":
        return Cccm(gamma_max_N=task.stiffness_N)
    if name == "scm":
        return Scm(stiffness_N=task.stiffness_N, curvature_c=task.curvature_c)
    if name == "vscm":
        return Vscm(stiffness_max_N=task.stiffness_N, curvature_c=task.curvature_c)
    raise ValueError(f"contact_model must be one of cccm, scm, vscm, got {name!r}")
