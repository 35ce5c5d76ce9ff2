"""TaskEnv action limits (wam/sim/env.py): the per-axis clip of the commanded position delta."""

from __future__ import annotations

import numpy as np
import pytest

from .simtools import env_factory  # noqa: F401  (fixture)


def test_an_oversized_position_delta_moves_the_end_effector_at_most_max_delta_per_step(env_factory):
    """task.max_delta_m=4 mm, three steps commanding 5 cm on x, y and z in free space.
    Checks, from the proprio the policy sees: each step moves the end effector by at most
    4 mm (+0.25 mm tracking) on every axis, in the commanded direction, and the three steps
    together cover most of 3 x 4 mm (the clip limits the step, it does not stop the arm).
    Without the clip the arm runs 18 mm per step (the 2 cm lead limit)."""
    limit = 0.004
    env = env_factory("peg_insertion", max_delta_m=limit)
    start = env.reset(seed=1)["proprio"][:3].copy()
    command = np.array([-0.05, 0.05, 0.05])
    before = start
    for _ in range(3):
        obs, _ = env.step(np.r_[command, 0, 0, 0, 0.0])
        moved = obs["proprio"][:3] - before
        assert np.all(np.abs(moved) <= limit + 0.00025), moved
        before = obs["proprio"][:3]
    travel = (before - start) * np.sign(command)
    assert np.all(travel >= 2.5 * limit), travel


def test_the_commanded_target_runs_at_most_2_cm_ahead_of_the_end_effector(env_factory):
    """task.max_delta_m=5 cm, four steps of 5 cm along +x in free space: each step's target is
    the end effector's position at the step's start plus exactly 2 cm (the lead limit), so the
    arm, which follows a step's target within the step, never covers more than 2 cm per step."""
    env = env_factory("peg_insertion", max_delta_m=0.05)
    before = env.reset(seed=1)["proprio"][:3].astype(np.float64)
    for _ in range(4):
        ee = env.robot.ee_pose()[0]
        obs, _ = env.step(np.r_[0.05, 0.0, 0.0, 0, 0, 0, 0.0])
        assert env.target[0] - ee[0] == pytest.approx(0.02, abs=1e-9)
        moved = obs["proprio"][0] - before[0]
        assert 0.012 < moved <= 0.0205, moved
        before = obs["proprio"][:3].astype(np.float64)
