"""What a lab does with its data: import the fixture written by the real lerobot (a 240x320
AV1 camera, a 1x32x32 pressure map) and train every registered policy a few steps on it
(parametrised over the registry); import the diffusion_policy/ManiFeel replay buffer and train
on it too. No simulator: the config takes the sizes from the store (task.name=dataset)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.datasets.conftest import LEROBOT
from tests.policies.conftest import TINY
from wam.configure import load_config
from wam.datasets.importer import import_dataset
from wam.datasets.keymap import KeyMap
from wam.policies import registered_policies

STEPS = ("train.steps=2", "train.batch_size=4", "train.log_every=1", "train.threads=1", "train.device=cpu")


@pytest.fixture(scope="module")
def imported(tmp_path_factory, replay):
    root = tmp_path_factory.mktemp("imports")
    import_dataset(LEROBOT, root / "lerobot_peg.zarr", KeyMap())
    import_dataset(replay, root / "manifeel.zarr", KeyMap(fps=30.0))
    return root


def _train(store, tmp_path, *overrides):
    from wam.train import run_trial

    config = load_config(
        "cpu_small", (*TINY, f"data.path={store}", "obs.image_fit=resize", "data.val_fraction=0.34", *STEPS, *overrides)
    )
    return config, run_trial(config, tmp_path / "trial")


@pytest.mark.parametrize("name", registered_policies())
def test_every_policy_trains_on_the_lerobot_import(imported, tmp_path, name):
    config, result = _train(imported / "lerobot_peg.zarr", tmp_path, f"policy.name={name}")
    assert config.task.name == "dataset" and tuple(config.obs.tactile_shape) == (1, 32, 32)
    assert (config.obs.proprio_dim, config.action.dim, config.task.control_hz) == (8, 7, 30.0)
    assert result.steps == 2 and np.isfinite(result.metrics["train/loss"])
    assert result.success_rate_best is None and "val/pos_mm_h" in result.metrics


def test_a_policy_trains_on_the_replay_buffer_import(imported, tmp_path):
    config, result = _train(imported / "manifeel.zarr", tmp_path, "policy.name=agile_wam")
    assert tuple(config.obs.tactile_shape) == (3, 10, 14) and config.obs.proprio_dim == 8
    assert result.steps == 2 and np.isfinite(result.metrics["train/loss"])
