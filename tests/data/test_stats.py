"""Normalisation statistics in the format wam.nn.normalizer expects."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from wam.configure import load_config
from wam.data.stats import compute_stats
from wam.data.synthetic import ensure_synthetic_store
from wam.nn.normalizer import Normalizer


def test_stats_match_numpy_and_load_into_the_normalizer(tmp_path):
    config = load_config(
        overrides=[
            "task.name=synthetic",
            "obs.image_size=8",
            "obs.tactile_pad=right",
            "data.synthetic_episodes=3",
            "data.synthetic_steps=30",
        ]
    )
    store = ensure_synthetic_store(config, tmp_path)
    stats = compute_stats(store, config, episodes=[0, 2])
    first, last = store.episode(0), store.episode(2)
    action = np.concatenate([first["action"], last["action"]])
    tactile = np.concatenate([first["tactile_right"], last["tactile_right"]]).astype(np.float64)
    np.testing.assert_allclose(stats["action"]["min"].numpy(), action.min(0))
    np.testing.assert_allclose(stats["action"]["max"].numpy(), action.max(0))
    np.testing.assert_allclose(stats["action"]["mean"].numpy(), action.mean(0), rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(stats["action"]["std"].numpy(), action.std(0), rtol=1e-5, atol=1e-9)
    proprio = np.concatenate([first["proprio"], last["proprio"]])
    np.testing.assert_allclose(stats["proprio"]["min"].numpy(), proprio.min(0))
    np.testing.assert_allclose(stats["proprio"]["max"].numpy(), proprio.max(0))
    np.testing.assert_allclose(stats["tactile"]["mean"].numpy(), tactile.mean((0, 2, 3)), rtol=1e-5)
    np.testing.assert_allclose(stats["tactile"]["std"].numpy(), tactile.std((0, 2, 3)), rtol=1e-5)
    assert stats["proprio"]["min"].shape == (10,) and stats["tactile"]["std"].shape == (3,)
    assert all(v.dtype == torch.float32 for group in stats.values() for v in group.values())
    normalizer = Normalizer(action_dim=7, proprio_dim=10)
    normalizer.load_stats(stats)
    scaled = normalizer.normalize_action(torch.as_tensor(action))
    assert float(scaled.min()) >= -1 - 1e-5 and float(scaled.max()) <= 1 + 1e-5


def test_no_steps_selected_is_an_error_naming_the_store(tmp_path):
    config = load_config(overrides=["task.name=synthetic", "obs.image_size=8", "data.synthetic_episodes=2"])
    store = ensure_synthetic_store(config, tmp_path)
    with pytest.raises(ValueError, match="no steps to compute normalisation statistics"):
        compute_stats(store, config, episodes=[])
