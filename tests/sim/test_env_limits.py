"""TaskEnv action limits (wam/sim/env.py): the per-axis clip of the commanded position delta."""

from __future__ import annotations

import numpy as np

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
