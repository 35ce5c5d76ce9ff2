"""Object search: lower the probe into the slot at one end and sweep along it (4 mm per
step); on contact, move 3 mm back and hold still (the task's success asks for the contact to be held while the object
has hardly moved). No noise while holding still next to the found object: that is the goal."""

from __future__ import annotations

import numpy as np

from wam.sim.experts.base import GAIN, Expert
from wam.sim.signals import CONTACT_N
from wam.sim.tasks.object_search import ObjectSearch

SWEEP = 0.004  # m per step along the search slot
BACK_OFF = 0.003  # m moved back after touching the hidden object
CLEAR_COVER = 0.065  # m: the probe tip stays this far above the sweep height until over the slot


class SearchExpert(Expert):
    task_class = ObjectSearch
    env: ObjectSearch
    quiet_phases = frozenset({"hold"})  # standing still next to the found object is the goal
    correction_phases = frozenset({"back_off", "hold"})

    def _plan(self, obs: dict, tip: np.ndarray) -> np.ndarray:
        start, end = self.env.slot_ends()
        direction = (end - start) / np.linalg.norm(end - start)
        if self.phase == "start":
            self.phase = "enter"
        if self.phase == "enter":
            aligned = np.linalg.norm(tip[:2] - start[:2]) < 0.0015
            goal = start if aligned else np.r_[start[:2], max(tip[2], start[2] + CLEAR_COVER)]
            if np.linalg.norm(start - tip) < 0.0015:
                self.phase = "sweep"
            return self._toward(tip, goal)
        if self.phase == "sweep":
            if self._felt(obs) <= CONTACT_N:
                lateral = start + direction * ((tip - start) @ direction) - tip
                return GAIN * lateral + SWEEP * direction
            self.phase = "back_off"
        if self.phase == "back_off":
            self.phase = "hold"
            return -BACK_OFF * direction
        return np.zeros(3)
