"""Helpers for the simulator tests (wam/sim): small images, a few seeds, real pybullet."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from wam.config import TaskConfig
from wam.sim import make_env

IMAGE = 32
GREY = (0.6, 0.6, 0.6, 1.0)  # the colour of bodies only tests make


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


def push_to_the_workspace_edge(env, axis: int, sign: int, distance_mm: float) -> None:
    """Raise the EE target to the workspace's top (300 mm above the table: asserted), then push it
    along `axis` (0: x, 1: y) in direction `sign` (+-1), max_delta_m per step, for distance_mm and
    10 steps more: a workspace that ends within distance_mm stops it there."""
    push = np.zeros(7)
    push[2] = env.config.max_delta_m  # up first: clear of everything on the table
    for _ in range(int(np.ceil((0.3 - env.target[2]) / env.config.max_delta_m)) + 5):
        env.step(push)
    assert env.target[2] == pytest.approx(0.3)
    push[2], push[axis] = 0.0, sign * env.config.max_delta_m
    for _ in range(int(distance_mm / (env.config.max_delta_m * 1000.0)) + 10):
        env.step(push)


def move_tip(env, goal: np.ndarray, steps: int, obs=None):
    """Drive the held object's tip toward goal (world, m) for `steps` steps; returns the last (obs, info)."""
    info = None
    for _ in range(steps):
        delta = np.clip(goal - env.held_pose()[0], -0.01, 0.01)
        obs, info = env.step(np.r_[delta, 0, 0, 0, 0.0])
    return obs, info


def constraints(client: int, kind: int) -> list[tuple]:
    """getConstraintInfo of every constraint of `kind` (p.JOINT_GEAR, ...) in the world: parent
    body and link [0], [1], child [2], [3], maxAppliedForce [10], gearRatio [11]."""
    uids = [p.getConstraintUniqueId(i, physicsClientId=client) for i in range(p.getNumConstraints(client))]
    return [info for uid in uids if (info := p.getConstraintInfo(uid, physicsClientId=client))[4] == kind]
