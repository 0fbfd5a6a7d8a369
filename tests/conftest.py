import dataclasses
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


def at_plan_step(settings: Settings) -> Settings:
    """settings with the perturbed worlds at the plan's own step (world_time_step_s =
    time_step_s): there a world's open-loop execution is the engine's own to the bit, and
    the nominal planner is the nominal world. For the tests whose premise is that."""
    return dataclasses.replace(settings, world_time_step_s=settings.time_step_s)


@pytest.fixture(scope="module")
def plan_step_case():
    """``case`` with the worlds at the plan's step (``at_plan_step``)."""
    return Task(beta=7.0), at_plan_step(Settings())


@pytest.fixture(scope="module")
def case():
    """The task at beta = 7 and the default settings (a module's own, for tests that
    build worlds and controllers of them)."""
    return Task(beta=7.0), Settings()


@pytest.fixture(scope="module")
def first_samples() -> list:
    """The first four draws of the standard perturbations with seed 0 (Perturbations(),
    as the robustness test draws them): the perturbed worlds the tests take, by this rule
    and never one picked because it passes; a module's own list."""
    from drake_cito.perturbation import Perturbations, sample_perturbations

    return sample_perturbations(Perturbations(), samples=4, seed=0)


def _task_cost(task, s: dict) -> float:
    w = task.weights()
    e = s["final_error_m"] / float(np.linalg.norm(task.goal_offset_m))
    return w.w1 * e * e + w.w2 * s["final_orientation_error_rad"] ** 2


@pytest.fixture
def task_cost():
    """The paper's task cost at the end of an execution, computed here from the task and
    ``summarize``'s record s of that execution: task_cost(task, s) = w1 (e / d0)^2 +
    w2 theta^2, e the cube centre's distance to the goal [m], d0 the start's [m] and theta
    ``summarize``'s final orientation error (the norm of the roll-pitch-yaw for the tasks
    that use it, without a goal yaw and turned by less than an eighth of a turn) [rad]
    (dimensionless)."""
    return _task_cost


@pytest.fixture
def b7_plan() -> np.ndarray:
    """The physical method's VSCM beta = 7 plan solved on MuJoCo, u (20, 7) N m
    (tests/data/README.md); a fresh array for each test."""
    return np.array(json.loads((DATA / "vscm_b7_mujoco_u.json").read_text())["u"])


@pytest.fixture
def script_module():
    """Loads a script of scripts/ by name as a module (its main guarded, nothing runs)."""
    import importlib.util

    def load(name: str):
        path = Path(__file__).resolve().parents[1] / "scripts" / f"{name}.py"
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod
    return load


@pytest.fixture
def script_error_line(script_module, capsys):
    """Runs a script's main(args) in-process expecting bad input: asserts exit 2, one line
    on stderr and nothing on stdout, and returns that line."""
    def run(name: str, args: list) -> str:
        with pytest.raises(SystemExit) as e:
            script_module(name).main(args)
        cap = capsys.readouterr()
        lines = cap.err.strip().splitlines()
        assert e.value.code == 2 and len(lines) == 1, cap.err
        assert cap.out == ""
        return lines[0]
    return run


@pytest.fixture
def sigint_raises():
    """SIGINT raises KeyboardInterrupt in the test, as at an interactive prompt: a process
    started in the background by a shell without job control inherits SIGINT ignored,
    and Python then installs no handler, so a signal the test raises would do nothing."""
    import signal

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


@pytest.fixture
def result_of_plan(tmp_path):
    """Writes a result directory tmp_path/result holding plan u (20, 7) N m for the paper's
    task at beta = 7 with the default settings (what ``robustness --result`` reads), and
    returns its path: result_of_plan(u)."""
    import json

    from drake_cito.result import TASK_VERSION
    from drake_cito.settings import Settings
    from drake_cito.task import Task
    from drake_cito.yaml_io import dump_yaml

    def write(u) -> Path:
        d = tmp_path / "result"
        d.mkdir()
        (d / "task.yaml").write_text(dump_yaml(Task(beta=7.0)))
        (d / "settings.yaml").write_text(dump_yaml(Settings()))
        np.savez(d / "trajectory.npz", u=u)
        (d / "result.json").write_text(json.dumps({"task_version": TASK_VERSION}))
        return d
    return write

