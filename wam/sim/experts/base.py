"""The expert base class: phase bookkeeping, exploration noise and the (7,) action layout.

An expert plans, from privileged state, a position delta for the held object's tip
(`_plan`, m), a world-frame rotation delta (`_turn`, axis-angle rad; by default: turn a
held object tilted in the grasp (> 1 deg) back upright) and a gripper target (`_grip`, m;
by default 0: squeeze). All motion is planned for the held object's tip, so slip in the
grasp is compensated. noise: std (m) of Gaussian noise added to the commanded position
deltas, drawn from `rng` (default np.random.default_rng(0)), except in `quiet_phases`.
`clean_action` keeps the last action without the noise: demonstrations execute the noisy
action and record the clean one (DART), so they show the expert correcting perturbations,
never the perturbation itself. The expert re-initialises itself when it sees the env at
step 0. Contact is a change of touch: `_felt` is the summed |change| (N) of both pads'
fields since `_rebase` (at the episode start, or where a phase re-arms it), so an imprint
that an earlier contact left in the grasp (a slipped or pivoted part) is not felt as a new
contact. `correction_phases` name the phases that follow a felt contact and act on it
(benchmarks/experts.py counts the episodes that reach one).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from wam.sim.bodies import yaw_of
from wam.sim.env import TaskEnv
from wam.sim.signals import PADS, contact_signal

GAIN = 0.8  # fraction of the remaining tip error commanded per step
ARRIVED = 0.0015  # m: the tip is at a waypoint
UPRIGHT_DEG = 1.0  # tilt of the held object in the grasp above which the expert turns it back
ALIGNED_YAW_DEG = 0.5  # yaw error under which the expert stops turning the part


def upright(axis: np.ndarray) -> np.ndarray:
    """World axis-angle (3,) rad turning the held object's axis (3,) GAIN (0.8) of the way to
    vertical; none within UPRIGHT_DEG (1 deg) of it."""
    cross = np.cross(axis, (0.0, 0.0, 1.0))
    norm = np.linalg.norm(cross)
    if norm < np.sin(np.radians(UPRIGHT_DEG)):
        return np.zeros(3)
    return GAIN * np.arcsin(min(norm, 1.0)) * cross / norm


def yaw_error(rot: np.ndarray, yaw: float, period_deg: float | None) -> float:
    """Turn (rad, about world z) from a part with rotation matrix rot (3, 3) to `yaw` (rad),
    modulo the part's symmetry period (deg); 0 for a round part (period None)."""
    if period_deg is None:
        return 0.0
    period = np.radians(period_deg)
    error = yaw - yaw_of(rot)
    return float((error + period / 2) % period - period / 2)


def align_yaw(rot: np.ndarray, yaw: float, period_deg: float | None) -> np.ndarray:
    """World axis-angle (3,) rad turning the part GAIN (0.8) of the way to `yaw` about world z;
    none within ALIGNED_YAW_DEG (0.5 deg) of it."""
    error = yaw_error(rot, yaw, period_deg)
    return np.zeros(3) if abs(error) < np.radians(ALIGNED_YAW_DEG) else np.array([0.0, 0.0, GAIN * error])


class Expert:
    """Base: phase bookkeeping, noise and the (7,) action layout. Built by make_expert, the one
    place of the defaults (no noise, an RNG seeded 0).

    An expert drives one kind of task, `task_class`: it reads that task's privileged state
    (a subclass re-declares `env` as that class), and refuses an env of another class.
    `mark` is what a phase remembers for a later one: a point (3,) m, or (sorting, while the
    grasp closes) the last gripper opening (m)."""

    task_class: ClassVar[type[TaskEnv]] = TaskEnv
    quiet_phases: frozenset[str] = frozenset()  # phases whose command is exact (no noise)
    correction_phases: frozenset[str] = frozenset()

    def __init__(self, env: TaskEnv, noise: float, rng: np.random.Generator | None):
        if not isinstance(env, self.task_class):
            task = self.task_class.__name__
            raise TypeError(f"{type(self).__name__} drives {task} tasks, not {type(env).__name__} ({env.name!r})")
        self.env, self.noise = env, float(noise)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.phase = "start"
        self.mark: np.ndarray | float | None = None
        self.clean_action: np.ndarray | None = None
        self.baseline: dict[str, np.ndarray] | None = None

    def act(self, obs: dict) -> np.ndarray:
        if self.env.steps == 0 and self.phase != "start":
            self.phase, self.mark, self.baseline = "start", None, None
        if self.baseline is None:
            self._rebase(obs)
        tip, rot = self.env.held_pose()
        delta = np.clip(self._plan(obs, tip), -self.env.config.max_delta_m, self.env.config.max_delta_m)
        self.clean_action = np.concatenate([delta, self._turn(rot), [self._grip()]]).astype(np.float32)
        if self.noise > 0 and self.phase not in self.quiet_phases:
            return np.concatenate([delta + self.rng.normal(0.0, self.noise, 3), self.clean_action[3:]]).astype(
                np.float32
            )
        return self.clean_action.copy()

    def _rebase(self, obs: dict) -> None:
        self.baseline = {pad: np.asarray(obs[pad]).copy() for pad in PADS}

    def _felt(self, obs: dict) -> float:
        """Summed |change| (N) of both pads' force fields since the last `_rebase`."""
        baseline = self.baseline
        if baseline is None:
            raise RuntimeError(f"{type(self).__name__}: no touch baseline to feel against (act() rebases first)")
        return float(contact_signal({pad: np.asarray(obs[pad]) - baseline[pad] for pad in PADS}))

    def _toward(self, tip: np.ndarray, goal: np.ndarray) -> np.ndarray:
        return GAIN * (goal - tip)

    def _plan(self, obs: dict, tip: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _turn(self, rot: np.ndarray) -> np.ndarray:
        return upright(rot[:, 2])

    def _grip(self) -> float:
        return 0.0
