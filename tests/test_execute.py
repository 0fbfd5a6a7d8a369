"""Execution with the virtual force off, the sampling search, and the physical method."""

import json
from dataclasses import replace

import numpy as np
import pytest

from drake_cito.contact import NoForce
from drake_cito.execute import contact_before_motion, execute, settled_states
from drake_cito.rollout import rollout
from drake_cito.settings import SearchSettings, Settings
from drake_cito.stages.search import elitist_search
from drake_cito.task import TORQUE_LIMITS_NM, Task

N, SPC = 20, 5


def _scripted_push():
    """Shoulder down, elbow out for 0.5 s, then braking (as in test_engines)."""
    u = np.zeros((N, 7))
    u[:10, 1], u[:10, 3] = 4.0, -4.0
    u[10:14, 1], u[10:14, 3] = -4.0, 4.0
    return u


@pytest.mark.parametrize("name", ["drake", "mujoco"])
def test_with_the_virtual_force_off_nothing_moves_at_rest(engines, name):
    """u = 0 with the virtual force off: tau = C_hat holds the arm and nothing touches the
    cube 11 cm away, so both stay put for the whole second (measured: the arm exactly, the
    cube within 2.2e-7 m in MuJoCo, its settling), while a 1 N virtual force would slide it
    0.5 m (test_engines). A NoForce that pushed, or a law that let the arm sag, fails."""
    r = rollout(engines[name], NoForce(), np.zeros((N, 7)), steps_per_control=SPC)
    assert np.all(r.gamma == 0.0) and np.all(np.asarray(r.gamma_sim) == 0.0)
    assert np.abs(r.x[:, :7] - r.x[0, :7]).max() < 1e-9
    assert np.abs(r.x[:, 11:14] - r.x[0, 11:14]).max() < 1e-5


def test_execution_of_a_scripted_push_sees_real_contact(engines):
    task, settings = Task(beta=7.0), Settings()
    ex = execute(task=task, settings=settings, u=_scripted_push())
    for name, e in ex.items():
        assert e["finite"]
        # The arm moves the cube 0.10-0.13 m along +x (test_engines), so 0.12-0.15 m short.
        assert 0.10 < e["execution_error_m"] < 0.18, name
        assert contact_before_motion(e), name
        assert e["contact_impulse_Ns"] > 0.02, name
    # Both engines agree on when the arm reaches the cube (one 10 ms step apart at most).
    assert abs(ex["drake"]["first_contact_time_s"] - ex["mujoco"]["first_contact_time_s"]) <= 0.011


def test_a_plan_that_never_touches_has_contact_share_0():
    """u = 0: the arm holds 11 cm from the cube, so no contact and share 0 in both engines.
    MuJoCo's cube still travels (its settling, measured 2.2e-7 m), so there the share is
    the ratio, not the rule for a cube that never moved: touching flags always on give 1."""
    from drake_cito.replay import mujoco_replay

    task, settings = Task(beta=7.0), Settings()
    ex = execute(task=task, settings=settings, u=np.zeros((N, 7)))
    for name, e in ex.items():
        assert e["first_contact_time_s"] is None and e["contact_share"] == 0.0, name
    x0 = settled_states(task, settings, ("mujoco",))["mujoco"]
    p = mujoco_replay(task, settings, np.zeros((N, 7)), None, x0, contact=NoForce())["x"]
    assert np.linalg.norm(np.diff(p[:, 11:14], axis=0), axis=1).sum() > 1e-8


@pytest.mark.parametrize("name", ["drake", "mujoco"])
def test_contact_share_is_the_controlled_runs(name):
    """The scripted push played by ``execute`` and by the open loop in the unperturbed world
    from the same start (control/world.py, whose touching flags come from the Simulator's
    contact results and MuJoCo's contact list at each step, not ``robot_touches_cube``):
    the same contact share to the last bit, the world at the plan's step, strictly between
    0 and 1 (measured: Drake 0.196, MuJoCo 0.120; the arm touches the cube for 6 and 4
    steps, then it slides alone)."""
    from drake_cito.control.open_loop import OpenLoop
    from drake_cito.control.world import make_world, summarize
    from drake_cito.perturbation import NOMINAL

    task, settings = Task(beta=7.0), Settings()
    settings = replace(settings, world_time_step_s=settings.time_step_s)
    x0 = settled_states(task, settings, (name,))[name]
    share = execute(task=task, settings=settings, u=_scripted_push(), x0={name: x0},
                    engines=(name,))[name]["contact_share"]
    world = make_world(name, task=task, settings=settings, sample=NOMINAL)
    controlled = summarize(world.execute(OpenLoop(), _scripted_push(), x0=x0), task=task)
    assert share == controlled["contact_share"]
    assert 0.05 < share < 0.5


def test_mujoco_contact_force_pushes_the_cube_forward(engines):
    from drake_cito.replay import mujoco_replay

    run = mujoco_replay(Task(beta=7.0), Settings(), _scripted_push(), None,
                        engines["drake"].initial_state(), contact=NoForce())
    f = run["contact_force_W"]
    assert f[:, 0].max() > 0.3  # N, on the cube along +x
    assert f[:, 0].min() > -1e-6  # the arm never pulls


def test_mujoco_fast_execution_is_the_rollout_bit_for_bit(engines):
    e = engines["mujoco"]
    u = _scripted_push()
    r = rollout(e, NoForce(), u, steps_per_control=SPC)
    f = e.execute(u, steps_per_control=SPC)
    np.testing.assert_array_equal(f["p_WO"], r.p_WO)
    np.testing.assert_array_equal(f["phi"], r.phi)
    np.testing.assert_array_equal(f["p_WE"], r.p_WE)
    # The cube's velocities at the control steps: those of the rollout's canonical state.
    xc = r.x_ctrl[1:]
    np.testing.assert_allclose(f["v_WO"], xc[:, 24:27], rtol=0, atol=1e-12)
    np.testing.assert_allclose(f["w_WO"], xc[:, 21:24], rtol=0, atol=1e-12)
    assert np.abs(f["w_WO"]).max() > 0.1  # the push turns the cube: a test that can fail


def _table_strike():
    """The shoulder driven down hard: the forearm and hand hit the table (stray contacts)."""
    u = np.zeros((N, 7))
    u[:, 1], u[:, 3] = 40.0, 20.0
    return u


def test_drake_execution_matches_its_rollout(engines):
    e = engines["drake"]
    u = _scripted_push()
    r = rollout(e, NoForce(), u, steps_per_control=SPC)
    f = e.execute(u, steps_per_control=SPC)
    np.testing.assert_allclose(f["p_WO"], r.p_WO, atol=1e-12)


@pytest.mark.parametrize("name", ["drake", "mujoco"])
def test_fast_execution_is_the_generic_one_bit_for_bit(engines, name, monkeypatch):
    """Each engine's own execution (Drake: the gamma = 0 step written out; MuJoCo: the
    observations read after the next mj_step1, the stray contacts counted in numpy)
    against Engine.execute with ``step`` itself, which steps and observes through the
    engine's interface: equal to the last bit (MuJoCo's cube angular velocity: from its
    rotation matrix there, from the quaternion here, to 1e-12 rad/s)."""
    import types

    from drake_cito.engines.base import Engine

    e = engines[name]
    x0 = e.initial_state()
    for u in (_scripted_push(), _table_strike()):
        fast = e.execute(u, steps_per_control=SPC, x0=x0)
        with monkeypatch.context() as mp:  # the generic step of gamma = 0
            mp.setattr(e, "_no_force_step", types.MethodType(Engine._no_force_step, e))
            slow = Engine.execute(e, u, steps_per_control=SPC, x0=x0)
        assert fast.keys() == slow.keys()
        for key in fast:
            if key == "w_WO" and name == "mujoco":  # MuJoCo's xmat against R(quat): rounding
                np.testing.assert_allclose(fast[key], slow[key], rtol=0, atol=1e-12)
            else:
                np.testing.assert_array_equal(fast[key], slow[key], err_msg=f"{name} {key}")
    assert fast["stray_contacts"].sum() > 0  # the strike: a comparison that can fail


def test_engines_agree_on_a_scripted_push(engines):
    """The calibration check: with MuJoCo's elliptic (Coulomb) cone the scripted push ends
    within 1 cm in both engines (measured: Drake 0.122 m, MuJoCo 0.125 m of travel; the
    pyramidal cone gave 0.105 m)."""
    r = {n: rollout(e, NoForce(), _scripted_push(), steps_per_control=SPC)
         for n, e in engines.items()}
    travel = {n: v.p_WO[0] - v.x[0, 11] for n, v in r.items()}
    assert travel["drake"] > 0.08 and travel["mujoco"] > 0.08
    assert abs(travel["drake"] - travel["mujoco"]) < 0.01


def test_elitist_search_finds_a_known_optimum():
    """A quadratic bowl over the 140 torques, scaled by the limits, minimum at a known u.
    Measured after 200 iterations: 4.9e-2 of the initial cost (the greedy update trades
    precision for staying in the best basin; README, "Measured alternatives")."""
    target = 0.05 * TORQUE_LIMITS_NM * np.linspace(-1.0, 1.0, N * 7).reshape(N, 7)

    def cost(U):
        return np.sum(((U - target) / TORQUE_LIMITS_NM) ** 2, axis=(1, 2))

    s = SearchSettings(samples=48, iterations=200, sigma_fraction=0.02, stall_iterations=0,
                       smooth_fraction=0.0)
    res = elitist_search(cost, np.zeros((N, 7)), TORQUE_LIMITS_NM, settings=s)
    assert res.cost < 0.1 * res.initial_cost
    again = elitist_search(cost, np.zeros((N, 7)), TORQUE_LIMITS_NM, settings=s)
    np.testing.assert_array_equal(res.u, again.u)  # the same seed, the same search


def test_elitist_search_never_returns_worse_than_its_start():
    def cost(U):  # any move away from the start is worse; NaN for some
        c = np.sum(U ** 2, axis=(1, 2))
        c[1::3] = np.nan
        return c

    res = elitist_search(cost, np.zeros((N, 7)), TORQUE_LIMITS_NM,
                         settings=SearchSettings(iterations=5, stall_iterations=0))
    assert res.cost == res.initial_cost == 0.0
    np.testing.assert_array_equal(res.u, np.zeros((N, 7)))


def test_elitist_search_stops_when_its_target_is_met():
    """The same bowl as above: stop(j) is asked about each new best sample j of the batch
    (the batch is kept to check it) and ends the search at the first that is good enough;
    without it the search runs to its iteration limit."""
    target = 0.05 * TORQUE_LIMITS_NM * np.linspace(-1.0, 1.0, N * 7).reshape(N, 7)
    batches = []

    def bowl(U):
        return np.sum(((U - target) / TORQUE_LIMITS_NM) ** 2, axis=(1, 2))

    def cost(U):
        batches.append(U)
        return bowl(U)

    s = SearchSettings(samples=48, iterations=200, sigma_fraction=0.02, stall_iterations=0,
                       smooth_fraction=0.0)
    full = elitist_search(cost, np.zeros((N, 7)), TORQUE_LIMITS_NM, settings=s)
    threshold = 0.2 * full.initial_cost
    asked = []

    def stop(j):
        asked.append(j)
        return bool(bowl(batches[-1][j:j + 1])[0] <= threshold)

    batches.clear()
    res = elitist_search(cost, np.zeros((N, 7)), TORQUE_LIMITS_NM, settings=s, stop=stop)
    assert full.status == "iteration_limit" and full.iterations == 200
    assert res.status == "target_met" and res.cost <= threshold
    assert res.iterations < 200 and asked
    np.testing.assert_array_equal(res.u, np.clip(res.u, -TORQUE_LIMITS_NM, TORQUE_LIMITS_NM))
    # The start itself is asked first; a start that already meets the target is returned.
    res0 = elitist_search(cost, target, TORQUE_LIMITS_NM, settings=s, stop=lambda j: True)
    assert res0.status == "target_met" and res0.iterations == 0 and res0.rollouts == 1


def test_elitist_search_keeps_the_best_on_interrupt():
    calls, seen = {"n": 0}, []

    def cost(U):
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt
        c = np.sum((U - 1.0) ** 2, axis=(1, 2))
        seen.extend(c.tolist())
        return c

    # From the lower torque limits every sample (clipped to the limits) is no worse.
    start = -np.tile(TORQUE_LIMITS_NM, (N, 1))
    res = elitist_search(cost, start, TORQUE_LIMITS_NM, settings=SearchSettings(iterations=50))
    assert res.status == "interrupted" and calls["n"] == 4
    # The plan returned is the best one evaluated before Ctrl-C, with its own cost.
    assert res.cost == pytest.approx(np.sum((res.u - 1.0) ** 2), rel=1e-12)
    assert res.cost == min(seen)
    assert res.cost < res.initial_cost == pytest.approx(np.sum((start - 1.0) ** 2))


def test_objective_divides_each_engine_by_its_tolerance(engines):
    """With tolerances, each engine's cost is the paper's task cost over (p_tol / t_s)^2
    (an error at p_tol costs what one at t_s does without them); without, the paper's
    task cost alike in every engine; the speed and stray-contact terms as documented."""
    from drake_cito.stages.objective import ExecutionObjective

    task = Task(beta=7.0)
    tol = [(0.02, 0.05), (0.03, 0.05)]
    weighted = ExecutionObjective(task, Settings(), [engines["mujoco"], engines["drake"]],
                                  tolerances=tol)
    paper = ExecutionObjective(task, Settings(), [engines["mujoco"]])
    goal = task.goal_position_W()
    p0 = np.linalg.norm(goal - np.asarray(task.object_position_W))
    w, t_s = task.weights(), task.success_tolerance_m

    def run(dx, roll, v=0.0, stray=0):
        s = np.zeros(N, dtype=int)
        s[:stray] = 1
        return {"p_WO": goal + np.array([dx, 0.0, 0.0]), "rpy_WO": np.array([roll, 0, 0]),
                "v_WE": np.full((N, 3), v), "v_WO": np.zeros((N, 3)), "w_WO": np.zeros((N, 3)),
                "phi": np.zeros(N), "stray_contacts": s}

    e = w.w1 * (0.02 / p0) ** 2 + w.w2 * 0.05 ** 2
    assert paper._terms(run(0.02, 0.05), 0)["cost"] == pytest.approx(e)
    for i, (p_tol, _) in enumerate(tol):
        assert weighted._terms(run(0.02, 0.05), i)["cost"] == pytest.approx(
            e / (p_tol / t_s) ** 2)
        # A position error at the engine's tolerance costs what t_s costs in the paper's.
        assert weighted._terms(run(p_tol, 0.0), i)["cost"] == pytest.approx(
            w.w1 * (t_s / p0) ** 2)
    # (t_c / N) w_E sum ||xdot||^2 with xdot = (1, 1, 1) m/s, and 20 per stray step.
    a = task.control_period_s / task.num_control_steps
    speed = a * Settings().physical.ee_speed_weight * 3 * N
    assert paper._terms(run(0.0, 0.0, v=1.0), 0)["cost"] == pytest.approx(speed)
    assert paper._terms(run(0.0, 0.0, stray=2), 0)["cost"] == pytest.approx(
        2 * Settings().physical.stray_contact_weight)
    with pytest.raises(ValueError, match="tolerances"):
        ExecutionObjective(task, Settings(), [engines["mujoco"]], tolerances=[(0.0, 0.05)])


def test_a_failing_stage_leaves_the_best_plan(monkeypatch):
    from drake_cito.method import run_method
    from drake_cito.settings import SolverSettings
    from drake_cito.stages import physical

    def broken(self, plan, ctx):
        raise RuntimeError("the search engine went away")

    monkeypatch.setattr(physical.SearchStage, "run", broken)
    monkeypatch.setattr(physical.Reach, "run", broken)
    settings = Settings(solver=SolverSettings(max_iterations=3))
    out = run_method(method="physical", task=Task(beta=7.0), settings=settings,
                     engine="mujoco", say=False)
    assert out.records[0].name == "discovery"
    searches = [r for r in out.records if r.name in ("reach", "polish", "robust")]
    assert searches and all(r.status == "failed" for r in searches)
    assert "went away" in searches[0].note
    assert out.produced_by == "discovery" and out.plan.virtual_force


def test_physical_method_pushes_by_contact_in_both_engines(tmp_path, capsys):
    """The heart of the physical method, fast case: VSCM beta = 7 solved on MuJoCo with the
    default settings, then executed with the virtual force off. Measured: MuJoCo 7.4 mm,
    Drake 1.25 cm; first contact 0.17 s, the cube moves from 0.18 s."""
    from drake_cito.cli import main

    assert main(["solve", "--contact-model", "vscm", "--beta", "7", "--engine", "mujoco",
                 "--no-robustness", "--output", str(tmp_path)]) == 0
    info = json.loads((tmp_path / "result.json").read_text())
    ex = info["execution"]
    assert info["method"] == "physical" and info["virtual_force"] is False
    assert info["task_success"] is True
    assert ex["mujoco"]["execution_error_m"] <= 0.02
    assert ex["drake"]["execution_error_m"] <= 0.03
    for e in ex.values():
        assert e["execution_orientation_error_rad"] <= 0.05
        assert contact_before_motion(e)
        assert e["contact_impulse_Ns"] > 0.05
    assert info["physical_inaccuracy_Ns"] == 0.0
    names = [s["name"] for s in info["stages"]]
    assert names[0] == "discovery" and "polish" in names
    # The plan comes from a search with the virtual force off (robust runs unless the best
    # start is within half the tolerances already).
    assert info["produced_by"].startswith(("polish", "robust"))
    # The execute command reports the same numbers from the saved result.
    capsys.readouterr()
    assert main(["execute", "--result", str(tmp_path), "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    for name in ("drake", "mujoco"):
        for key in ("execution_error_m", "execution_orientation_error_rad",
                    "first_contact_time_s", "cube_moved_time_s", "contact_impulse_Ns"):
            assert again[name][key] == pytest.approx(ex[name][key], rel=1e-9, abs=1e-12), key
        assert again[name]["final_object_position_W"] == pytest.approx(
            ex[name]["final_object_position_W"], abs=1e-12)


def test_a_bounded_objective_gives_the_same_search_with_fewer_rollouts(engines):
    """The elitist search passes its best cost as a bound: a plan already worse in MuJoCo
    is not run in Drake. The search must not change, and rollouts must be saved."""
    from drake_cito.stages.objective import ExecutionObjective

    task, settings = Task(beta=7.0), Settings()
    tol = [(0.02, 0.05), (0.03, 0.05)]
    s = SearchSettings(samples=8, iterations=4, stall_iterations=0)
    runs = {}
    for lazy in (True, False):
        obj = ExecutionObjective(task, settings, [engines["mujoco"], engines["drake"]],
                                 tolerances=tol)
        cost = obj if lazy else (lambda U, _o=obj: _o(U))  # no supports_bound: exact
        runs[lazy] = (elitist_search(cost, _scripted_push(), TORQUE_LIMITS_NM, settings=s),
                      obj.rollouts)
    (a, n_lazy), (b, n_exact) = runs[True], runs[False]
    np.testing.assert_array_equal(a.u, b.u)
    assert a.cost == b.cost
    assert [(i, c) for i, _, c in a.history] == [(i, c) for i, _, c in b.history]
    assert n_exact == 2 * (1 + 4 * 8) and n_lazy < n_exact


@pytest.mark.parametrize("model", ["cccm", "scm"])
def test_physical_stages_follow_any_contact_model(engines, model):
    """The stages after discovery take only its controls, so CCCM's and SCM's discoveries
    hand over as VSCM's do: short searches here (the plumbing, not the push)."""
    from drake_cito.method import run_method
    from drake_cito.settings import PhysicalSettings, SolverSettings

    short = SearchSettings(samples=8, iterations=3, stall_iterations=0)
    settings = Settings(workers=1, solver=SolverSettings(max_iterations=3),
                        physical=PhysicalSettings(starts=1, robust=False, reach=short,
                                                  polish=short))
    out = run_method(method="physical", task=Task(beta=7.0, contact_model=model),
                     settings=settings, engine="mujoco", say=False)
    names = [r.name for r in out.records]
    assert names == ["discovery", "reach", "polish"], names
    polish = out.records[2]
    assert polish.status == "iteration_limit" and polish.rollouts == 1 + 3 * 8
    # The record reports the plan's own execution, played again here from MuJoCo's start.
    mj = engines["mujoco"]
    played = execute(task=Task(beta=7.0, contact_model=model), settings=settings,
                     u=out.plan.u, x0={"mujoco": mj.to_canonical(mj.initial_state())},
                     engines=("mujoco",))
    assert polish.position_error_m["mujoco"] == pytest.approx(
        played["mujoco"]["execution_error_m"], rel=1e-9)
    assert set(polish.position_error_m) == {"mujoco"}
    assert out.produced_by == "polish[0]" and not out.plan.virtual_force
    np.testing.assert_array_equal(out.plan.u, out.stage_plans["polish[0]"])


def test_contact_force_rows_are_the_same_steps_in_both_engines(engines):
    """Row k of contact_force_W is the force simulation step k applies (state k to k + 1)
    in both replays. On the scripted push (virtual force off) the first nonzero row is
    the first state in contact in each engine, the engines within one step of each other
    (measured: Drake 0.37 s, MuJoCo 0.36 s), and that step is the one in which the cube's
    velocity first changes, by no more than the robot's push gives it (the table's
    friction takes the rest). MuJoCo's replay steps as ``rollout`` does, bit for bit."""
    from drake_cito.replay import drake_replay, mujoco_replay

    task, settings = Task(beta=7.0), Settings()
    h = settings.time_step_s
    mass = float(engines["mujoco"].model.body_mass[engines["mujoco"].cube_body])  # kg
    x0 = engines["drake"].initial_state()
    runs = {"drake": drake_replay(task, settings, _scripted_push(), None, x0,
                                  contact=NoForce()),
            "mujoco": mujoco_replay(task, settings, _scripted_push(), None, x0,
                                    contact=NoForce())}
    first, impulse = {}, {}
    for name, run in runs.items():
        f, v = run["contact_force_W"], run["x"][:, 24:27]
        assert f.shape == (len(run["t"]) - 1, 3)
        k = int(np.flatnonzero(np.linalg.norm(f, axis=1) > 0)[0])
        first[name] = k
        assert k == round(run["contact_time_s"] / h), name
        dv = np.diff(v, axis=0)  # (K, 3): the velocity change over each step
        # The cube still along the table until step k (MuJoCo settles Drake's x0 a little
        # vertically, 2 mm/s in its first step) ...
        assert np.abs(dv[:k, :2]).max() < 1e-6, name
        assert dv[k, 0] > 0.01, name              # ... which pushes it along +x
        assert f[k, 0] * h >= mass * dv[k, 0], name
        impulse[name] = h * np.linalg.norm(f, axis=1).sum()
        # Over the whole push the robot gives at least the cube's largest momentum.
        assert h * f[:, 0].sum() >= mass * v[:, 0].max(), name
    assert abs(first["drake"] - first["mujoco"]) <= 1
    # The impulses differ (measured 0.19 against 0.090 N s: Drake's arm presses the cube
    # into the table while it pushes, MuJoCo's lifts it), but not by more than this.
    assert 0.4 < impulse["mujoco"] / impulse["drake"] < 2.5
    e = engines["mujoco"]
    r = rollout(e, NoForce(), _scripted_push(), steps_per_control=SPC, x0=e.from_canonical(x0))
    np.testing.assert_array_equal(runs["mujoco"]["x"], r.x)
