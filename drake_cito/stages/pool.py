"""Worker processes for batches of rollouts and for the steps of a sensitivity pass.

Each worker builds the engines of one task once, on first use, and keeps them for
the pool's lifetime; a batch is split in contiguous chunks, one per worker, and the
results come back in order. No result depends on the chunks: an execution starts from a
reset engine, a linearised control step from its forward pass's state and warm start.
Processes are spawned (not forked): Drake and MuJoCo are initialised afresh in each.
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from drake_cito.rollout import linearize_steps

_ENGINES: dict = {}
_WORLDS: dict = {}
_SCENE: tuple = ()


def available_cores() -> int:
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _init(task, settings, parent_pid: int):
    global _SCENE
    import signal
    import threading

    import drake_cito  # noqa: F401  (limits BLAS threads before numpy is used)

    # Ctrl-C is the parent's to handle: it ends the stage and keeps the best plan.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _SCENE = (task, settings)
    # A parent killed from outside (SIGTERM, SIGKILL) cannot shut the pool down; the
    # worker would wait for work forever. It leaves once it has been orphaned.
    threading.Thread(target=_exit_with_parent, args=(parent_pid,), daemon=True).start()


def _exit_with_parent(parent_pid: int, period_s: float = 1.0) -> None:
    import time

    while os.getppid() == parent_pid:
        time.sleep(period_s)
    os._exit(0)


def _engine(name: str):
    from drake_cito.engines import make_engine

    if name not in _ENGINES:
        _ENGINES[name] = make_engine(name, *_SCENE)
    return _ENGINES[name]


def _build(name: str) -> int:
    """Builds this worker's engine `name` now; its process id."""
    _engine(name)
    return os.getpid()


def _built() -> tuple[int, list[str]]:
    """This worker's process id and the engines it has built (a diagnostic)."""
    return os.getpid(), sorted(_ENGINES)


def _execute(args):
    name, U, spc = args
    e = _engine(name)
    x0 = e.initial_state()
    return [e.execute(u, steps_per_control=spc, x0=x0) for u in U]


def _final_states(args):
    """World.final_state of the plans U (S, N, 7) in the worlds of `samples` (built on
    this worker's first use of each, then kept): (S, len(samples), 27)."""
    name, samples, U = args
    from drake_cito.control.world import make_scene_world

    worlds = []
    for s in samples:
        key = (name, repr(s))
        if key not in _WORLDS:
            _WORLDS[key] = make_scene_world(name, task=_SCENE[0], settings=_SCENE[1], sample=s)
        worlds.append(_WORLDS[key])
    return np.array([[w.final_state(u) for w in worlds] for u in U]).reshape(
        len(U), len(worlds), -1)


def _linearize(args):
    name, *rest, stride = args
    return linearize_steps(_engine(name), *rest, stride=stride)


class RolloutPool:
    """A pool of `workers` processes for one task and settings."""

    def __init__(self, task, settings, workers: int):
        if workers < 2:
            raise ValueError(f"workers must be >= 2 for a pool, got {workers}")
        self.workers = int(workers)
        self._pool = ProcessPoolExecutor(
            max_workers=self.workers, mp_context=multiprocessing.get_context("spawn"),
            initializer=_init, initargs=(task, settings, os.getpid()))
        self._starting: dict = {}  # engine name: start's builds

    def start(self, engine: str) -> None:
        """Spawns the workers a sensitivity pass uses beside this process (workers - 1;
        the executor spawns a process per job while none is idle) and has them build
        `engine` now, without waiting: the caller builds its own meanwhile. Otherwise
        the first pass pays for both (about 0.5 s with MuJoCo). ``wait_started`` waits
        for it. A batch that needs more workers spawns them as before. The executor gives
        a job to whichever worker is free: a worker may take two builds and leave another
        to build on its first job, which costs time only."""
        if engine not in self._starting:
            self._starting[engine] = [self._pool.submit(_build, engine)
                                      for _ in range(self.workers - 1)]

    def wait_started(self) -> None:
        """Waits for ``start``'s builds (none: returns at once)."""
        for builds in self._starting.values():
            for f in builds:
                f.result()

    def execute(self, engine: str, U: np.ndarray, *, steps_per_control: int) -> list[dict]:
        """Engine.execute of each plan in U (S, N, 7), in order."""
        chunks = [c for c in np.array_split(np.asarray(U, dtype=float), self.workers) if len(c)]
        out = []
        for part in self._pool.map(_execute, [(engine, c, steps_per_control) for c in chunks]):
            out += part
        return out

    def final_states(self, engine: str, samples: list, U: np.ndarray) -> np.ndarray:
        """``World.final_state`` of each plan in U (S, N, 7) in the perturbed world of each
        sample, shape (S, len(samples), 27). The samples are split in contiguous chunks,
        one job per chunk; a worker builds the world of a sample the first time a job
        brings it one and keeps it (the executor may give a worker any chunk, so each
        worker may build every world once)."""
        U = np.asarray(U, dtype=float)
        bounds = np.linspace(0, len(samples), self.workers + 1).astype(int)
        jobs = [(engine, samples[a:b], U) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
        return np.concatenate(list(self._pool.map(_final_states, jobs)), axis=1)

    def linearize(self, engine: str, contact, states, u, p, warm_starts, *,
                  local=None, stride: int = 1) -> list:
        """``rollout.linearize_steps`` of a forward pass (states (N m + 1, nx), u (N, 7)
        [N m], p (N,), warm_starts (N,)), its N control steps split in `workers`
        contiguous chunks, each a job: the same StepResults, in order, to the bit, as
        one process gives (each control step starts from its own state and warm start).

        local: this process's own Engine of that name; it then takes the first chunk
        itself while the pool works on the others. stride: ``linearize_steps``'. The
        workers' engines are the pool's settings' (the contact-implicit MPC's planner, at
        its own step, takes no pool).
        """
        N = len(u)
        m = (len(states) - 1) // N
        bounds = np.linspace(0, N, self.workers + 1).astype(int)
        jobs = [(engine, contact, states[a * m:b * m + 1], u[a:b], p[a:b], warm_starts[a:b],
                 stride) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
        futures = [self._pool.submit(_linearize, job) for job in jobs[local is not None:]]
        out = (linearize_steps(local, *jobs[0][1:-1], stride=stride) if local is not None
               else [])
        for f in futures:
            out += f.result()
        return out

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._starting = {}
