"""drake_cito: contact-implicit trajectory optimization of a Sawyer push on Drake.

Implements Onol, Long and Padir, "A Comparative Analysis of Contact Models in
Trajectory Optimization for Manipulation" (IROS 2018): a 7-DOF Sawyer pushes a
cube 0.25 m along x in 1 s from zero torques under three contact models
(CCCM, SCM, VSCM), with Drake and MuJoCo as the two physics engines.
"""

__version__ = "0.1.0"
