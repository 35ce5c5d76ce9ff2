"""Insertion and threading experts ("oracle correction": on a felt contact, go to the true target).

Insertion: turn the plug to the socket's yaw (privileged, modulo the plug's symmetry; within
1 deg) while approaching the socket's coarse estimate (off by 2-4 mm, more than the
clearance), descend until the pads feel contact, lift 3 mm, move to the true hole axis
(privileged; within 0.3 mm), descend into it. While descending the EE target is kept DESCEND
(2 mm) below the EE (privileged: env.target), so a jammed plug is pushed with a bounded force
instead of the wound-up 2 cm lead. Every demonstration therefore holds a contact followed by a correction.

Threading: the same approach, contact and correction onto the bolt's or socket's axis;
once the thread has engaged (the part pressed onto it while aligned, wam/sim/thread.py)
the expert keeps the part on the axis, turns it clockwise seen from above at the full
rotation step (task.max_delta_rad) and lowers the hand by what that turn advances the thread
(privileged pitch): pushing harder only slides the grasp down the held part.
"""

from __future__ import annotations

import numpy as np

from wam.sim.experts.base import ARRIVED, GAIN, Expert, align_yaw, upright, yaw_error
from wam.sim.signals import CONTACT_N

DESCEND = 0.002  # m: the EE target's lead below the EE while pushing
HOVER = 0.006  # m above the socket top before the final descent
LIFT = 0.003  # m lifted after the first contact
ALIGNED = 0.0003  # m: the tip is on the hole axis
YAW_READY_DEG = 1.0  # the plug is turned to the socket within this before it descends


class InsertionExpert(Expert):
    correction_phases = frozenset({"lift", "align"})

    def _plan(self, obs: dict, tip: np.ndarray) -> np.ndarray:
        env = self.env
        coarse, true = env.coarse_estimate, env.socket_position()
        if self.phase == "start":
            self.phase = "approach"
        if self.phase == "approach":
            goal = coarse + [0, 0, HOVER]
            if np.linalg.norm(goal - tip) < ARRIVED and self._yaw_ready():
                self.phase = "descend"
                self._rebase(obs)
            return self._toward(tip, goal)
        if self.phase == "descend":
            if self._felt(obs) > CONTACT_N:
                self.phase, self.mark = "lift", tip + [0, 0, LIFT]
            else:
                return np.r_[GAIN * (coarse[:2] - tip[:2]), self._press(obs, DESCEND)]
        if self.phase == "lift":
            if abs(self.mark[2] - tip[2]) < 0.001:
                self.phase = "align"
            return self._toward(tip, self.mark)
        if self.phase == "align":
            goal = np.r_[true[:2], self.mark[2]]
            if np.linalg.norm(goal[:2] - tip[:2]) < ALIGNED:
                self.phase = "insert"
            return self._toward(tip, goal)
        return np.r_[GAIN * (true[:2] - tip[:2]), self._press(obs, DESCEND)]

    def _turn(self, rot: np.ndarray) -> np.ndarray:
        return upright(rot[:, 2]) + align_yaw(rot, self.env.socket_yaw, self.env.yaw_period_deg)

    def _yaw_ready(self) -> bool:
        rot = self.env.held_pose()[1]
        return abs(yaw_error(rot, self.env.socket_yaw, self.env.yaw_period_deg)) < np.radians(YAW_READY_DEG)

    def _press(self, obs: dict, lead: float) -> float:
        """z delta that puts the EE target `lead` (m) below the EE: a bounded push, no wind-up."""
        return float(obs["proprio"][2] - lead - self.env.target[2])


class ThreadExpert(InsertionExpert):
    def _plan(self, obs: dict, tip: np.ndarray) -> np.ndarray:
        env = self.env
        if env.thread.engaged:
            self.phase = "screw"
            feed = env.pitch * env.config.max_delta_rad / (2 * np.pi)
            return np.r_[GAIN * (env.socket_position()[:2] - tip[:2]), -feed]
        return super()._plan(obs, tip)

    def _turn(self, rot: np.ndarray) -> np.ndarray:
        if self.phase != "screw":
            return super()._turn(rot)
        return upright(rot[:, 2]) + np.array([0.0, 0.0, -self.env.config.max_delta_rad])
