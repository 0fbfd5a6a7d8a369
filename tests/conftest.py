import pytest

from drake_cito.engines import make_engine
from drake_cito.settings import Settings
from drake_cito.task import Task


@pytest.fixture(scope="session")
def settings():
    return Settings()


@pytest.fixture(scope="session")
def engines(settings):
    """Both engines for beta = 7 (built once; building takes about a second)."""
    task = Task(beta=7.0)
    return {name: make_engine(name, task, settings) for name in ("drake", "mujoco")}
