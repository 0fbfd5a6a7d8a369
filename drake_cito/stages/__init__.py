"""The stages of a solve behind one interface (``Stage``).

The paper method is one stage, discovery (the paper's program from zero
torques). The physical method adds searches with the virtual force off, each
warm-started from the plan before it: reach (bring the arm to the cube),
polish (the task cost on the engine's real contact) and robust (the worse of
both engines).
"""

from drake_cito.stages.base import Plan, Stage, StageContext, StageRecord

__all__ = ["Plan", "Stage", "StageContext", "StageRecord"]
