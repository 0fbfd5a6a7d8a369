"""drake_cito: contact-implicit trajectory optimization of a Sawyer push on Drake.

Implements Onol, Long and Padir, "A Comparative Analysis of Contact Models in
Trajectory Optimization for Manipulation" (IROS 2018): a 7-DOF Sawyer pushes a
cube 0.25 m along x in 1 s from zero torques under three contact models
(CCCM, SCM, VSCM), with Drake and MuJoCo as the two physics engines.
"""

import os as _os

# The matrices here are small (27 x 160 at most): BLAS threads only add overhead
# (measured: 1.8x slower derivative passes with two threads on two cores). This
# takes effect only if numpy is imported after drake_cito and the user set nothing.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")

__version__ = "0.1.0"
