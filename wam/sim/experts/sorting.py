"""Ball sorting: close on the ball (until the opening stops shrinking), lift it clear of the
bins (its bottom 20 mm above their rims), carry it over the bin of its class
(privileged: the class the pads feel once the grasp has closed), lower it into the bin to
3 mm above its floor (a ball dropped from the rim hits the floor at 0.9 m/s and sinks 3 mm
into it for a substep) and open the hand to the ball's diameter + 12 mm, then hold still.
Everything before the carry is the same for both classes."""

from __future__ import annotations

import numpy as np

from wam.sim.experts.base import ARRIVED, Expert
from wam.sim.signals import CONTACT_N
from wam.sim.tasks.ball_sorting import BALL_R, BIN_H, BIN_WALL, BallSorting

CARRY_Z = BIN_H + BALL_R + 0.02  # m: ball centre height while carrying
DROP_Z = BIN_WALL + BALL_R + 0.003  # m: ball centre height when it is let go (3 mm above the bin's floor)
OPEN = 2 * BALL_R + 0.012  # m: gripper target that lets go (the fingers stay clear of the bin's walls)
SETTLED = 0.0002  # m: the grasp has closed when the opening changes less than this in a step


class SortingExpert(Expert):
    task_class = BallSorting
    env: BallSorting
    quiet_phases = frozenset({"release"})
    correction_phases = frozenset({"carry"})

    def _plan(self, obs: dict, tip: np.ndarray) -> np.ndarray:
        if self.phase == "start":
            self.phase = "close"
        if self.phase == "close":
            opening = self.env.robot.opening()
            settled = self.mark is not None and abs(opening - self.mark) < SETTLED
            if self._felt(obs) <= CONTACT_N or not settled:
                self.mark = opening
                return np.zeros(3)
            self.phase, self.mark = "lift", np.r_[tip[:2], CARRY_Z]
        if self.phase == "lift":
            assert isinstance(self.mark, np.ndarray), "the closed grasp marks the point to lift to"
            if np.linalg.norm(self.mark - tip) < ARRIVED:
                self.phase = "carry"
            return self._toward(tip, self.mark)
        drop = self.env.bin_drop_point(self.env.target_bin())
        if self.phase == "carry":
            goal = np.r_[drop[:2], CARRY_Z]
            if np.linalg.norm(goal - tip) < ARRIVED:
                self.phase = "lower"
            return self._toward(tip, goal)
        if self.phase == "lower":
            goal = np.r_[drop[:2], DROP_Z]
            if np.linalg.norm(goal - tip) < ARRIVED:
                self.phase = "release"
            return self._toward(tip, goal)
        return np.zeros(3)

    def _turn(self, rot: np.ndarray) -> np.ndarray:
        return np.zeros(3)  # a ball has no axis to keep upright

    def _grip(self) -> float:
        return OPEN if self.phase == "release" else 0.0
