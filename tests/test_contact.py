import math

import pytest

from drake_cito.contact import make_contact_model
from drake_cito.task import Task


def _fd(f, x, h=1e-6):
    return (f(x + h) - f(x - h)) / (2 * h)


@pytest.mark.parametrize("name,p", [("scm", 0.0), ("vscm", 100.0), ("vscm", 7.0),
                                    ("cccm", 3.0)])
@pytest.mark.parametrize("phi", [0.0, 0.005, 0.11, 0.3])
def test_gamma_derivatives_match_finite_differences(name, p, phi):
    model = make_contact_model(Task(contact_model=name))
    g, dphi, dp = model.gamma(phi, p)
    assert dphi == pytest.approx(_fd(lambda x: model.gamma(x, p)[0], phi), rel=1e-6, abs=1e-9)
    if model.has_parameter:
        assert dp == pytest.approx(_fd(lambda x: model.gamma(phi, x)[0], p), rel=1e-6, abs=1e-9)


def test_scm_values_of_the_paper():
    model = make_contact_model(Task(contact_model="scm"))
    assert model.gamma(0.0, 0)[0] == 100.0
    assert model.gamma(0.11, 0)[0] == pytest.approx(100 * math.exp(-5.5))


def test_vscm_vanishes_as_k_goes_to_zero():
    model = make_contact_model(Task(contact_model="vscm"))
    assert model.gamma(0.1, 0.0) == (0.0, 0.0, 0.0)
    assert model.gamma(0.1, 1e-3)[0] == 0.0
    assert model.gamma(0.1, 1.0)[0] < 1e-200
    assert model.parameter_bounds() == (0.0, 100.0) and model.parameter_initial() == 100.0
