"""TacFF sensor: quiet in free air, structured on a rim, shear that follows the push."""

from __future__ import annotations

import numpy as np

from .simtools import env_factory, move_tip  # noqa: F401  (fixture)


def _both(obs) -> np.ndarray:
    return np.stack([obs["tactile_left"], obs["tactile_right"]])  # (2, 3, 10, 14) N


def test_free_air_grasp_reads_about_zero(env_factory):
    env = env_factory("peg_insertion")
    obs = env.reset(seed=0)
    assert np.abs(_both(obs)).max() < 0.05
    obs, _ = move_tip(env, env.held_pose()[0] + np.array([0.02, -0.01, 0.01]), 5)  # moving, touching nothing
    assert np.abs(_both(obs)).sum() < 1.0


def test_pressing_on_the_rim_gives_a_strong_structured_field(env_factory):
    env = env_factory("peg_insertion")
    env.reset(seed=1)
    move_tip(env, env.socket_position() + np.array([0.004, 0.0, 0.003]), 6)
    obs, _ = move_tip(env, env.socket_position() + np.array([0.004, 0.0, -0.004]), 2)
    field = _both(obs)
    assert np.abs(field[:, 2]).sum() > 5.0  # vertical shear: the rim pushes the peg up in the grasp
    per_column = np.abs(field).sum(axis=(0, 1, 2))  # (14,) the 12 mm peg covers only part of the 17.4 mm pad
    assert per_column.min() < 0.05 * per_column.max()
    assert per_column.max() > 0.5


def _shear_x_after_push(env, seed: int, direction: float) -> float:
    env.reset(seed)
    hole = env.socket_position()
    move_tip(env, hole + np.array([0.0, 0.0, 0.004]), 6)
    move_tip(env, hole + np.array([0.0, 0.0, -0.010]), 6)  # 10 mm inside the hole
    obs, _ = move_tip(env, hole + np.array([direction * 0.006, 0.0, -0.010]), 3)  # into the wall
    return float(_both(obs)[:, 1].sum())


def test_shear_flips_with_the_push_direction(env_factory):
    env = env_factory("peg_insertion", clearance_mm=1.0)
    plus, minus = _shear_x_after_push(env, 2, +1.0), _shear_x_after_push(env, 2, -1.0)
    assert abs(plus) > 1.0 and abs(minus) > 1.0, (plus, minus)
    assert np.sign(plus) == -np.sign(minus), (plus, minus)


def test_untared_normal_channel_shows_the_grip(env_factory):
    env = env_factory("peg_insertion", tactile_tare=False)
    obs = env.reset(seed=0)
    for pad in ("tactile_left", "tactile_right"):
        normal, shear = obs[pad][0], obs[pad][1:]
        assert 15.0 < normal.sum() < 25.0  # the 20 N finger force on the peg
        assert (normal > 0).sum() < normal.size  # the 12 mm peg covers part of the 17.4 mm pad
        assert np.abs(shear).max() < 0.05  # shear stays tared
