"""Both engines: holding still, free motion, pushing, and rollout derivatives."""

import numpy as np
import pytest

from drake_cito.contact import make_contact_model
from drake_cito.rollout import rollout
from drake_cito.task import Task

N = 20
SPC = 5  # simulation steps per control step at the default 10 ms
CCCM = make_contact_model(Task(contact_model="cccm"))
VSCM = make_contact_model(Task(contact_model="vscm"))


@pytest.mark.parametrize("name", ["drake", "mujoco"])
def test_zero_torque_holds_still(engines, name):
    # Gravity and Coriolis compensation with no virtual force: nothing moves.
    e = engines[name]
    r = rollout(e, CCCM, np.zeros((N, 7)), np.zeros(N), steps_per_control=SPC)
    assert np.linalg.norm(r.p_WE - r.p_WE[0], axis=1).max() < 1e-3
    drift = np.linalg.norm(r.x[:, 11:14] - r.x[0, 11:14], axis=1).max()
    assert drift < 1e-3
    assert abs(r.x[0, 13] - 0.097) < 1e-3  # resting on the table, sunk < 1 mm


def test_free_motion_matches_between_engines(engines):
    # Base yaw there and back: the arm touches nothing; both engines agree.
    u = np.zeros((N, 7))
    u[:10, 0], u[10:, 0] = 0.8, -0.8
    r = {n: rollout(e, CCCM, u, np.zeros(N), steps_per_control=SPC) for n, e in engines.items()}
    moved = np.linalg.norm(r["drake"].p_WE - r["drake"].p_WE[0], axis=1).max()
    assert moved > 0.02
    gap = np.linalg.norm(r["drake"].p_WE - r["mujoco"].p_WE, axis=1).max()
    assert gap < 5e-3
    assert not any(engines["drake"].robot_contacts(x) for x in r["drake"].x[::5])


@pytest.mark.parametrize("name", ["drake", "mujoco"])
def test_scripted_push_moves_the_cube(engines, name):
    # A constant 1 N virtual force (CCCM gamma) slides the 0.1 kg cube along +x.
    r = rollout(engines[name], CCCM, np.zeros((N, 7)), np.full(N, 1.0), steps_per_control=SPC)
    dx = r.p_WO[0] - 0.979
    assert dx > 0.5
    assert abs(r.p_WO[1]) < 1e-3


@pytest.mark.parametrize("name", ["drake", "mujoco"])
def test_scripted_arm_push_moves_the_cube_by_contact(engines, name):
    # Shoulder down, elbow out for 0.5 s, then braking; no virtual force (gamma = 0).
    # Measured: the cube slides 0.12 m (Drake) and 0.10 m (MuJoCo).
    u = np.zeros((N, 7))
    u[:10, 1], u[:10, 3] = 4.0, -4.0
    u[10:14, 1], u[10:14, 3] = -4.0, 4.0
    r = rollout(engines[name], CCCM, u, np.zeros(N), steps_per_control=SPC)
    # Nothing but the arm moves the cube: it rests (measured: within 3e-11 m in Drake,
    # 2.2e-7 m in MuJoCo, its settling) until the first robot-cube contact (0.36-0.37 s),
    # then slides.
    eng = engines[name]
    touching = [eng.robot_touches_cube(eng.from_canonical(x)) for x in r.x]
    assert any(touching)
    k = touching.index(True)
    assert 0.2 < r.t[k] < 0.5
    assert np.abs(r.x[:k + 1, 11:14] - r.x[0, 11:14]).max() < 1e-5
    assert r.p_WO[0] - r.x[0, 11] > 0.05
    if name == "drake":
        touched = {b for x in r.x for _, b in engines["drake"].robot_contacts(x)}
        assert "cube" in touched


def _check_derivatives(engine, contact, u, p, *, rel, rng):
    r = rollout(engine, contact, u, p, steps_per_control=SPC, derivatives=True)
    z = np.concatenate([u.ravel(), p]) if contact.has_parameter else u.ravel()
    for _ in range(2):
        dz = rng.standard_normal(z.size)
        dz /= np.linalg.norm(dz)
        h = 1e-5

        def run(zz):
            uu = zz[:7 * N].reshape(N, 7)
            pp = zz[7 * N:] if contact.has_parameter else None
            return rollout(engine, contact, uu, pp, steps_per_control=SPC)

        rp, rm = run(z + h * dz), run(z - h * dz)
        for name in ("phi", "gamma", "v_WE", "p_WO", "rpy_WO"):
            fd = (getattr(rp, name) - getattr(rm, name)) / (2 * h)
            an = getattr(r, "d" + name) @ dz
            scale = max(np.abs(fd).max(), 1e-8)
            assert np.abs(an - fd).max() <= rel * scale + 1e-9, name


@pytest.mark.parametrize("name", ["drake", "mujoco"])
def test_rollout_derivatives_match_central_differences(engines, name):
    # Smooth regime: the arm moves in free space, the cube rests on the table
    # under a distant VSCM force with k well below its bound.
    rng = np.random.default_rng(0)
    u = np.zeros((N, 7))
    u[:, 0] = 0.3
    p = np.full(N, 40.0)
    _check_derivatives(engines[name], VSCM, u, p, rel=1e-4,
                       rng=rng)




#: Absolute noise of central differences of whole rollouts in contact, per output and
#: unit of z: while the cube slides its pitch stays near 3e-10 rad, and Drake's SAP
#: leaves differences of +-4e-6 rad per unit over h = 1e-4 around a sensitivity of
#: 1.5e-5 (physically nil). Errors count only beyond it.
NOISE = {"phi": 1e-8, "v_WE": 1e-7, "p_WO": 1e-8, "rpy_WO": 1e-5}


def _per_element_errors(engine, contact, u, p, *, h, directions, rng):
    """Largest error of the forward sensitivities against central differences of whole
    rollouts, element by element, per output: (|analytic - fd| - NOISE) relative to
    that output's largest difference quotient."""
    r = rollout(engine, contact, u, p, steps_per_control=SPC, derivatives=True)
    z = np.concatenate([u.ravel(), p]) if contact.has_parameter else u.ravel()
    worst = {}
    for _ in range(directions):
        dz = rng.standard_normal(z.size)
        dz /= np.linalg.norm(dz)

        def run(zz):
            return rollout(engine, contact, zz[:7 * N].reshape(N, 7),
                           zz[7 * N:] if contact.has_parameter else None,
                           steps_per_control=SPC)

        rp, rm = run(z + h * dz), run(z - h * dz)
        for name in ("phi", "v_WE", "p_WO", "rpy_WO"):
            fd = (getattr(rp, name) - getattr(rm, name)) / (2 * h)
            an = getattr(r, "d" + name) @ dz
            excess = max(0.0, float(np.abs(an - fd).max()) - NOISE[name])
            worst[name] = max(worst.get(name, 0.0), excess / max(np.abs(fd).max(), 1e-12))
    return worst, r


def _arm_push():
    u = np.zeros((N, 7))
    u[:10, 1], u[:10, 3] = 4.0, -4.0
    u[10:14, 1], u[10:14, 3] = -4.0, 4.0
    return u


@pytest.mark.parametrize("name", ["drake", "mujoco"])
def test_derivatives_while_the_cube_slides_under_the_virtual_force(engines, name):
    """A 0.7 N virtual force through the cube's centre for 0.4 s (above mu m g = 0.49 N)
    slides the cube about 0.24 m on kinetic friction, then friction stops it (a longer
    push would carry it off the table's edge) while the arm turns."""
    u = np.zeros((N, 7))
    u[:, 0] = 0.3
    gamma = np.where(np.arange(N) < 8, 0.7, 0.0)
    worst, r = _per_element_errors(engines[name], CCCM, u, gamma, h=1e-4,
                                   directions=2, rng=np.random.default_rng(3))
    assert r.p_WO[0] - r.x[0, 11] > 0.1  # it slid
    assert np.abs(r.rpy_WO).max() < 0.1  # and did not tip
    for out, err in worst.items():
        assert err < 1e-3, (out, err)


@pytest.mark.parametrize("name", ["drake", "mujoco"])
def test_derivatives_while_the_arm_pushes_the_cube(engines, name):
    """No virtual force: the arm reaches the cube at speed and pushes it through real
    contact with friction.
    Measured worst relative errors of phi, v_WE and p_WO: MuJoCo 1.2e-4, Drake 6e-5.

    Where they disagree: in MuJoCo this push tips the cube onto its side (pitch reaches
    pi/2, where roll-pitch-yaw is singular), and there the roll and yaw sensitivities
    differ from central differences by 5 % (7.35 against 7.02 rad per unit of z); in
    Drake the cube does not tip and rpy agrees to 1.3e-4. The tolerance of rpy_WO in
    MuJoCo is set to show that, not to hide it."""
    from drake_cito.contact import NoForce

    worst, r = _per_element_errors(engines[name], NoForce(), _arm_push(), None, h=1e-6,
                                   directions=2, rng=np.random.default_rng(4))
    assert r.p_WO[0] - r.x[0, 11] > 0.08  # the arm moved it
    for out in ("phi", "v_WE", "p_WO"):
        assert worst[out] < 1e-3, (out, worst[out])
    if name == "drake":
        assert worst["rpy_WO"] < 1e-3
    else:
        assert abs(r.rpy_WO[1]) > 1.5  # tipped: near the singularity of roll-pitch-yaw
        assert worst["rpy_WO"] < 0.1


def test_mujoco_jump_correction_across_a_joint_limit(engines, monkeypatch):
    """A state 5e-9 rad short of right_j6's limit, moving into it: mjd_transitionFD's step
    (1e-8) crosses the limit's activation, so its raw differences jump like 1/eps. The
    correction must remove the jump and give the slope of the side of the limit the
    state moves onto: the one of a state 2e-8 rad past the limit.

    Where they disagree: the corrected Jacobian differs from that side's by up to 0.95
    (entries of order 25), against 1e6 and more without the correction. (Contacts did
    not trigger the correction in any case we tried with the elliptic cone: strikes up
    to 20 N m kept entries below its 1e4 threshold.)"""
    import drake_cito.engines.mujoco as mj

    e = engines["mujoco"]
    lim = e.model.jnt_range[e.model.joint("right_j6").id][1]

    def jacobian(off):
        x = e.initial_state()
        x[6], x[14 + 6] = lim - off, 5.0
        return e.step(x, np.zeros(7), lambda _phi: 0.0, derivatives=True).A

    active = jacobian(-2e-8)
    corrected = jacobian(5e-9)
    monkeypatch.setattr(mj, "JUMP_THRESHOLD", np.inf)  # the raw differences
    raw = jacobian(5e-9)
    assert np.abs(raw - active).max() > 1e6
    assert np.abs(corrected - active).max() < 1.0


def test_drake_cost_gradient_in_contact_matches_central_differences(engines):
    """The paper's cost on Drake (VSCM parameters fixed at a small k, the arm pushing
    through real contact): gradient against central differences along two directions."""
    from drake_cito.program import Problem
    from drake_cito.settings import Settings

    task = Task(beta=7.0, contact_model="vscm")
    problem = Problem(task, Settings(), engines["drake"])
    x = np.concatenate([_arm_push().ravel(), np.full(N, 5.0)])
    ev = problem.evaluate(x)
    rng = np.random.default_rng(5)
    for _ in range(2):
        d = rng.standard_normal(x.size)
        d /= np.linalg.norm(d)
        h = 1e-6
        fd = (problem.evaluate(x + h * d).cost - problem.evaluate(x - h * d).cost) / (2 * h)
        assert ev.grad @ d == pytest.approx(fd, rel=1e-3, abs=1e-6)


def test_state_sizes_and_robot_links_come_from_the_models(engines):
    """Both engines read their sizes and the robot's links from the models they load:
    Drake's state is the canonical one; MuJoCo's is qpos then qvel of its model; the links
    whose collision geometry counts as the robot's are the same in both (the links of the
    arm's URDF with collision spheres), each paired with the cube's box and the table."""
    from drake_cito.engines.base import CANONICAL_SIZE

    drake, mj = engines["drake"], engines["mujoco"]
    plant = drake.scene.plant
    assert drake.nx == drake.ndx == plant.num_multibody_states() == CANONICAL_SIZE
    assert (mj.nx, mj.ndx) == (mj.model.nq + mj.model.nv, 2 * mj.model.nv) == (27, 26)
    for e in (drake, mj):
        x = e.initial_state()
        assert x.shape == (e.nx,) and e.to_canonical(x).shape == (CANONICAL_SIZE,)
        np.testing.assert_allclose(e.from_canonical(e.to_canonical(x)), x, atol=1e-15)
    drake_links = {plant.get_body(b).name() for b in plant.GetBodyIndices(drake.scene.robot)
                   if plant.GetCollisionGeometriesForBody(plant.get_body(b))}
    m = mj.model
    robot_geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] in mj._robot_bodies]
    mj_links = {m.body(int(m.geom_bodyid[g])).name for g in robot_geoms}
    assert drake_links == mj_links == {"right_l3", "right_l4", "right_l5", "right_l6",
                                       "right_hand"}
    paired = [sorted((int(m.pair_geom1[i]), int(m.pair_geom2[i]))) for i in range(m.npair)]
    for g in robot_geoms:  # each robot sphere against the cube's box and the table's
        assert sum(g in p for p in paired) == 2


@pytest.mark.parametrize("name", ["drake", "mujoco"])
def test_steps_are_step_bit_for_bit(engines, name):
    """Engine.steps (the plain forward passes' loop; MuJoCo's own, with its Python cut)
    gives step's states exactly, here through the arm's push of the scripted test above
    and a virtual force that grows as the plate nears the face, while the cube is hit."""
    eng = engines[name]
    u = np.zeros((N, 7))
    u[:10, 1], u[:10, 3] = 4.0, -4.0
    u[10:14, 1], u[10:14, 3] = -4.0, 4.0

    def gamma(phi):
        return 2.0 * np.exp(-phi / 0.05)

    x0 = eng.initial_state()  # first: settling it steps the engine
    eng.reset()
    x = x0
    one_by_one = []
    for l in range(N):
        for _ in range(SPC):
            x = eng.step(x, u[l], gamma).x_next
            one_by_one.append(x)
    eng.reset()
    x = x0
    chunks = []
    for l in range(N):
        chunks.append(eng.steps(x, u[l], gamma, SPC))
        x = chunks[-1][-1]
    together = np.concatenate(chunks)
    assert np.all(np.isfinite(together))
    # The cube moved (the comparison covers contact), and every state is the same.
    c = eng.to_canonical(together[-1])
    assert c[11] - 0.979 > 0.05
    assert np.array_equal(together, np.asarray(one_by_one))


def test_mujocos_touch_check_is_the_constraint_solves_flag(engines, b7_plan):
    """robot_touches_cube (collision stage only) against robot_cube_contact's flag (a full
    mj_forward) along the beta = 7 MuJoCo plan's execution, which strikes the cube: the same
    answer in every state, and both answers occur."""
    from drake_cito.contact import NoForce
    from drake_cito.rollout import rollout

    e = engines["mujoco"]
    u = b7_plan
    r = rollout(e, NoForce(), u, steps_per_control=5)
    flags = [e.robot_touches_cube(e.from_canonical(x)) for x in r.x]
    assert flags == [e.robot_cube_contact(e.from_canonical(x))[0] for x in r.x]
    assert any(flags) and not all(flags)


@pytest.mark.parametrize("name", ["mujoco", "drake"])
def test_final_state_ends_where_execute_does(engines, name, b7_plan):
    """Engine.final_state (Drake: the generic loop; MuJoCo: its own) is execute's end: the
    cube's final position to the bit, for a plan that strikes it."""
    e = engines[name]
    u = b7_plan
    ref = e.execute(u, steps_per_control=5)
    xc = e.to_canonical(e.final_state(u, steps_per_control=5))
    np.testing.assert_array_equal(xc[11:14], ref["p_WO"])
    assert np.linalg.norm(ref["p_WO"] - e.to_canonical(e.initial_state())[11:14]) > 0.05
