"""The method's outcome: which stages count as failed, and when a result is a success."""

import pytest

from drake_cito.method import MethodOutcome
from drake_cito.run import method_status, method_success
from drake_cito.stages.base import Plan, StageRecord


def _outcome(*records):
    return MethodOutcome(plan=Plan(u=None), discovery=None, records=list(records))


def test_a_solvers_own_failed_outcome_is_not_a_failed_stage():
    # SNOPT's info 13 or Ipopt's local infeasibility end a discovery with status "failed":
    # the solver's outcome, not a stage that raised; only the latter is stage_failed.
    solver_failed = StageRecord(name="discovery", status="failed", label="discovery")
    raised = StageRecord(name="robust", status="failed", label="robust[0]", raised=True)
    assert _outcome(solver_failed).failed == []
    assert _outcome(solver_failed, raised).failed == [raised]


@pytest.mark.parametrize("method", ["paper", "physical"])
def test_a_stage_that_raised_or_an_interrupt_is_never_a_success(method):
    good = dict(solver_success=True, task_success=True, virtual_force=method == "paper")
    assert method_success(method, **good, interrupted=False, failed=False)
    assert not method_success(method, **good, interrupted=False, failed=True)
    assert not method_success(method, **good, interrupted=True, failed=False)


def test_each_method_is_judged_by_its_own_criterion():
    # paper: the solver's success, whatever the execution; physical: the execution's task
    # criteria, for a plan without the virtual force, whatever the solver said.
    kw = dict(interrupted=False, failed=False)
    assert method_success("paper", solver_success=True, task_success=False,
                          virtual_force=True, **kw)
    assert not method_success("paper", solver_success=False, task_success=True,
                              virtual_force=True, **kw)
    assert method_success("physical", solver_success=False, task_success=True,
                          virtual_force=False, **kw)
    assert not method_success("physical", solver_success=True, task_success=False,
                              virtual_force=False, **kw)
    # discovery's plan reported by the physical method (every later stage failed): the
    # virtual force pushed it, so it is no physical success even if it executes well.
    assert not method_success("physical", solver_success=True, task_success=True,
                              virtual_force=True, **kw)


def test_the_status_names_the_outcome():
    assert method_status(interrupted=True, failed=[{}], success=False) == "interrupted"
    assert method_status(interrupted=False, failed=[{}], success=False) == "stage_failed"
    assert method_status(interrupted=False, failed=[], success=True) == "met"
    assert method_status(interrupted=False, failed=[], success=False) == "not_met"
