"""Methods: the stages a solve runs, in order.

* paper: discovery only, the published program as it is;
* physical: discovery, then reach, polish and robust with the virtual force off,
  so that the plan ends optimized on the engines' real contact dynamics.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from drake_cito.stages.base import Plan, StageContext, StageRecord
from drake_cito.stages.discovery import Discovery
from drake_cito.stages.physical import robust_stage, search_stages

METHODS = ("physical", "paper")


@dataclass
class MethodOutcome:
    """The plan a method ends with and the log of its stages."""

    plan: Plan
    discovery: Discovery        # the paper's program and its solution
    records: list = field(default_factory=list)  # StageRecord per stage, in order
    produced_by: str = "discovery"  # the stage whose plan is reported
    interrupted: bool = False

    def stages_json(self) -> list[dict]:
        return [asdict(r) for r in self.records]


def run_method(*, method: str, task, settings, engine: str, log_file=None,
               progress=None, say: bool = True) -> MethodOutcome:
    """Runs the method's stages on the engine ("drake" or "mujoco").

    physical: after discovery, `settings.physical.starts` independent starts of reach
    and polish (sampler seeds 0, 1, ...; the next start is left out once one is within
    start_margin of the task's tolerances), the best polished plan, then robust.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    ctx = StageContext(task=task, settings=settings, engine=engine, progress=say)
    try:
        return _run(method, ctx, log_file, progress)
    finally:
        ctx.close()


def _run(method: str, ctx: StageContext, log_file, progress) -> MethodOutcome:
    task, settings = ctx.task, ctx.settings
    discovery = Discovery(log_file=log_file, progress=progress)
    plan, record = discovery.run(None, ctx)
    out = MethodOutcome(plan=plan, discovery=discovery, records=[record],
                        interrupted=record.status == "interrupted")
    if method == "paper" or out.interrupted:
        return out
    cfg = settings.physical
    best = None  # (cost, plan, stage name)
    for seed in range(cfg.starts):
        start_plan, name = plan, "discovery"
        for stage in search_stages(settings, seed):
            start_plan, name, record = _run_stage(stage, start_plan, name, ctx, out, seed)
            if record.status in ("interrupted", "failed"):
                break
        if name != "discovery" and (best is None or record.cost_after < best[0]):
            best = (record.cost_after, start_plan, name)
        if out.interrupted or (best is not None and _good_enough(record, task, cfg)):
            break
    if best is not None:
        out.plan, out.produced_by = best[1], best[2]
    if cfg.robust and not out.interrupted and best is not None:
        _run_stage(robust_stage(settings), out.plan, out.produced_by, ctx, out, None)
    return out


def _good_enough(record: StageRecord, task, cfg) -> bool:
    """Whether a polished plan is within start_margin of the task's tolerances."""
    m = cfg.start_margin
    return bool(record.position_error_m) and all(
        v <= m * task.success_tolerance_m for v in record.position_error_m.values()) and all(
        v <= m * task.orientation_tolerance_rad for v in record.orientation_error_rad.values())


def _run_stage(stage, plan: Plan, produced_by: str, ctx: StageContext, out: MethodOutcome,
               seed):
    """Runs one stage; a failure is recorded and leaves the plan as it was."""
    label = stage.name if seed is None else f"{stage.name}[{seed}]"
    ctx.say(f"[{label}] from the plan of {produced_by}")
    try:
        new_plan, record = stage.run(plan, ctx)
    except Exception as e:  # a stage that fails leaves the best plan so far
        record = StageRecord(name=stage.name, status="failed", note=f"{type(e).__name__}: {e}")
        new_plan = None
    record.start = seed
    out.records.append(record)
    if record.status == "interrupted":
        out.interrupted = True
    if new_plan is None or record.status == "skipped":
        return plan, produced_by, record
    if stage.name == "robust":
        out.plan, out.produced_by = new_plan, label
    if record.position_error_m:
        errs = ", ".join(f"{n} {v:.4f} m" for n, v in record.position_error_m.items())
        ctx.say(f"[{label}] {record.status} in {record.time_s:.1f} s: executed, the cube "
                f"ends {errs} from the goal")
    return new_plan, label, record
