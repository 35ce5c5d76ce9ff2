"""Scripted experts with privileged state. `make_expert(env, noise, rng)` -> expert.act(obs) -> (7,).

Insertion ("oracle correction", notes/pybullet.md: 48/48): approach the socket's coarse
estimate (off by 2-4 mm, more than the clearance), descend until the pads feel contact,
lift 3 mm, move to the true hole axis (privileged), descend into it. While descending the
EE target is kept DESCEND below the EE (privileged: env.target), so a jammed plug is
pushed with a bounded force instead of the wound-up 2 cm lead. Every demonstration
therefore holds a contact followed by a correction.

Object search: lower the probe into the slot at one end and sweep along it; on contact,
stop and hold still (the task's success asks for the contact to be held while the object
has hardly moved).

All motion is planned for the held object's tip from privileged state, so slip in the
grasp is compensated, and a held object tilted in the grasp (> 1 deg) is turned back
upright with the rotation action. noise: std (m) of Gaussian noise added to the commanded position
deltas, drawn from `rng` (default np.random.default_rng(0)); not while object search
holds still at the found object, which is that task's goal. `clean_action` keeps the last
action without the noise: demonstrations execute the noisy action and record the clean one
(DART), so they show the expert correcting perturbations, never the perturbation itself.
The expert re-initialises itself when it sees the env at step 0.
"""

from __future__ import annotations

import numpy as np

from wam.sim.env import TaskEnv
from wam.sim.signals import CONTACT_N, contact_signal

GAIN = 0.8  # fraction of the remaining tip error commanded per step
DESCEND = 0.002  # m per step near contact
HOVER = 0.006  # m above the socket top before the final descent
LIFT = 0.003  # m lifted after the first contact
UPRIGHT_DEG = 1.0  # tilt of the held object in the grasp above which the expert turns it back
SWEEP = 0.004  # m per step along the search slot
BACK_OFF = 0.003  # m moved back after touching the hidden object
CLEAR_COVER = 0.065  # m: the probe tip stays this far above the sweep height until over the slot


def upright(axis: np.ndarray) -> np.ndarray:
    """World axis-angle (3,) rad turning the held object's axis (3,) GAIN of the way to vertical."""
    cross = np.cross(axis, (0.0, 0.0, 1.0))
    norm = np.linalg.norm(cross)
    if norm < np.sin(np.radians(UPRIGHT_DEG)):
        return np.zeros(3)
    return GAIN * np.arcsin(min(norm, 1.0)) * cross / norm


class Expert:
    """Base: phase bookkeeping, noise and the (7,) action layout."""

    quiet_phases: frozenset[str] = frozenset()  # phases whose command is exact (no noise)

    def __init__(self, env: TaskEnv, noise: float = 0.0, rng: np.random.Generator | None = None):
        self.env, self.noise = env, float(noise)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.phase, self.mark = "start", None
        self.clean_action: np.ndarray | None = None

    def act(self, obs: dict) -> np.ndarray:
        if self.env.steps == 0 and self.phase != "start":
            self.phase, self.mark = "start", None
        tip, rot = self.env.held_pose()
        delta = np.clip(self._plan(obs, tip), -self.env.config.max_delta_m, self.env.config.max_delta_m)
        self.clean_action = np.concatenate([delta, upright(rot[:, 2]), [0.0]]).astype(np.float32)
        if self.noise > 0 and self.phase not in self.quiet_phases:
            return np.concatenate([delta + self.rng.normal(0.0, self.noise, 3), self.clean_action[3:]]).astype(np.float32)
        return self.clean_action.copy()

    def _toward(self, tip: np.ndarray, goal: np.ndarray) -> np.ndarray:
        return GAIN * (goal - tip)

    def _plan(self, obs: dict, tip: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class InsertionExpert(Expert):
    def _plan(self, obs: dict, tip: np.ndarray) -> np.ndarray:
        env = self.env
        coarse, true = env.coarse_estimate, env.socket_position()
        if self.phase == "start":
            self.phase = "approach"
        if self.phase == "approach":
            goal = coarse + [0, 0, HOVER]
            if np.linalg.norm(goal - tip) < 0.0015:
                self.phase = "descend"
            return self._toward(tip, goal)
        if self.phase == "descend":
            if contact_signal(obs) > CONTACT_N:
                self.phase, self.mark = "lift", tip + [0, 0, LIFT]
            else:
                return np.r_[GAIN * (coarse[:2] - tip[:2]), self._press(obs)]
        if self.phase == "lift":
            if abs(self.mark[2] - tip[2]) < 0.001:
                self.phase = "align"
            return self._toward(tip, self.mark)
        if self.phase == "align":
            goal = np.r_[true[:2], self.mark[2]]
            if np.linalg.norm(goal[:2] - tip[:2]) < 0.0003:
                self.phase = "insert"
            return self._toward(tip, goal)
        return np.r_[GAIN * (true[:2] - tip[:2]), self._press(obs)]

    def _press(self, obs: dict) -> float:
        """z delta that puts the EE target DESCEND below the EE: a bounded push, no wind-up."""
        return float(obs["proprio"][2] - DESCEND - self.env.target[2])


class SearchExpert(Expert):
    quiet_phases = frozenset({"hold"})  # standing still next to the found object is the goal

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
            if contact_signal(obs) <= CONTACT_N:
                lateral = start + direction * ((tip - start) @ direction) - tip
                return GAIN * lateral + SWEEP * direction
            self.phase = "back_off"
        if self.phase == "back_off":
            self.phase = "hold"
            return -BACK_OFF * direction
        return np.zeros(3)


EXPERTS = {"insertion": InsertionExpert, "search": SearchExpert}


def make_expert(env: TaskEnv, noise: float = 0.0, rng: np.random.Generator | None = None) -> Expert:
    """The scripted expert for env's task (chosen by the task's `expert_kind`)."""
    return EXPERTS[env.expert_kind](env, noise, rng)
