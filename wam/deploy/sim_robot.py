"""The pybullet tasks as the reference Robot: what a lab's adapter for its arm looks like, and
the check that the control loop drives a policy exactly as `wam eval` does.

Episode i starts from env.reset(seeds[i]) (the seeds of wam.sim.evaluate.eval_seeds for the
same starts as `wam eval`); observe() is the env's latest observation in policy units
(wam.data.obs.raw_to_policy: image / 255, the field of the obs.tactile_pads, proprio), act() is
one env.step; done() and success() come from the env's info (success, failure, time limit
task.max_steps).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from wam.config import Config
from wam.data.obs import raw_to_policy
from wam.sim import TASKS, make_env


class SimRobot:
    """A wam.sim TaskEnv of `config`'s task at obs.image_size behind the Robot protocol.

    `env`, `seed` (of the current episode) and `raw` (the env's latest observation, env units)
    are there for privileged actors such as the scripted expert. Close it (or use it as a
    context manager) to free the simulator."""

    def __init__(self, config: Config, seeds: Sequence[int]):
        if config.task.name not in TASKS:
            raise ValueError(f"task '{config.task.name}' has no simulator: give a task of {sorted(TASKS)} (--task)")
        self.config, self.seeds = config, [int(s) for s in seeds]
        self.env = make_env(config.task, config.obs.image_size)
        self.episode = -1
        self.raw: dict[str, np.ndarray] = {}
        self.info: dict[str, Any] = {}

    @property
    def seed(self) -> int:
        return self.seeds[self.episode]

    def reset(self) -> None:
        """The next seed's start; RuntimeError once every seed has been used."""
        if self.episode + 1 >= len(self.seeds):
            raise RuntimeError(f"SimRobot: all {len(self.seeds)} seeds have been run")
        self.episode += 1
        self.raw, self.info = self.env.reset(self.seed), {}

    def observe(self) -> dict[str, np.ndarray]:
        return {k: v.numpy() for k, v in raw_to_policy(self.raw, self.config).items()}

    def act(self, action: np.ndarray) -> None:
        self.raw, self.info = self.env.step(action)

    def done(self) -> bool:
        """The env ended the episode: success, a failure it cannot recover from, or task.max_steps."""
        return bool(self.info.get("done"))

    def success(self) -> bool:
        return bool(self.info.get("success"))

    def close(self) -> None:
        self.env.close()

    def __enter__(self) -> SimRobot:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
