"""Synthetic episodes: shapes, and the temporal structure a model can learn."""

from __future__ import annotations

import numpy as np
import pytest

from wam.config import load_config
from wam.data.synthetic import GRIPPER_OPEN, ensure_synthetic_store, synthetic_episode


@pytest.fixture(scope="module")
def episode():
    return synthetic_episode(np.random.default_rng(3), steps=40, image_size=32)


def test_shapes_and_dtypes(episode):
    assert episode["image"].shape == (40, 3, 32, 32) and episode["image"].dtype == np.uint8
    for pad in ("tactile_left", "tactile_right"):
        assert episode[pad].shape == (40, 3, 10, 14) and episode[pad].dtype == np.float32
    assert episode["proprio"].shape == (40, 10) and episode["action"].shape == (40, 7)


def test_proprio_integrates_the_actions(episode):
    moved = np.diff(episode["proprio"][:, :3], axis=0)
    commanded = episode["action"][:-1, :3]
    free = episode["proprio"][1:, 2] > -0.005 + 1e-6  # where the surface did not stop the EE
    np.testing.assert_allclose(moved[free], commanded[free], atol=1e-6)
    assert np.abs(commanded).max() <= 0.01 + 1e-7


def test_contact_force_rises_and_gripper_closes(episode):
    normal = episode["tactile_left"][:, 0].sum(axis=(1, 2))
    contact = np.flatnonzero(normal > 0)
    assert 3 < contact[0] < 30, "the EE first descends in free space, then touches"
    assert np.all(normal[: contact[0]] == 0) and np.all(normal[contact[0] :] > 0)
    assert normal[-1] > normal[contact[0]]
    assert episode["action"][0, 6] == GRIPPER_OPEN and episode["action"][-1, 6] == 0.0
    np.testing.assert_allclose(episode["tactile_left"][:, 1], -episode["tactile_right"][:, 1])  # mirrored shear x


def test_image_follows_the_motion(episode):
    frames = episode["image"].astype(np.float64)
    red = frames[:, 0].mean(axis=(1, 2))
    assert red[-1] > red[0]  # the marker grows as the EE approaches
    assert np.abs(np.diff(frames, axis=0)).mean() > 0.5


def test_store_is_cached_and_valid(tmp_path):
    config = load_config(
        overrides=["task.name=synthetic", "obs.image_size=16", "data.synthetic_episodes=3", "data.synthetic_steps=5"]
    )
    store = ensure_synthetic_store(config, tmp_path)
    store.validate_for(config)
    assert store.n_episodes == 3 and store.n_steps == 15 and store.seeds.tolist() == [0, 1, 2]
    again = ensure_synthetic_store(config, tmp_path)
    np.testing.assert_array_equal(again.episode(2)["image"], store.episode(2)["image"])
    with pytest.raises(ValueError, match="obs.proprio_dim=10"):
        ensure_synthetic_store(load_config(overrides=["task.name=synthetic", "obs.proprio_dim=9"]), tmp_path)
