"""How a DDP solve ends: converged (the first-order condition of the box-constrained
problem) against stalled (the cost stopped falling), and a Ctrl-C at each point of the
solve, in the solver and at the command line."""

import signal

import numpy as np
import pytest

from drake_cito.solvers import ddp


def _quadratic(*, true_curvature, model_curvature, N=5, nw=2):
    """J = sum_li (T / 2) (w_li - 0.5)^2, T the true curvature, from w = 0 with |w| <= 1
    and no dynamics; the linearisation has the exact gradient but a control Hessian of
    model_curvature."""
    n = 2

    def forward(policy):
        xs, W = np.zeros((N + 1, n)), np.zeros((N, nw))
        for l in range(N):
            W[l] = policy(l, xs[l])
        return ddp.Trajectory(xs=xs, w=W,
                              cost=float(0.5 * true_curvature * np.sum((W - 0.5) ** 2)))

    def linearize(traj):
        return _static(true_curvature * (traj.w - 0.5), model_curvature)

    return ddp.DdpProblem(forward=forward, linearize=linearize,
                          difference=lambda x, r: x - r, lo=-np.ones(nw), hi=np.ones(nw))


def _static(cw, cww=1.0, n=2):
    """The linearisation of a problem without dynamics (B = 0): the gradient is cw (N, nw)."""
    N, nw = cw.shape
    return ddp.Linearization(
        A=np.repeat(np.eye(n)[None], N, 0), B=np.zeros((N, n, nw)), cy=np.zeros((N, n)),
        cw=np.asarray(cw, float), cyy=np.zeros((N, n, n)), cyw=np.zeros((N, n, nw)),
        cww=np.repeat(cww * np.eye(nw)[None], N, 0), cx=np.zeros(n), cxx=np.zeros((n, n)))


@pytest.mark.parametrize("w, grad, expected", [
    (0.0, -0.2, 0.2),   # free: |dJ/dw|
    (1.0, -2.0, 0.0),   # at its upper bound, descent (-dJ/dw) out of the box: nothing
    (1.0, 2.0, 2.0),    # at its upper bound, descent into it: the step to the other bound
    (-1.0, -12.0, 2.0),  # at its lower bound, descent into it: capped at the box's width
])
def test_the_projected_gradient_counts_only_what_points_into_the_box(w, grad, expected):
    lo, hi = -np.ones(1), np.ones(1)
    assert ddp.projected_gradient(_static(np.array([[grad]])), np.array([[w]]), lo,
                                  hi) == pytest.approx(expected, abs=1e-15)


def test_five_steps_that_gain_little_with_a_large_gradient_are_a_stall():
    """A model of half the true curvature: each full step jumps across the minimum and
    lands at (1 - 5e-4)^2 of the cost, accepted (its decrease is 5e-4 of the predicted
    one, above ARMIJO), so mu falls and the model keeps predicting about twice the cost.
    The window rule fires after five such steps (together 0.5 % of the cost, under the
    tolerance of 1 %) with the projected gradient at the box's width: a stall, not a
    minimum. (It reported "converged".)"""
    prob = _quadratic(true_curvature=(2 - 5e-4) * 1e8, model_curvature=1e8)
    res = ddp.solve(prob, np.zeros((5, 2)), max_iterations=50, cost_tolerance=1e-2,
                    gradient_tolerance=1e-4)
    costs = [c for (_, _, c) in res.history]
    assert len(costs) == ddp.WINDOW + 1 and all(a > b for a, b in zip(costs, costs[1:]))
    assert costs[0] - costs[-1] < 1e-2 * costs[0]
    assert [a for (_, _, a, *_) in res.log] == [1.0] * ddp.WINDOW  # full steps, all accepted
    assert res.status == "stalled" and res.gradient > 1.0


def test_the_least_regularized_model_seeing_no_gain_is_a_stall():
    """A model 5e4 times too curved: mu falls to MU_MIN in four full steps that each gain
    little, and at MU_MIN the model predicts less than the tolerance while the projected
    gradient is still about 1 (the start's): a stall. (It reported "converged".)"""
    prob = _quadratic(true_curvature=2.0, model_curvature=1e5)
    res = ddp.solve(prob, np.zeros((5, 2)), max_iterations=50, cost_tolerance=1e-3,
                    gradient_tolerance=1e-4)
    _, mu, step, cost, predicted, gradient = res.log[-1]
    assert len(res.history) == ddp.WINDOW  # four accepted steps: not the window rule
    assert mu == ddp.MU_MIN and step == 0.0 and predicted < 1e-3 * cost
    assert res.status == "stalled" and res.gradient == gradient > 0.9


def test_a_ddp_solve_that_barely_moves_from_zero_torques_is_no_success(monkeypatch):
    """The paper's program (MuJoCo SCM, beta = 7) with a linearisation whose control
    Hessian is 1e5 larger than the program's: the steps are tiny, the solve stops with the
    cost within 0.2 % of the zero-torque plan's. A stall before any progress: no success
    (it reported "converged" and success before)."""
    from drake_cito.solve import solve
    from drake_cito.solvers.program_ddp import ProgramDdp

    plain = ProgramDdp.linearize

    def too_curved(self, traj):
        lin = plain(self, traj)
        lin.cww = lin.cww + 1e5 * np.eye(lin.cww.shape[1])
        return lin

    monkeypatch.setattr(ProgramDdp, "linearize", too_curved)
    problem = _program("scm", beta=7.0)
    sol = solve(problem)
    start = problem.stats.history[0][2]
    assert sol.cost > 0.99 * start
    assert sol.status == "stalled" and not sol.success
    assert "projected gradient" in sol.solver_message


def _program(model, beta=7.0):
    from drake_cito.engines import make_engine
    from drake_cito.program import Problem
    from drake_cito.settings import Settings, SolverSettings
    from drake_cito.task import Task

    task = Task(beta=beta, contact_model=model)
    settings = Settings(workers=1, solver=SolverSettings(solver="ddp"))
    return Problem(task, settings, make_engine("mujoco", task, settings))


# -- Ctrl-C ----------------------------------------------------------------------------


def _interrupting(prob, at: int):
    """prob whose forward raises KeyboardInterrupt on its call number `at` (1: the start)."""
    calls = []

    def forward(policy):
        calls.append(1)
        if len(calls) == at:
            raise KeyboardInterrupt
        return prob.forward(policy)

    return ddp.DdpProblem(forward=forward, linearize=prob.linearize,
                          difference=prob.difference, lo=prob.lo, hi=prob.hi)


def _solve(prob, progress=None):
    return ddp.solve(prob, np.zeros((5, 2)), max_iterations=50, cost_tolerance=1e-3,
                     gradient_tolerance=1e-4, progress=progress)


def test_ctrl_c_within_the_first_rollout_propagates():
    with pytest.raises(KeyboardInterrupt):
        _solve(_interrupting(_quadratic(true_curvature=2.0, model_curvature=3.0), at=1))


def test_ctrl_c_once_the_first_rollout_has_ended_keeps_the_start():
    """In the progress report of the first rollout (the rollout done, the start's plan
    there): "interrupted" with the start, as SNOPT's solve keeps its initial guess. (The
    KeyboardInterrupt escaped the solve: no plan.)"""
    def progress(n, *_):
        raise KeyboardInterrupt

    prob = _quadratic(true_curvature=2.0, model_curvature=3.0)
    res = _solve(prob, progress)
    assert res.status == "interrupted" and res.rollouts == 1
    assert res.trajectory.cost == prob.forward(lambda l, x: np.zeros(2)).cost == 2.5


def test_ctrl_c_in_a_line_search_keeps_the_last_accepted_plan():
    prob = _quadratic(true_curvature=2.0, model_curvature=3.0)
    full = _solve(prob)
    res = _solve(_interrupting(prob, at=4))
    assert res.status == "interrupted" and res.rollouts == 3
    assert res.trajectory.cost == res.history[-1][2] == full.history[len(res.history) - 1][2]
    assert len(res.history) >= 2 and res.trajectory.cost < res.history[0][2]



def _solve_cli(tmp_path, capsys):
    from drake_cito.cli import main

    (tmp_path / "settings.yaml").write_text("workers: 1\n")
    out = tmp_path / "r"
    code = main(["solve", "--method", "paper", "--solver", "ddp", "--engine", "mujoco",
                 "--contact-model", "vscm", "--beta", "7", "--no-robustness",
                 "--settings", str(tmp_path / "settings.yaml"), "--output", str(out)])
    return code, out, capsys.readouterr()


def test_ctrl_c_in_the_first_rollout_exits_130_without_a_result(tmp_path, capsys,
                                                                 monkeypatch, sigint_raises):
    """Before the first rollout has ended there is no plan: one line, exit 130, and no
    result.json or solver.log."""
    from drake_cito.solvers.program_ddp import ProgramDdp

    plain = ProgramDdp.forward

    def interrupted(self, policy):
        signal.raise_signal(signal.SIGINT)
        return plain(self, policy)

    monkeypatch.setattr(ProgramDdp, "forward", interrupted)
    code, out, cap = _solve_cli(tmp_path, capsys)
    assert code == 130
    assert cap.err.strip().splitlines() == ["drake-cito: interrupted"]
    assert not (out / "result.json").exists() and not (out / "solver.log").exists()


def test_ctrl_c_in_the_final_rollout_keeps_the_plan_and_exits_130(tmp_path, capsys,
                                                                  monkeypatch, sigint_raises):
    """A Ctrl-C while DDP's last plan is rolled out for its report: the plan of the
    iterations is kept and written (result.json interrupted, the solver's status
    "interrupted", its cost that of the iterations' last accepted plan, far below the
    zero-torque plan's), and the command exits 130. (It exited 130 without a result.)"""
    from drake_cito.program import Problem
    from drake_cito.result import load_result

    plain = Problem.evaluate

    def interrupted(self, x, *, derivatives=True):
        if not derivatives:  # DDP's report of its last plan, the solve's final rollout
            signal.raise_signal(signal.SIGINT)
        return plain(self, x, derivatives=derivatives)

    monkeypatch.setattr(Problem, "evaluate", interrupted)
    code, out, cap = _solve_cli(tmp_path, capsys)
    assert code == 130, cap.err
    info, arrays, _, _ = load_result(out)
    assert info["interrupted"] and info["solver_status"] == "interrupted"
    assert info["status"] == "interrupted" and not info["success"]
    hist = arrays["discovery_cost_history"][:, 2]
    assert info["cost"] == pytest.approx(hist[-1], rel=1e-12)
    assert info["cost"] == pytest.approx(hist[:-1].min(), rel=1e-12)  # the best plan
    assert info["cost"] < 1e-2 * hist[0]
    assert (out / "solver.log").read_text().startswith("DDP interrupted:")
    assert "interrupted" in cap.err
