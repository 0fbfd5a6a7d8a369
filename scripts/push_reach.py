"""How far the plate can carry the cube: reach and acceleration along the push.

For targets of the end-effector candidate on the line of the push (y = 0, at the
height the sustained push uses, the plate's normal along +x) it solves the
inverse kinematics on MuJoCo's model (damped least squares from q0 and from
random joint configurations, the joint limits kept) and prints, per target:
the position and normal errors left [m, rad], the smallest singular value of
the 6 x 7 Jacobian, the effective mass along x of the operational-space law of
``control/push.py`` [kg] and the largest acceleration along x it can command
within the torque limits [m/s^2] (gravity and velocity terms left to C_hat).

    python scripts/push_reach.py [--beta 7] [--starts 8] [--json FILE]
"""

from __future__ import annotations

import argparse
import json

import mujoco
import numpy as np

from drake_cito.control.reach import CONTACT_HEIGHT_M, arm_joints, solve_ik
from drake_cito.engines.mujoco_scene import EE_SITE, build_model
from drake_cito.settings import load_settings
from drake_cito.task import TORQUE_LIMITS_NM, load_task

TARGETS_M = (0.93, 0.97, 1.00, 1.03, 1.06, 1.10, 1.15, 1.18)


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--beta", type=float, default=7.0)
    parser.add_argument("--starts", type=int, default=8)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    if args.starts < 1:
        parser.error("--starts must be at least 1")
    task = load_task(beta=args.beta)
    m = build_model(task, load_settings())
    d = mujoco.MjData(m)
    site = m.site(EE_SITE).id
    qadr, dadr, lo, hi, _ = arm_joints(m)
    half = float(np.linalg.norm(task.object_candidate.p_FC))
    z_push = task.object_position_W[2] - half + CONTACT_HEIGHT_M
    normal = np.array([1.0, 0.0, 0.0])
    rng = np.random.default_rng(0)
    rows = []
    M = np.zeros((m.nv, m.nv))
    print(" x [m]  pos err [m]  normal err [rad]  sigma_min  m_eff [kg]  a_max [m/s^2]")
    for x in TARGETS_M:
        best = None
        for start in range(args.starts):
            q0 = task.q0() if start == 0 else rng.uniform(lo, hi)
            q, ep, en, J = solve_ik(m, d, site=site, target_W=np.array([x, 0.0, z_push]),
                                    normal_W=normal, q=q0, qadr=qadr, dadr=dadr, lo=lo, hi=hi)
            if best is None or ep + en < best[1] + best[2]:
                best = (q, ep, en, J)
        q, ep, en, J = best
        d.qpos[:7] = q
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M)
        Lam = np.linalg.inv(J @ np.linalg.solve(M[:7, :7], J.T) + 1e-9 * np.eye(6))
        tau_per_acc = J.T @ Lam[:, 0]
        row = {"x_m": x, "position_error_m": ep, "normal_error_rad": en,
               "sigma_min": float(np.linalg.svd(J, compute_uv=False)[-1]),
               "effective_mass_kg": float(Lam[0, 0]),
               "max_acceleration_m_s2": float(np.min(TORQUE_LIMITS_NM / np.abs(tau_per_acc)))}
        rows.append(row)
        print(f" {x:.2f}  {ep:11.4f}  {en:16.3f}  {row['sigma_min']:9.3f}  "
              f"{row['effective_mass_kg']:10.1f}  {row['max_acceleration_m_s2']:13.1f}",
              flush=True)
    out = {"beta": args.beta, "height_m": z_push, "targets": rows}
    if args.json:
        from drake_cito.result import atomic_write
        text = json.dumps(out, indent=1).encode()
        atomic_write(args.json, lambda f: f.write(text))
    return out


if __name__ == "__main__":
    main()
