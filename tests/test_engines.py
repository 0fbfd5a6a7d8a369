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
    assert r.gamma.max() == 0.0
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
