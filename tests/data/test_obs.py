"""Observation conversion shared by the sampler and evaluation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from wam.configure import load_config
from wam.data.obs import ObsHistory, env_obs_to_policy


def env_obs(step: int, size: int = 8) -> dict[str, np.ndarray]:
    return {
        "image": np.full((3, size, size), step, dtype=np.uint8),
        "tactile_left": np.full((3, 10, 14), float(step), dtype=np.float32),
        "tactile_right": np.full((3, 10, 14), -float(step), dtype=np.float32),
        "proprio": np.full((10,), float(step), dtype=np.float32),
    }


def test_single_step_conversion_and_pad_choice():
    config = load_config(overrides=["obs.image_size=8", "obs.tactile_pad=right"])
    out = env_obs_to_policy(env_obs(51), config)
    assert out["image"].shape == (1, 3, 8, 8) and out["image"].dtype == torch.float32
    assert torch.allclose(out["image"], torch.full_like(out["image"], 51 / 255))
    assert out["tactile"].shape == (1, 3, 10, 14) and float(out["tactile"][0, 0, 0, 0]) == -51.0
    assert out["proprio"].shape == (1, 10)


def test_both_pads_stack_left_then_right_on_the_channel_axis_with_and_without_history():
    config = load_config(overrides=["obs.image_size=8", "obs.tactile_pad=both"])
    assert config.obs.tactile_input_shape == (6, 10, 14) and config.obs.tactile_shape == (3, 10, 14)
    out = env_obs_to_policy(env_obs(7), config)["tactile"]
    assert out.shape == (1, 6, 10, 14)
    assert out[0, :3].eq(7.0).all() and out[0, 3:].eq(-7.0).all()
    history = ObsHistory(
        load_config(overrides=["policy.name=dp", "obs.image_size=8", "horizon.obs=2", "obs.tactile_pad=both"])
    )
    history.push(env_obs(1))
    stacked = history.push(env_obs(2))["tactile"]
    assert stacked.shape == (1, 2, 6, 10, 14) and stacked[0, :, 3, 0, 0].tolist() == [-1.0, -2.0]
    with pytest.raises(ValueError, match="tactile_right"):
        env_obs_to_policy({k: v for k, v in env_obs(0).items() if k != "tactile_right"}, config)


def test_history_repeats_first_frame_then_slides():
    config = load_config(overrides=["policy.name=dp", "obs.image_size=8", "horizon.obs=3"])
    history = ObsHistory(config)
    first = history.push(env_obs(1))
    assert first["proprio"].shape == (1, 3, 10) and first["proprio"][0, :, 0].tolist() == [1, 1, 1]
    history.push(env_obs(2))
    third = history.push(env_obs(3))
    assert third["image"].shape == (1, 3, 3, 8, 8)
    assert third["tactile"][0, :, 0, 0, 0].tolist() == [1, 2, 3]
    history.reset()
    assert history.push(env_obs(9))["proprio"][0, :, 0].tolist() == [9, 9, 9]


def test_history_needed_message():
    config = load_config(overrides=["policy.name=dp", "obs.image_size=8", "horizon.obs=2"])
    with pytest.raises(ValueError, match="ObsHistory"):
        env_obs_to_policy(env_obs(0), config)
    with pytest.raises(ValueError, match="uint8"):
        env_obs_to_policy(
            {**env_obs(0), "image": np.zeros((3, 8, 8), np.float32)}, load_config(overrides=["obs.image_size=8"])
        )


def test_history_of_one_step_is_the_single_step_conversion():
    config = load_config(overrides=["obs.image_size=8"])
    history = ObsHistory(config)
    for step in (4, 5):
        got, expected = history.push(env_obs(step)), env_obs_to_policy(env_obs(step), config)
        assert got.keys() == expected.keys() and all(torch.equal(got[k], expected[k]) for k in got)


def test_a_history_of_the_wrong_length_is_refused():
    config = load_config(overrides=["policy.name=dp", "obs.image_size=8", "horizon.obs=2"])
    three = {k: np.stack([v, v, v]) for k, v in env_obs(0).items()}
    with pytest.raises(ValueError, match="history of 3 frames, horizon.obs=2"):
        env_obs_to_policy(three, config)
    with pytest.raises(ValueError) as single:
        env_obs_to_policy(
            {**env_obs(0), "image": np.zeros((1, 3, 8, 8), np.uint8)}, load_config(overrides=["obs.image_size=8"])
        )
    assert "needs an image with 3 axes" in str(single.value) and "ObsHistory" not in str(single.value)
