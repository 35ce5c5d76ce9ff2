"""Helpers for the simulator tests (wam/sim): small images, a few seeds, real pybullet."""

from __future__ import annotations

import numpy as np
import pytest

from wam.config import TaskConfig
from wam.sim import make_env

IMAGE = 32


@pytest.fixture
def env_factory():
    """make(name, **task_overrides) -> env; every env made is closed after the test."""
    made = []

    def make(name: str, **overrides):
        env = make_env(TaskConfig(name=name, **overrides), IMAGE)
        made.append(env)
        return env

    yield make
    for env in made:
        env.close()


def move_tip(env, goal: np.ndarray, steps: int, obs=None):
    """Drive the held object's tip toward goal (world, m) for `steps` steps; returns the last (obs, info)."""
    info = None
    for _ in range(steps):
        delta = np.clip(goal - env.held_pose()[0], -0.01, 0.01)
        obs, info = env.step(np.r_[delta, 0, 0, 0, 0.0])
    return obs, info
