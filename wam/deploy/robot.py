"""The Robot a control loop drives: what a lab implements for its arm, camera and tactile sensor.

One time step's observation, in policy units (the keys the policy reads; extra keys are ignored):
    image    float32 (3, S, S) RGB in [0, 1], channels first      S: the policy's obs.image_size
    tactile  float32 (3, 10, 14) N per taxel: normal, shear along pad x, shear along pad z
             (only for a policy that reads touch: obs.tactile)
    proprio  float32 (P,) EE position (3, m), EE rotation 6D (6: the first two columns of the
             rotation matrix), gripper opening (1, m)
One action: float32 (A,) in physical units (wam.shapes.ACTION_LAYOUT): delta EE position (3, m,
world frame), delta EE rotation (3, rad, world-frame axis-angle vector), gripper target opening
(1, m).

How an episode ends: after every act() the loop asks `robot.done()` when the robot has that
method (a sim's success or time limit; a lab's button, a force limit, a task detector), and
stops at the loop's max_steps whether or not it has one (a robot without done() needs
max_steps). At the end it records `robot.success()` when the robot has that method, else the
outcome is unknown (None). Both are optional so a bare arm needs only the three methods.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Protocol

import numpy as np

from wam.runtime.manifest import ObservationSpec
from wam.runtime.observation import batched_observation


class Robot(Protocol):
    """reset() -> observe() -> act(action) -> observe() -> ... (see the module docstring).

    Optional: done() -> bool (the episode is over), success() -> bool (it succeeded)."""

    def reset(self) -> None:
        """Bring the robot and the scene to the start of an episode (blocking: not timed)."""

    def observe(self) -> Mapping[str, np.ndarray]:
        """The latest observation of one time step, in policy units."""

    def act(self, action: np.ndarray) -> None:
        """Send one (A,) action in physical units; return once it is commanded."""


def episode_done(robot: Robot) -> bool:
    """robot.done() where the robot has it, else False (the loop's max_steps ends the episode)."""
    done = getattr(robot, "done", None)
    return bool(done()) if done is not None else False


def episode_success(robot: Robot) -> bool | None:
    """robot.success() where the robot has it, else None (unknown)."""
    success = getattr(robot, "success", None)
    return bool(success()) if success is not None else None


def step_specs(specs: tuple[ObservationSpec, ...], n_obs: int) -> tuple[ObservationSpec, ...]:
    """The specs of one time step: a policy's input specs (a manifest's) without their leading
    time axis when it reads n_obs = T > 1 frames."""
    return specs if n_obs == 1 else tuple(replace(s, shape=s.shape[1:]) for s in specs)


def checked_observation(
    obs: Mapping[str, np.ndarray], specs: tuple[ObservationSpec, ...], source: str
) -> dict[str, np.ndarray]:
    """The keys of `specs` (one time step each) as float32 copies (a robot may reuse its
    buffers); ValueError naming `source` and the key for a missing key, a wrong shape or
    dtype, non-finite values (wam.runtime.observation's checks) or a batch."""
    checked, batched = batched_observation(obs, specs, source)
    if batched:
        shapes = {k: tuple(np.shape(obs[k])) for k in checked}
        raise ValueError(f"{source}: the observation has a batch axis ({shapes}); a Robot observes one time step")
    return {k: v[0].copy() for k, v in checked.items()}
