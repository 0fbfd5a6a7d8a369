"""Solve the paper's CCCM program from zero torques (defaults: beta = 7, Drake engine).

Thin wrapper over `drake-cito solve --contact-model cccm`; every option of that
command works here (for example --beta 5 --engine mujoco --output out/cccm).
"""

import sys

from drake_cito.cli import main

if __name__ == "__main__":
    argv = sys.argv[1:]
    if "--output" not in argv:
        argv += ["--output", "out/cccm"]
    raise SystemExit(main(["solve", "--contact-model", "cccm", *argv]))
