"""`wam data import` of diffusion_policy / ManiFeel zarr replay buffers."""

from __future__ import annotations

import numpy as np
import pytest
import zarr
from click.testing import CliRunner

from wam.cli import main
from wam.data.store import EpisodeStore
from wam.datasets.importer import import_dataset
from wam.datasets.keymap import KeyMap


def test_fixture_arrays_exactly_hwc_to_chw(replay, tmp_path):
    out = tmp_path / "manifeel.zarr"
    result = CliRunner().invoke(main, ["data", "import", str(replay), str(out), "--fps", "10", "--task", "insert"])
    assert result.exit_code == 0, result.output
    store = EpisodeStore.open(out, mode="r")
    source = zarr.open_group(str(replay), mode="r")
    assert store.episode_ends.tolist() == [12, 27, 37] and store.seeds.tolist() == [0, 1, 2]
    data = store.load()
    np.testing.assert_array_equal(data["image"], source["data/img"][:].transpose(0, 3, 1, 2))
    for pad in ("left", "right"):
        field = source[f"data/tactile_force_field_{pad}"][:]
        np.testing.assert_array_equal(data[f"tactile_{pad}"], field.transpose(0, 3, 1, 2))
    np.testing.assert_array_equal(data["proprio"], source["data/state"][:])
    np.testing.assert_array_equal(data["action"], source["data/action"][:])
    attrs = store.attrs
    assert attrs["task"] == "insert" and attrs["control_hz"] == 10.0
    assert (attrs["image_height"], attrs["image_width"], attrs["tactile_shape"]) == (96, 128, [3, 10, 14])
    assert attrs["source"]["format"] == "zarr-replay" and attrs["source"]["zarr_format"] == 2
    assert "from hwc" in attrs["arrays"]["tactile_left"]["meaning"]


def test_no_frame_rate_is_refused(replay, tmp_path):
    with pytest.raises(ValueError, match="records no frame rate; give --fps"):
        import_dataset(replay, tmp_path / "out.zarr", KeyMap())
    assert not (tmp_path / "out.zarr").exists()


def _replay_buffer(path, arrays: dict[str, np.ndarray], ends: list[int]) -> None:
    """A zarr v3 replay buffer with these data arrays."""
    group = zarr.open_group(str(path), mode="w-", zarr_format=3)
    for key, value in arrays.items():
        group.create_array(f"data/{key}", data=value)
    group.create_array("meta/episode_ends", data=np.array(ends, dtype=np.int64))


def test_float_images_and_2d_tactile_maps(tmp_path):
    """ManiFeel's float images in [0, 1] become uint8; a (h, w) map becomes (1, h, w)."""
    rng = np.random.default_rng(0)
    image = rng.uniform(0, 1, (9, 8, 12, 3)).astype(np.float32)
    pressure = rng.normal(size=(9, 5, 6)).astype(np.float32)
    _replay_buffer(
        tmp_path / "float.zarr",
        {"image": image, "tactile": pressure, "state": rng.normal(size=(9, 7)), "action": rng.normal(size=(9, 6))},
        [4, 9],
    )
    summary = import_dataset(tmp_path / "float.zarr", tmp_path / "out.zarr", KeyMap(fps=5.0))
    data = EpisodeStore.open(tmp_path / "out.zarr", mode="r").load()
    np.testing.assert_array_equal(data["image"], np.round(image * 255).astype(np.uint8).transpose(0, 3, 1, 2))
    np.testing.assert_array_equal(data["tactile_left"], pressure[:, None])
    assert data["proprio"].dtype == np.float32 and data["proprio"].shape == (9, 7)
    assert summary.plan.tactile_shape == (1, 5, 6)


def test_axis_order_and_keys_from_the_key_map(tmp_path):
    """A camera stored channels first and tactile keys without 'tactile' in their names."""
    rng = np.random.default_rng(1)
    frames = rng.integers(0, 256, (6, 3, 8, 10), dtype=np.uint8)
    fingers = {k: rng.normal(size=(6, 2, 4, 5)).astype(np.float32) for k in ("finger_a", "finger_b")}
    _replay_buffer(
        tmp_path / "chw.zarr",
        {"cam": frames, **fingers, "robot_eef_pose": rng.normal(size=(6, 6)), "act": rng.normal(size=(6, 7))},
        [6],
    )
    keymap = tmp_path / "map.yaml"
    keymap.write_text(
        "fps: 15\ncamera: {key: cam, axes: chw}\n"
        "tactile: [{key: finger_a, pad: right}, finger_b]\nstate: robot_eef_pose\naction: act\n"
    )
    result = CliRunner().invoke(
        main, ["data", "import", str(tmp_path / "chw.zarr"), str(tmp_path / "o.zarr"), "--map", str(keymap)]
    )
    assert result.exit_code == 0, result.output
    data = EpisodeStore.open(tmp_path / "o.zarr", mode="r").load()
    np.testing.assert_array_equal(data["image"], frames)
    np.testing.assert_array_equal(data["tactile_right"], fingers["finger_a"])
    np.testing.assert_array_equal(data["tactile_left"], fingers["finger_b"])
