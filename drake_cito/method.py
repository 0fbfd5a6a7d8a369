"""Methods: the stages a solve runs, in order.

* paper: discovery only, the published program as it is;
* physical: discovery, then reach, polish and robust with the virtual force off,
  so that the plan ends optimized on the engines' real contact dynamics.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

from drake_cito.errors import log_path, write_traceback
from drake_cito.stages.base import Plan, StageContext, StageRecord
from drake_cito.stages.discovery import Discovery
from drake_cito.stages.physical import assess, robust_stage, search_stages, within_tolerances

METHODS = ("physical", "paper")


@dataclass
class MethodOutcome:
    """The plan a method ends with and the log of its stages."""

    plan: Plan
    discovery: Discovery        # the paper's program and its solution
    records: list = field(default_factory=list)  # StageRecord per stage, in order
    produced_by: str = "discovery"  # the label of the stage whose plan is reported
    interrupted: bool = False
    # The controls u (N, 7) each stage returned, by label ("discovery", "polish[1]", ...)
    stage_plans: dict = field(default_factory=dict)
    # The file a stage that raises appends its traceback to (None: errors.log_path())
    error_log: Path | None = None

    def stages_json(self) -> list[dict]:
        return [asdict(r) for r in self.records]

    @property
    def plan_record(self) -> StageRecord:
        """The record of the stage that made the reported plan."""
        return [r for r in self.records if r.label == self.produced_by][-1]

    @property
    def failed(self) -> list[StageRecord]:
        """The stages that raised (their plans were left out)."""
        return [r for r in self.records if r.raised]


def run_method(*, method: str, task, settings, engine: str, log_file=None,
               error_log: Path | None = None, progress=None,
               say: bool = True) -> MethodOutcome:
    """Runs the method's stages on the engine ("drake" or "mujoco").

    physical: after discovery, `settings.physical.starts` independent starts of reach
    and polish (sampler seeds 0, 1, ...; start PhysicalSettings.alternative_discovery_start
    from an alternative discovery: the paper's program on the search engine with the other
    solver), each polished plan assessed in both engines
    (the next start is left out once one is within start_margin of the tolerances),
    the best of them, then robust unless that plan is within target_margin of the
    tolerances already (robust itself ends there); a robust run that ends outside the
    tolerances is followed by one from the next best start (up to robust_starts), and
    the best robust plan by its cost is reported.

    Ctrl-C (KeyboardInterrupt) anywhere after discovery's first evaluation ends the method
    with ``interrupted`` and the best plan so far: an interrupted stage's plan counts as its
    start's (assessed like any other); before that evaluation there is no plan and the
    KeyboardInterrupt propagates.

    A stage that raises (any Exception: a bug as much as a failed engine) is recorded as
    failed and the method goes on from the plan it was given: one line on stderr names the
    error and `error_log` (default errors.log_path()), which gets its traceback.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    ctx = StageContext(task=task, settings=settings, engine=engine, progress=say)
    closing_interrupted = False
    try:
        out = _run(method, ctx, log_file, progress, error_log)
    finally:
        try:
            ctx.close()
        except KeyboardInterrupt:  # while the pool shuts down: the plan stands
            closing_interrupted = True
    out.interrupted = out.interrupted or closing_interrupted
    return out


def _run(method: str, ctx: StageContext, log_file, progress, error_log) -> MethodOutcome:
    discovery = Discovery(log_file=log_file, progress=progress)
    plan, record = discovery.run(None, ctx)
    out = MethodOutcome(plan=plan, discovery=discovery, records=[record],
                        interrupted=record.status == "interrupted",
                        stage_plans={"discovery": plan.u}, error_log=error_log)
    if method == "paper" or out.interrupted:
        return out
    try:
        _physical(ctx, out, plan)
    except KeyboardInterrupt:  # between stages, in an assessment or a contact check
        out.interrupted = True
    if out.interrupted:
        ctx.warn(f"interrupted; the plan so far is {out.produced_by}'s")
    return out


def _physical(ctx: StageContext, out: MethodOutcome, plan: Plan) -> None:
    """The physical stages after discovery; `out` holds the best plan so far throughout."""
    settings = ctx.settings
    cfg = settings.physical
    starts = []  # (robust cost, plan, label, assessment, seed) per polished start
    for seed in range(cfg.starts):
        start_plan, name = plan, "discovery"
        if seed == cfg.alternative_discovery_start:
            start_plan, name = _alternative_discovery(ctx, out, seed)
            if start_plan is None:
                if out.interrupted:
                    break
                continue
        for stage in search_stages(settings, seed):
            start_plan, name, record = _run_stage(stage, start_plan, name, ctx, out, seed)
            if not starts and not start_plan.virtual_force:
                # Until a start is assessed, the latest plan of the stages stands (each
                # is no worse than the one it was given, under its own objective).
                out.plan, out.produced_by = start_plan, name
            if record.status in ("interrupted", "failed"):
                break
        if name in ("discovery", "discovery_alt"):
            if out.interrupted:
                break
            continue
        # The starts are compared on the robust yardstick: both engines, each cost
        # weighed by its engine's tolerances (stages/objective.py; one rollout each). An
        # interrupted stage's plan is assessed too: it may be the best so far.
        score = assess(start_plan, ctx)
        record.assessment = score
        ctx.say(f"[{name}] in both engines: " + ", ".join(
            f"{n} {v:.4f} m" for n, v in score["position_error_m"].items()))
        starts.append((score["cost"], start_plan, name, score, seed))
        starts.sort(key=lambda s: s[0])
        out.plan, out.produced_by = starts[0][1], starts[0][2]
        if out.interrupted or _good_enough(score, ctx, cfg):
            break
    if not starts:
        return
    best_cost = starts[0][0]
    # With perturbed scenes the nominal errors do not say the plan is robust: it runs.
    if not cfg.robust or out.interrupted or (not cfg.robust_scenes and _good_enough(
            starts[0][3], ctx, cfg, margin=cfg.target_margin)):
        return
    # Robust from the best start; while its plan misses the tolerances, from the next.
    for _, start_plan, name, _, seed in starts[:cfg.robust_starts]:
        new_plan, label, record = _run_stage(robust_stage(settings), start_plan, name, ctx,
                                             out, seed)
        if label == name:  # failed: the plans so far stand
            break
        if record.cost_after < best_cost:
            best_cost, out.plan, out.produced_by = record.cost_after, new_plan, label
        if out.interrupted or _good_enough(
                {"position_error_m": record.position_error_m,
                 "orientation_error_rad": record.orientation_error_rad}, ctx, cfg,
                margin=1.0):
            break


def _alternative_discovery(ctx: StageContext, out: MethodOutcome, seed: int):
    """The paper's program on the search engine with the other solver (SNOPT <-> Ipopt):
    a different plan to start from. Returns (plan, label) or (None, None)."""
    other = "ipopt" if ctx.settings.solver.solver == "snopt" else "snopt"
    search = ctx.settings.physical.search_engine
    engine = ctx.engine_name if search == "solving" else search
    stage = Discovery(engine=engine, solver=other, name="discovery_alt")
    ctx.say(f"[discovery_alt] the paper's program on {engine} with {other}")
    try:
        plan, record = stage.run(None, ctx)
    except Exception as e:  # noqa: BLE001  (no alternative; the other starts stand)
        note, line = _raised(ctx, out, "discovery_alt", e)
        out.records.append(StageRecord(name="discovery_alt", status="failed", raised=True,
                                       label="discovery_alt", note=note, start=seed))
        ctx.warn(f"{line}; the other starts stand")
        return None, None
    record.start = seed
    out.records.append(record)
    if record.status == "interrupted":
        out.interrupted = True
        return None, None
    out.stage_plans["discovery_alt"] = plan.u
    return plan, "discovery_alt"


def _good_enough(score: dict, ctx: StageContext, cfg, margin: float | None = None) -> bool:
    """Whether a plan's execution is within `margin` (default cfg.start_margin) of the
    task's tolerances in every engine assessed."""
    m = cfg.start_margin if margin is None else margin
    return within_tolerances(score["position_error_m"], score["orientation_error_rad"],
                             ctx, m)


def _run_stage(stage, plan: Plan, produced_by: str, ctx: StageContext, out: MethodOutcome,
               seed):
    """Runs one stage; a failure is recorded and leaves the plan as it was."""
    label = stage.name if seed is None else f"{stage.name}[{seed}]"
    ctx.say(f"[{label}] from the plan of {produced_by}")
    try:
        new_plan, record = stage.run(plan, ctx)
    except Exception as e:  # noqa: BLE001  (a stage that fails leaves the best plan so far)
        note, line = _raised(ctx, out, label, e)
        record = StageRecord(name=stage.name, status="failed", note=note, raised=True)
        new_plan = None
        ctx.warn(f"{line}; going on from the plan of {produced_by}")
    record.start, record.label = seed, label
    out.records.append(record)
    if record.status == "interrupted":
        out.interrupted = True
    if new_plan is None or record.status == "skipped":
        return plan, produced_by, record
    out.stage_plans[label] = new_plan.u
    if record.position_error_m:
        errs = ", ".join(f"{n} {v:.4f} m" for n, v in record.position_error_m.items())
        ctx.say(f"[{label}] {record.status} in {record.time_s:.1f} s: executed, the cube "
                f"ends {errs} from the goal")
    return new_plan, label, record


def _raised(ctx: StageContext, out: MethodOutcome, label: str, error: Exception):
    """A stage that raised: its traceback appended to out.error_log (errors.log_path()
    without one; on stderr if neither can be written). Returns (the record's note, the
    one-line warning naming the error and where its traceback is)."""
    import traceback

    task = ctx.task
    where = write_traceback(
        out.error_log or log_path(),
        f"stage {label} ({task.contact_model} beta={task.beta:g} on {ctx.engine_name})", error)
    if where.startswith("stderr"):
        traceback.print_exception(error)
    note = f"{type(error).__name__}: {error}"
    first = (str(error).strip().splitlines() or [""])[0]
    return note, (f"stage {label} failed ({type(error).__name__}: {first}; the traceback is "
                  f"in {where})")
