import json
from pathlib import Path

import numpy as np
import pytest

from drake_cito.engines import make_engine
from drake_cito.settings import Settings
from drake_cito.task import Task

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="session")
def settings():
    return Settings()


@pytest.fixture(scope="session")
def engines(settings):
    """Both engines for beta = 7 (built once; building takes about a second)."""
    task = Task(beta=7.0)
    return {name: make_engine(name, task, settings) for name in ("drake", "mujoco")}


@pytest.fixture(scope="module")
def case():
    """The task at beta = 7 and the default settings (a module's own, for tests that
    build worlds and controllers of them)."""
    return Task(beta=7.0), Settings()


@pytest.fixture
def b7_plan() -> np.ndarray:
    """The physical method's VSCM beta = 7 plan solved on MuJoCo, u (20, 7) N m
    (tests/data/README.md); a fresh array for each test."""
    return np.array(json.loads((DATA / "vscm_b7_mujoco_u.json").read_text())["u"])
