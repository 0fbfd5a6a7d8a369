"""Methods: the stages a solve runs, in order.

* paper: discovery only, the published program as it is;
* physical: discovery, then reach, polish and robust with the virtual force off,
  so that the plan ends optimized on the engines' real contact dynamics.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from drake_cito.stages.base import Plan, StageContext
from drake_cito.stages.discovery import Discovery
from drake_cito.stages.physical import physical_stages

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
    """Runs the method's stages on the engine ("drake" or "mujoco")."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    ctx = StageContext(task=task, settings=settings, engine=engine, progress=say)
    discovery = Discovery(log_file=log_file, progress=progress)
    plan, record = discovery.run(None, ctx)
    out = MethodOutcome(plan=plan, discovery=discovery, records=[record],
                        interrupted=record.status == "interrupted")
    if method == "paper" or out.interrupted:
        return out
    for stage in physical_stages(settings):
        ctx.say(f"[{stage.name}] from the plan of {out.produced_by}")
        try:
            new_plan, record = stage.run(plan, ctx)
        except Exception as e:  # a stage that fails leaves the best plan so far
            from drake_cito.stages.base import StageRecord

            out.records.append(StageRecord(name=stage.name, status="failed",
                                           note=f"{type(e).__name__}: {e}"))
            break
        out.records.append(record)
        if record.status != "skipped":
            plan, out.plan, out.produced_by = new_plan, new_plan, stage.name
        if record.status == "interrupted":
            out.interrupted = True
            break
        if record.position_error_m:
            errs = ", ".join(f"{n} {v:.4f} m" for n, v in record.position_error_m.items())
            ctx.say(f"[{stage.name}] {record.status} in {record.time_s:.1f} s: executed, "
                    f"the cube ends {errs} from the goal")
    return out
