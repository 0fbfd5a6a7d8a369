"""Solve the paper's CCCM program from zero torques (defaults: beta = 7, Drake engine).

Every option of `drake-cito solve` works here, for example
`python scripts/cccm.py --beta 5 --engine mujoco --output out/cccm_beta5`.
"""

from drake_cito.cli import model_script

if __name__ == "__main__":
    raise SystemExit(model_script("cccm"))
