"""Sensor shapes come from the data: a store of a 24x40 camera, one pad of a 1x32x32 pressure
map, 8-d state and 6-d actions fixes the config's sizes, and every registered policy trains
on it (parametrised over the registry) with the image resized or cropped to obs.image_size."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tests.policies.conftest import TINY
from wam.config import ConfigError
from wam.configure import load_config
from wam.data.obs import fit_image
from wam.data.store import EpisodeStore, StoreError
from wam.policies import registered_policies

ROBOT = {  # a robot no simulator made
    "task": "my_robot",
    "image_height": 24,
    "image_width": 40,
    "control_hz": 30.0,
    "proprio_dim": 8,
    "action_dim": 6,
    "tactile_shape": [1, 32, 32],
    "pads": ["tactile_right"],
}


def robot_store(path, episodes=(9, 7), attrs=ROBOT):
    store = EpisodeStore.create(path, attrs)
    rng = np.random.default_rng(0)
    for i, length in enumerate(episodes):
        store.append_episode(
            {
                "image": rng.integers(0, 256, (length, 3, 24, 40), dtype=np.uint8),
                "tactile_right": rng.gamma(2.0, 5.0, (length, 1, 32, 32)).astype(np.float32),
                "proprio": rng.normal(size=(length, 8)).astype(np.float32),
                "action": rng.normal(scale=0.01, size=(length, 6)).astype(np.float32),
            },
            seed=i,
        )
    return store


def test_the_store_fixes_the_sensor_sizes_and_a_contradicting_value_names_both(tmp_path):
    store = robot_store(tmp_path / "robot.zarr")
    config = load_config("cpu_small", (*TINY, f"data.path={store.path}", "obs.image_fit=resize"))
    assert config.task.name == "dataset" and config.obs.tactile_pad == "right"
    assert (config.obs.proprio_dim, config.action.dim, tuple(config.obs.tactile_shape)) == (8, 6, (1, 32, 32))
    assert config.task.control_hz == 30.0
    with pytest.raises(
        ConfigError, match=r"key 'obs.proprio_dim': obs.proprio_dim=10 was set, but the store .* holds 8"
    ):
        load_config("cpu_small", (*TINY, f"data.path={store.path}", "obs.proprio_dim=10"))
    with pytest.raises(
        ConfigError, match=r"key 'obs.tactile_pad': obs.tactile_pad='both' was set, but .* holds 'right'"
    ):
        load_config("cpu_small", (*TINY, f"data.path={store.path}", "obs.tactile_pad=both"))
    (tmp_path / "not_a_store").mkdir()
    with pytest.raises(ConfigError, match=r"key 'data.path': .*not_a_store: not a zarr group"):
        load_config("cpu_small", (*TINY, f"data.path={tmp_path / 'not_a_store'}"))


def test_a_store_of_another_image_size_needs_an_image_fit(tmp_path):
    store = robot_store(tmp_path / "robot.zarr")
    config = load_config("cpu_small", (*TINY, f"data.path={store.path}"))  # image_fit: exact
    with pytest.raises(
        StoreError,
        match=r"attrs.image_height x image_width is 24x40, config expects obs.image_size=32 \(set obs.image_fit",
    ):
        store.validate_for(config)


def test_a_simulated_task_keeps_the_simulators_force_field():
    with pytest.raises(ConfigError, match=r"key 'obs.tactile_shape': task peg_insertion reads the simulator's pads"):
        load_config("cpu_small", ("obs.tactile_shape=[1,32,32]",))
    with pytest.raises(ConfigError, match="key 'data.path': task.name=dataset trains on a store"):
        load_config("cpu_small", ("task.name=dataset",))


def test_resize_keeps_the_whole_frame_and_center_crop_its_middle():
    image = torch.zeros(3, 20, 40)
    image[:, :, :10] = 1.0  # the left quarter is white
    resized = fit_image(image, 10, "resize")
    cropped = fit_image(image, 10, "center_crop")  # the central 20x20: columns 10..29, no white
    assert resized.shape == cropped.shape == (3, 10, 10)
    assert resized[:, :, :2].min() > 0.9 and resized[:, :, 3:].max() < 0.1
    assert cropped.max() < 1e-6
    assert fit_image(image[:, :10, :10], 10, "exact") is not None  # square of the size: unchanged
    with pytest.raises(ValueError, match="nothing converts it"):
        fit_image(image, 10, "exact")


@pytest.mark.parametrize(
    "name, fit", [(name, "resize") for name in registered_policies()] + [(registered_policies()[0], "center_crop")]
)
def test_every_policy_trains_a_few_steps_on_a_robots_sensor_shapes(tmp_path, name, fit):
    from wam.train import run_trial

    store = robot_store(tmp_path / "robot.zarr")
    config = load_config(
        "cpu_small",
        (
            f"policy.name={name}",
            *TINY,
            f"data.path={store.path}",
            f"obs.image_fit={fit}",
            "data.val_fraction=0.5",
            "train.steps=3",
            "train.batch_size=4",
            "train.log_every=1",
            "train.threads=1",
            "train.device=cpu",
            "train.num_workers=0",
        ),
    )
    result = run_trial(config, tmp_path / "trial")
    assert result.steps == 3
    assert np.isfinite(result.metrics["train/loss"])
