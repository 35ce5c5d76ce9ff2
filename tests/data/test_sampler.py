"""Sampler windows: every index is derived from config.horizon; pads are flagged.

The store's frames encode their own position: in episode e at local step k, image pixel
[0, 0, 0] = k, image [1, 0, 0] = e, proprio[0] = tactile[0, 0, 0] = action[0] = k.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from wam.configure import load_config
from wam.data.sampler import EpisodeWindows, split_episodes
from wam.data.store import EpisodeStore, data_layout

LENGTHS = (5, 9, 3)
ATTRS = {"task": "synthetic", "image_size": 4, "control_hz": 10.0, "proprio_dim": 10, "action_dim": 7}


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    store = EpisodeStore.create(tmp_path_factory.mktemp("s") / "indexed.zarr", ATTRS)
    for e, length in enumerate(LENGTHS):
        k = np.arange(length)
        ep = {key: np.zeros((length, *shape), dtype) for key, (shape, dtype) in data_layout(ATTRS).items()}
        ep["image"][:, 0, 0, 0] = k
        ep["image"][:, 1, 0, 0] = e
        ep["proprio"][:, 0] = k
        ep["action"][:, 0] = k
        ep["tactile_left"][:, 0, 0, 0] = k
        ep["tactile_right"][:, 0, 0, 0] = -k
        store.append_episode(ep, seed=e)
    return store


def windows(store, *overrides):
    config = load_config(overrides=["task.name=synthetic", "obs.image_size=4", *overrides])
    return EpisodeWindows(store, config), config


def local_step(image_value: torch.Tensor) -> int:
    return int(round(float(image_value) * 255))


def test_every_step_is_a_start_step(store):
    data, _ = windows(store)
    assert len(data) == sum(LENGTHS)
    starts = [(local_step(data[i]["image"][1, 0, 0]), local_step(data[i]["image"][0, 0, 0])) for i in range(len(data))]
    assert starts == [(e, k) for e, n in enumerate(LENGTHS) for k in range(n)]


@pytest.mark.parametrize("vis, tac", [(0, 0), (1, 1), (8, 1), (2, 4), (3, 20), (50, 0)])
def test_future_targets_are_frames_t_plus_h(store, vis, tac):
    data, _ = windows(store, f"horizon.vis={vis}", f"horizon.tac={tac}")
    i = 0
    for length in LENGTHS:
        for k in range(length):
            item = data[i]
            last = length - 1
            assert local_step(item["future_image"][0, 0, 0]) == min(k + vis, last)
            assert local_step(item["future_image"][1, 0, 0]) == local_step(item["image"][1, 0, 0])
            assert bool(item["future_image_is_pad"]) == (k + vis > last)
            assert float(item["future_tactile"][0, 0, 0]) == min(k + tac, last)
            assert bool(item["future_tactile_is_pad"]) == (k + tac > last)
            i += 1


@pytest.mark.parametrize("horizon", [1, 4, 12])
def test_action_window_repeats_last_action_past_the_end(store, horizon):
    data, _ = windows(store, f"horizon.action={horizon}", f"horizon.execute={horizon}")
    i = 0
    for length in LENGTHS:
        for k in range(length):
            item = data[i]
            want = np.minimum(np.arange(k, k + horizon), length - 1)
            assert item["action"].shape == (horizon, 7)
            assert item["action"][:, 0].tolist() == want.tolist()
            assert item["action_is_pad"].tolist() == (np.arange(k, k + horizon) > length - 1).tolist()
            i += 1


def test_single_frame_observation_has_no_time_axis(store):
    item = windows(store)[0][2]
    assert item["image"].shape == (3, 4, 4) and item["tactile"].shape == (3, 10, 14)
    assert item["proprio"].shape == (10,) and "obs_is_pad" not in item
    assert item["image"].dtype == torch.float32 and float(item["image"].max()) <= 1.0


@pytest.mark.parametrize("n_obs", [2, 3, 7])
def test_history_repeats_first_frame_at_episode_start(store, n_obs):
    data, _ = windows(store, "policy.name=dp_vt", f"horizon.obs={n_obs}", "obs.tactile_pad=right")
    i = 0
    for length in LENGTHS:
        for k in range(length):
            item = data[i]
            frames = np.arange(k - n_obs + 1, k + 1)
            assert item["image"].shape == (n_obs, 3, 4, 4) and item["proprio"].shape == (n_obs, 10)
            assert item["proprio"][:, 0].tolist() == np.maximum(frames, 0).tolist()
            assert item["tactile"][:, 0, 0, 0].tolist() == (-np.maximum(frames, 0)).tolist()
            assert item["obs_is_pad"].tolist() == (frames < 0).tolist()
            i += 1


def test_both_pads_feed_the_windows_and_their_future_touch(store):
    data, _ = windows(store, "obs.tactile_pad=both")
    right, _ = windows(store, "obs.tactile_pad=right")
    left, _ = windows(store)
    item = data[3]
    assert item["tactile"].shape == (6, 10, 14) and item["future_tactile"].shape == (6, 10, 14)
    for key in ("tactile", "future_tactile"):
        assert torch.equal(item[key][:3], left[3][key]) and torch.equal(item[key][3:], right[3][key])


def test_windows_collate_into_a_batch(store):
    data, config = windows(store, "policy.name=dp", "horizon.obs=2")
    batch = torch.utils.data.default_collate([data[i] for i in range(4)])
    assert batch["image"].shape == (4, 2, 3, 4, 4)
    assert batch["action"].shape == (4, config.horizon.action, 7)
    assert batch["future_image"].shape == (4, 3, 4, 4) and batch["future_tactile"].shape == (4, 3, 10, 14)


def test_episode_subset_and_split(store):
    config = load_config(overrides=["task.name=synthetic", "obs.image_size=4"])
    assert len(EpisodeWindows(store, config, episodes=[1])) == LENGTHS[1]
    assert split_episodes(10, 0.0) == (list(range(10)), [])
    assert split_episodes(10, 0.2) == (list(range(8)), [8, 9])
    assert split_episodes(1, 0.5) == ([0], [])
    assert split_episodes(3, 0.1) == ([0, 1], [2])
    assert split_episodes(17, 0.1) == (list(range(15)), [15, 16])  # 1.7 episodes round to 2
