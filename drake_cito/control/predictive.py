"""The predictive carry: the push's feedback law with its goal corrected by a planner model.

The sustained push (``push.py`` with ``carry.py``) carries the cube to a goal within reach
under feedback, but the cube slides a little along the plate and turns on it, most when
the goal lies off the face's normal, and the law does not know by how much. Here a model
predicts it. At every control step (Task.control_period_s) from the first observation to
the carry's end, the controller rolls its own closed loop (a clone of the push, with its
reference and filters) forward from the observed state to t = horizon_s on the planner
model, MuJoCo's nominal scene, and reads where the cube is predicted to end. The error
e = (x, y, yaw) of that end pose (the yaw through ``Task.orientation_error_rpy``, with
the goal yaw and the cube's symmetry) moves the carry's target pose against it, by a
Newton step with the Jacobian J = d e / d offset that the first replan measures on the
planner (central differences, each part stepped by the task's tolerance in it):

    offset <- offset - J^+ e,    each part within the cube's half edge and a quarter symmetry

J^+ is J's pseudo-inverse without its singular values below CONDITION times the largest.
J is kept for the later replans (a chord method: one rollout per replan). The cube slides
along the plate, so a shift of the target moves its end by less than the shift (about a
third to a half of it sideways), and a sideways shift turns it: the measured J, not the
identity, is what keeps the corrections of position and yaw from fighting each other.
The number of rollouts is fixed (no wall-clock budget), so the same inputs give the same
execution; the first replan also takes the six rollouts of J. Measured, it does not beat the
push it corrects (docs/robustness.md, "Goals within reach, in any direction").
"""

from __future__ import annotations

import copy
import time

import numpy as np

from drake_cito.control.base import Controller, control_index, copy_sharing
from drake_cito.control.push import PushController
from drake_cito.engines.base import quat_to_matrix, rpy_from_matrix

#: Singular values of the Jacobian below this fraction of its largest are left out of
#: the Newton step (a correction the model says does nothing is not made).
CONDITION = 0.05


class PredictiveCarry(Controller):
    """The push to a goal within reach, its target corrected from predicted end poses."""

    name = "predictive"

    def __init__(self, *, task, settings):
        from drake_cito.engines.mujoco import MujocoEngine

        self.planner = MujocoEngine(task, settings)
        self.inner = PushController()

    def __deepcopy__(self, memo):
        """A copy in the same state sharing the planner (its working data is reset by
        every rollout) and the push's model (``PushController.__deepcopy__``)."""
        return copy_sharing(self, memo, ("planner",))

    def reset(self, *, task, settings, plan_u: np.ndarray) -> None:
        self.inner.reset(task=task, settings=settings, plan_u=plan_u)
        if not self.inner.within_reach:
            raise ValueError("the predictive carry needs a goal within reach "
                             "(control/reach.py); a throw is the sampling MPC's")
        self.task, self.h = task, settings.time_step_s
        self.tc, self.N = task.control_period_s, task.num_control_steps
        self.K = int(round(task.horizon_s / self.h))
        self.goal = np.asarray(task.goal_position_W(), dtype=float)
        half = float(np.linalg.norm(task.object_candidate.p_FC))
        self.bounds = np.array([half, half, task.yaw_symmetry_rad() / 4])
        # The difference steps of the Jacobian: the task's tolerances.
        self.steps = np.array([task.success_tolerance_m, task.success_tolerance_m,
                               task.orientation_tolerance_rad])
        self.offset = np.zeros(3)
        self.J = None
        self._planned = -1
        self.planning_time_s: list[float] = []
        self.predicted_error: list[list[float]] = []

    def control(self, *, t: float, x_observed: np.ndarray) -> np.ndarray:
        l = control_index(t, self.tc, self.N)
        carry = self.inner.carry
        if l != self._planned and carry is not None and t < carry.t_end - 1e-9:
            self._planned = l
            t0 = time.perf_counter()
            e = self.predict_error(t=t, x_observed=x_observed)
            if self.J is None and np.all(np.isfinite(e)):
                self.J = self.jacobian(t=t, x_observed=x_observed, e=e)
            if np.all(np.isfinite(e)):
                step = np.linalg.lstsq(self.J, e, rcond=CONDITION)[0]
                self.offset = np.clip(self.offset - step, -self.bounds, self.bounds)
                carry.retarget(t=t, offset=self.offset, c_O=self.inner.c_O)
            self.planning_time_s.append(time.perf_counter() - t0)
        return self.inner.control(t=t, x_observed=x_observed)

    def jacobian(self, *, t: float, x_observed: np.ndarray, e: np.ndarray) -> np.ndarray:
        """d e / d offset (3, 3) by central differences on the planner, each part of the
        offset stepped by the task's tolerance in it; the replans' Newton steps use it."""
        J = np.eye(3)
        carry, base = self.inner.carry, self.inner.carry.offset.copy()
        for i in range(3):
            ends = []
            for sign in (1.0, -1.0):
                carry.offset = base.copy()
                carry.offset[i] += sign * self.steps[i]
                ends.append(self.predict_error(t=t, x_observed=x_observed, record=False))
            if np.all(np.isfinite(ends)):
                J[:, i] = (ends[0] - ends[1]) / (2 * self.steps[i])
        carry.offset = base
        return J

    def predict_error(self, *, t: float, x_observed: np.ndarray,
                      record: bool = True) -> np.ndarray:
        """The end pose's error (x, y [m], yaw [rad]) of the closed loop rolled out on the
        planner from the observed canonical state x_observed (27,) at time t [s] to the
        horizon; NaN if the rollout diverged."""
        import mujoco

        # A copy of the push in its present state (``PushController.__deepcopy__``: the
        # model and working data shared, the reference and filters its own).
        e, clone = self.planner, copy.deepcopy(self.inner)
        m, d = e.model, e.data
        mujoco.mj_resetData(m, d)
        x = e.from_canonical(x_observed)
        d.qpos[:], d.qvel[:] = x[:m.nq], x[m.nq:]
        d.ctrl[:] = 0.0
        xc = np.asarray(x_observed, dtype=float)
        for k in range(int(round(t / self.h)), self.K):
            e._clear_warnings(d)
            mujoco.mj_step1(m, d)
            u = clone.control(t=k * self.h, x_observed=xc)
            d.ctrl[:7] = np.asarray(u, dtype=float) + d.qfrc_bias[:7]
            mujoco.mj_step2(m, d)
            x_next = e._next_state(d)
            if not np.all(np.isfinite(x_next)):
                return np.full(3, np.nan)
            xc = e.to_canonical(x_next)
        rpy = rpy_from_matrix(quat_to_matrix(xc[7:11]))
        err = np.array([*(xc[11:13] - self.goal[:2]),
                        self.task.orientation_error_rpy(rpy)[2]])
        if record:
            self.predicted_error.append([float(v) for v in err])
        return err

    def stats(self) -> dict:
        """Each replan's planning time [s] and the offset the replans ended at (x, y [m],
        yaw [rad])."""
        return {"planning_time_s": list(self.planning_time_s),
                "offset": [float(v) for v in self.offset],
                "jacobian": None if self.J is None else self.J.tolist()}
