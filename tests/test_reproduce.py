"""The reproduction's cases as a sweep: a failed case is named, the others are tabled."""

import csv
import io
import json

import pytest

from drake_cito.reproduce import BETAS, MODELS, run_cases, tables
from drake_cito.settings import Settings


def _result(model: str, beta: float) -> dict:
    """A made-up result.json of one case; every number says which case it is
    (position error 0.0MB: M the model's index + 1, B = beta)."""
    i = MODELS.index(model) + 1
    return {"physical_inaccuracy_Ns": 0.1 * i, "position_error_m": i / 100 + beta / 1000,
            "orientation_error_rad": 0.01 * i, "solve_time_s": 10.0 * i,
            "phi0": {7.0: 0.11, 6.0: 0.17, 5.0: 0.30}[beta],
            "final_object_position_W": [1.229, 0.0, 0.097],
            "execution": {e: {"execution_error_m": 0.02 * i} for e in ("drake", "mujoco")}}


def _fake_sweep(failing):
    """sweep's stand-in: writes each case's result.json, except for the (model, beta)
    in `failing`, whose rows say they failed."""
    from drake_cito.result import write_text
    from drake_cito.sweep import case_name

    def sweep(*, tasks, settings, engine, method, output, scheduler, workers):
        rows = []
        for t in tasks:
            name = case_name(t, engine=engine, method=method)
            if (t.contact_model, t.beta) in failing:
                rows.append({"case": name, "status": "failed", "error": "KilledWorker: x"})
                continue
            (output / name).mkdir(parents=True)
            write_text(output / name / "result.json",
                       json.dumps(_result(t.contact_model, t.beta)))
            rows.append({"case": name, "status": "solved", "error": ""})
        return rows
    return sweep


def test_a_failed_case_is_named_and_the_others_are_tabled(tmp_path, monkeypatch):
    """One of the nine cases fails: run_cases used to raise and no table was written.
    Now the eight results are tabled, the failed case is named at the top, its cells
    read "failed" (empty in the CSV), and the findings, which compare all nine, are not
    judged."""
    import drake_cito.sweep

    monkeypatch.setattr(drake_cito.sweep, "sweep", _fake_sweep({("scm", 6.0)}))
    res = run_cases(engine="mujoco", output=tmp_path, settings=Settings())
    assert set(res) == {(m, b) for m in MODELS for b in BETAS} - {("scm", 6.0)}
    md, table_csv = tables(res, "mujoco")
    lines = md.splitlines()
    assert lines[2] == "**1 of the nine cases failed** (sweep.csv says why): SCM beta = 6."
    # Table II, beta = 6: the paper's value beside ours, SCM's ours failed.
    assert "| 0.17 | 6 | 0.170 | 0.1979 | 0.016 | 0.0318 | failed | 0.0291 | 0.036 |" in lines
    assert "| 6 | 0.02 | 0.02 | failed | failed | 0.06 | 0.06 |" in lines  # executions
    assert "Not judged: they compare all nine cases, and 1 failed." in lines
    assert "| finding | held here | evidence |" not in lines
    rows = list(csv.reader(io.StringIO(table_csv)))
    scm6 = [r for r in rows if r[1] == "6.0" and r[2] in ("scm", "scm drake", "scm mujoco")]
    assert len(scm6) == 6 and all(r[4] == "" for r in scm6)
    assert [r[4] for r in rows if r[:3] == ["position_error_m", "6.0", "vscm"]] == ["0.036"]


def test_all_nine_cases_are_tabled_with_the_findings(tmp_path, monkeypatch):
    import drake_cito.sweep

    monkeypatch.setattr(drake_cito.sweep, "sweep", _fake_sweep(set()))
    res = run_cases(engine="mujoco", output=tmp_path, settings=Settings())
    md, table_csv = tables(res, "mujoco")
    assert "failed" not in md and "| finding | held here | evidence |" in md
    assert sum(r[0] == "finding" for r in csv.reader(io.StringIO(table_csv))) == 5


@pytest.mark.parametrize("phi0_from", ["cccm", "vscm"])
def test_phi0_comes_from_any_solved_case_of_its_beta(phi0_from):
    """phi0 depends on beta alone: with VSCM's case failed it is read from another."""
    res = {(m, b): _result(m, b) for m in MODELS for b in BETAS}
    del res[("vscm" if phi0_from == "cccm" else "cccm", 5.0)]
    md, _ = tables(res, "mujoco")
    assert "| 0.3 | 5 | 0.300 | 0.0373 |" in md


def test_the_command_exits_1_when_a_case_failed(tmp_path, monkeypatch, capsys):
    """`drake-cito reproduce` writes its tables when a case failed, but the reproduction
    is not whole: one line on stderr naming the count, and exit 1 (not 0)."""
    import drake_cito.reproduce
    import drake_cito.sweep
    from drake_cito.cli import main

    monkeypatch.setattr(drake_cito.sweep, "sweep", _fake_sweep({("scm", 6.0)}))
    monkeypatch.setattr(drake_cito.reproduce, "figures", lambda *a, **k: None)
    code = main(["reproduce", "--engine", "mujoco", "--output", str(tmp_path / "r")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and (tmp_path / "r" / "table.md").is_file()
    assert err == ["drake-cito reproduce: 1 of the nine cases failed (table.md names them)"]
