"""Sweeps: a grid of cases solved on Dask distributed, one result directory per case.

A case is one task (contact model, beta, goal offset) solved with one method on
one engine. Cases run as Dask tasks, one solve per worker process at a time
(each solve single-process: Settings.workers = 1). ``scheduler="local"`` starts a
LocalCluster on this machine; an address ("tcp://host:8786") connects to a running
scheduler, so the same sweep runs on a cluster (dask-jobqueue, Kubernetes, ...).

The sweep writes DIR/<case>/ (the result files of ``run``), DIR/sweep.csv (one row
per case: inputs, status, the paper's metrics, execution errors, times) and
DIR/sweep.png (execution error over the grid). A case that fails, a worker that dies
(KilledWorker) or a scheduler that goes away does not stop the sweep: each such case is a
row saying why (a case that raised leaves its traceback in DIR/<case>/error.log), and
sweep.csv and sweep.png are written; only when every case failed does the sweep end with
an error (RunError). A case is not solved again when its directory holds a finished result
(status met or not_met) of the same engine, method, task, settings and versions (task
format and drake_cito).

The case directories are written by the workers, and reproduce reads them back: on a
remote scheduler the workers and this process need a shared filesystem, with the output
directory at the same path on all of them.
"""

from __future__ import annotations

import csv
import dataclasses
import gc
import io
import itertools
import json
import time
from pathlib import Path

from drake_cito.errors import InputError, RunError, write_traceback
from drake_cito.result import write_text
from drake_cito.settings import ENGINES

COLUMNS = ("case", "contact_model", "beta", "goal_x_m", "goal_y_m", "engine", "method",
           "status", "error", "result_status", "solver_status", "discovery_status",
           "success", "task_success",
           "position_error_m", "orientation_error_rad", "physical_inaccuracy_Ns",
           "execution_error_m_drake", "execution_error_m_mujoco",
           "execution_orientation_error_rad_drake", "execution_orientation_error_rad_mujoco",
           "first_contact_time_s_drake", "first_contact_time_s_mujoco",
           "solve_time_s", "discovery_solve_time_s", "total_time_s")

INSTALL_HINT = "sweep needs Dask distributed: pip install \"drake_cito[cluster]\" " \
               "(or pip install -e \".[cluster]\" in a clone)"


#: The statuses (run.method_status) of a case that ran to its end; one that was
#: interrupted or had a stage fail is solved again.
FINISHED = ("met", "not_met")


def case_name(task, *, engine: str, method: str) -> str:
    """The case's directory name: contact model, beta, goal offset (x, y) [m], engine,
    method, e.g. "vscm_beta7.0_goal0.25_0.0_mujoco_paper". The numbers are written
    exactly (Python's shortest repr that reads back as the same float), so distinct cases
    have distinct names."""
    def exact(v) -> str:
        return repr(float(v) + 0.0)  # + 0.0: -0.0 is 0.0

    gx, gy = (exact(v) for v in task.goal_offset_m)
    return (f"{task.contact_model}_beta{exact(task.beta)}_goal{gx}_{gy}_{engine}_{method}")


def grid(base, *, betas, goal_offsets) -> list:
    """Tasks for every beta and goal offset (x, y) [m], from a base task."""
    from drake_cito.task import validate_task

    return [validate_task(dataclasses.replace(base, beta=float(b), goal_offset_m=[x, y]))
            for b, (x, y) in itertools.product(betas, goal_offsets)]


def _row(task, engine: str, method: str, status: str, info: dict | None, error: str = ""):
    row = {"case": case_name(task, engine=engine, method=method),
           "contact_model": task.contact_model, "beta": task.beta,
           "goal_x_m": task.goal_offset_m[0], "goal_y_m": task.goal_offset_m[1],
           "engine": engine, "method": method, "status": status, "error": error}
    if info:
        ex = info.get("execution", {})
        row.update({k: info.get(k) for k in (
            "solver_status", "success", "task_success", "position_error_m",
            "orientation_error_rad", "physical_inaccuracy_Ns", "solve_time_s",
            "total_time_s")})
        # status: the sweep's (solved, failed, ...); result_status: the method's outcome.
        row["result_status"] = info.get("status")
        # solve_time_s is the reported plan's stage's; discovery's solve beside it.
        row["discovery_status"] = info.get("discovery", info).get("solver_status")
        row["discovery_solve_time_s"] = info.get("discovery", info).get("solve_time_s")
        for e in ENGINES:
            row[f"execution_error_m_{e}"] = ex.get(e, {}).get("execution_error_m")
            row[f"execution_orientation_error_rad_{e}"] = ex.get(e, {}).get(
                "execution_orientation_error_rad")
            row[f"first_contact_time_s_{e}"] = ex.get(e, {}).get("first_contact_time_s")
    return row


def failure_line(e: BaseException) -> str:
    """A failure in one line: the exception's type and its message's first line."""
    first = (str(e).strip().splitlines() or [""])[0]
    return f"{type(e).__name__}: {first}"


def done_before(out: Path, task, settings, engine: str, method: str) -> dict | None:
    """The result.json in `out` if it is this case's, finished (status in FINISHED), with
    the same engine, method, task, settings, task format version and drake_cito version
    (as written by run), else None: the case is solved again."""
    from drake_cito import __version__
    from drake_cito.task import TASK_VERSION
    from drake_cito.yaml_io import dump_yaml

    try:
        info = json.loads((out / "result.json").read_text())
        same = (isinstance(info, dict) and info.get("status") in FINISHED
                and info.get("engine") == engine and info.get("method") == method
                and info.get("task_version") == TASK_VERSION
                and info.get("drake_cito_version") == __version__
                and (out / "task.yaml").read_text() == dump_yaml(task)
                and (out / "settings.yaml").read_text() == dump_yaml(settings))
    except (OSError, ValueError):  # missing, unreadable or not JSON: solve again
        return None
    return info if same else None


def solve_case(task, settings, engine: str, method: str, output: str) -> dict:
    """One case, as a Dask task runs it: never raises; the row says what happened (and
    output/error.log has the traceback of an error that is not bad input)."""
    try:
        import drake_cito  # noqa: F401  (BLAS threads)
        from drake_cito.run import run

        out = Path(output)
        settings = dataclasses.replace(settings, workers=1)
        info = done_before(out, task, settings, engine, method)
        if info is not None:
            return _row(task, engine, method, "done before", info)
        info = run(task=task, settings=settings, engine=engine, output=out, method=method,
                   progress=False)
        return _row(task, engine, method, "solved", info)
    except Exception as e:  # noqa: BLE001  (a failed case is a row, not the sweep's end)
        why = failure_line(e)
        if not isinstance(e, InputError):
            where = write_traceback(Path(output) / "error.log",
                                    f"sweep case {Path(output).name}", e)
            why += f" (traceback in {where})"
        return _row(task, engine, method, "failed", None, why)


def _client(scheduler: str, workers: int):
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise InputError(INSTALL_HINT) from None
    if scheduler == "local":
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        return Client(cluster), cluster
    return Client(scheduler), None


def run_cases(fn, cases: list, *, failed, scheduler: str = "local", workers: int = 2,
              done=None) -> list:
    """fn(*case) for each case (a tuple of fn's arguments) as one Dask task, on a
    LocalCluster of `workers` single-threaded worker processes (scheduler "local") or the
    scheduler at that address; returns the answers in the cases' order. fn should never
    raise (its answer says what went wrong); a task that ends in Dask's error (a killed
    worker, an unpicklable case) answers failed(case, why), and when the scheduler goes
    away every case not answered yet answers failed(case, "no answer: why"), why one
    line. done(n, answer), if given, is called as the n-th answer arrives (progress)."""
    if workers < 1:
        raise InputError(f"--workers must be >= 1, got {workers}")
    # Dask's scheduler and client run an event loop in a thread of this process. Were the
    # garbage collector to run there, it could destroy Drake objects (a Meshcat, say) made
    # in the main thread, which aborts the process: collect here, and not during the cases.
    gc.collect()
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        return _run_cases(fn, cases, failed, scheduler, workers, done)
    finally:
        if gc_was_enabled:
            gc.enable()


def _run_cases(fn, cases, failed, scheduler, workers, done):
    client, cluster = _client(scheduler, workers)
    answers = {}
    try:
        from distributed import as_completed

        futures = {client.submit(fn, *case, pure=False): i for i, case in enumerate(cases)}
        for n, fut in enumerate(as_completed(futures), 1):
            i = futures[fut]
            try:
                answers[i] = fut.result()
            except Exception as e:  # noqa: BLE001  (a killed worker, an unpicklable case)
                answers[i] = failed(cases[i], failure_line(e))
            if done is not None:
                done(n, answers[i])
    except Exception as e:  # noqa: BLE001  (the scheduler went away: the rest are rows too)
        lost = failure_line(e)
        for i, case in enumerate(cases):
            answers.setdefault(i, failed(case, f"no answer: {lost}"))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return [answers[i] for i in range(len(cases))]


def sweep(*, tasks: list, settings, engine: str, method: str, output: Path,
          scheduler: str = "local", workers: int = 2, progress: bool = True) -> list[dict]:
    """Solves every task; writes the case directories, sweep.csv and sweep.png; returns
    the rows (one per task, in order). Raises RunError, after writing both files, when
    every case failed."""
    output = Path(output)
    names = [case_name(t, engine=engine, method=method) for t in tasks]
    if len(set(names)) < len(names):
        raise InputError("the sweep lists a case twice (same model, beta and goal offset)")
    t0 = time.perf_counter()

    def done(i, row):
        if progress:
            ex = row.get(f"execution_error_m_{engine}")
            print(f"[sweep] {i}/{len(tasks)} {row['case']}: {row['status']}"
                  + (f", execution error {ex:.4f} m" if ex is not None else "")
                  + (f" ({row['error']})" if row["error"] else "")
                  + f"  {time.perf_counter() - t0:.0f} s", flush=True)

    cases = [(t, settings, engine, method, str(output / n)) for t, n in zip(tasks, names)]
    ordered = run_cases(
        solve_case, cases, scheduler=scheduler, workers=workers, done=done,
        failed=lambda case, why: _row(case[0], engine, method, "failed", None, why))
    output.mkdir(parents=True, exist_ok=True)
    write_text(output / "sweep.csv", to_csv(ordered))
    from drake_cito.plots import plot_sweep

    plot_sweep(ordered, engine, output / "sweep")
    failed = [r for r in ordered if r["status"] == "failed"]
    if failed and len(failed) == len(ordered):
        raise RunError(f"every case failed ({len(failed)} of {len(ordered)}; the first, "
                       f"{failed[0]['case']}: {failed[0]['error']}) -> "
                       f"{output / 'sweep.csv'}")
    return ordered


def to_csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in COLUMNS})
    return buf.getvalue()
