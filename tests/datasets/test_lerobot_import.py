"""`wam data import` of the LeRobot v3.0 fixture written by lerobot 0.7.1."""

from __future__ import annotations

import json
import shutil

import imageio.v3 as iio
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import yaml
from click.testing import CliRunner

from tests.datasets.conftest import LENGTHS, LEROBOT, fixture_wrist_image
from wam.cli import main
from wam.data.store import EpisodeStore
from wam.datasets.importer import import_dataset
from wam.datasets.keymap import KeyMap, read_keymap


@pytest.fixture(scope="module")
def imported(tmp_path_factory) -> EpisodeStore:
    out = tmp_path_factory.mktemp("lerobot") / "pressure.zarr"
    result = CliRunner().invoke(main, ["data", "import", str(LEROBOT), str(out)])
    assert result.exit_code == 0, result.output
    assert "3 episodes, 37 frames" in result.output
    return EpisodeStore.open(out, mode="r")


def test_shapes_lengths_and_attrs(imported):
    assert imported.episode_ends.tolist() == np.cumsum(LENGTHS).tolist()
    assert imported.seeds.tolist() == [0, 1, 2]
    shapes = {k: v.shape for k, v in imported.load().items()}
    assert shapes == {
        "image": (37, 3, 240, 320),
        "tactile_left": (37, 1, 32, 32),
        "proprio": (37, 8),
        "action": (37, 7),
    }
    attrs = imported.attrs
    assert attrs["task"] == "lerobot_pressure32" and attrs["control_hz"] == 30.0
    assert (attrs["image_height"], attrs["image_width"]) == (240, 320)
    assert attrs["tactile_shape"] == [1, 32, 32] and attrs["pads"] == ["tactile_left"]
    assert (attrs["proprio_dim"], attrs["action_dim"]) == (8, 7)
    assert attrs["arrays"]["proprio"]["names"] == ["x", "y", "z", "qx", "qy", "qz", "qw", "gripper"]
    assert attrs["arrays"]["action"]["names"][-1] == "gripper"
    assert "not converted" in attrs["arrays"]["proprio"]["meaning"]
    assert {a["unit"] for k, a in attrs["arrays"].items() if k != "image"} == {"unknown"}
    source = attrs["source"]
    assert source["format"] == "lerobot" and source["codebase_version"] == "v3.0"
    assert source["tasks"] == ["insert the peg", "press the button"]


def test_numbers_equal_pyarrows_own_read(imported):
    table = pq.read_table(LEROBOT / "data/chunk-000/file-000.parquet")
    tactile = np.array(table.column("observation.tactile").to_pylist(), dtype=np.float32)
    np.testing.assert_array_equal(imported.load(("tactile_left",))["tactile_left"], tactile)
    state = np.array(table.column("observation.state").to_pylist(), dtype=np.float32)
    np.testing.assert_array_equal(imported.load(("proprio",))["proprio"], state)
    action = np.array(table.column("action").to_pylist(), dtype=np.float32)
    np.testing.assert_array_equal(imported.load(("action",))["action"], action)


def test_decoded_frames_match_the_generators_images(imported):
    """AV1 at crf 30 (the fixture's README: mean |error| 0.0066 of full scale); every frame in
    its place (a frame shifted by one would differ by far more at the moving disc)."""
    wrist_image = fixture_wrist_image()
    for episode, n in enumerate(LENGTHS):
        frames = imported.episode(episode)["image"].astype(np.float64) / 255
        truth = np.stack([wrist_image(episode, t, n) for t in range(n)]).transpose(0, 3, 1, 2) / 255
        error = np.abs(frames - truth).mean(axis=(1, 2, 3))
        assert error.max() < 0.012, error
        shifted = np.abs(frames[1:] - truth[:-1]).mean(axis=(1, 2, 3))
        assert (shifted > 2 * error[1:]).all()
        np.testing.assert_allclose(frames.mean(axis=(0, 2, 3)), truth.mean(axis=(0, 2, 3)), atol=0.01)


def test_state_layout_becomes_our_proprio(tmp_path):
    keymap = tmp_path / "map.yaml"
    keymap.write_text(
        yaml.safe_dump(
            {
                "tactile": [{"key": "observation.tactile", "pad": "right", "unit": "kPa", "meaning": "pressure"}],
                "state": {
                    "width": 8,
                    "layout": {
                        "position": [0, 1, 2],
                        "rotation": [3, 4, 5, 6],
                        "rotation_format": "quaternion_xyzw",
                        "gripper": 7,
                        "gripper_unit": "1 open, 0 closed",
                    },
                },
                "action": {"unit": "m, rad, 1"},
            }
        )
    )
    summary = import_dataset(LEROBOT, tmp_path / "out.zarr", read_keymap(keymap), task="peg")
    store = EpisodeStore.open(tmp_path / "out.zarr", mode="r")
    state = np.array(pq.read_table(LEROBOT / "data/chunk-000/file-000.parquet").column("observation.state").to_pylist())
    proprio = store.load(("proprio",))["proprio"]
    assert proprio.shape == (37, 10) and summary.plan.proprio_dim == 10
    yaw = 2 * np.arctan2(state[:, 5], state[:, 6])  # the fixture turns about z only
    six = np.stack([np.cos(yaw), np.sin(yaw), 0 * yaw, -np.sin(yaw), np.cos(yaw), 0 * yaw], axis=1)
    np.testing.assert_allclose(proprio[:, 3:9], six, atol=1e-3)  # the tiny x/y noise tilts it a little
    np.testing.assert_allclose(proprio[:, :3], state[:, :3], rtol=1e-6)
    np.testing.assert_allclose(proprio[:, 9], state[:, 7], rtol=1e-6)
    attrs = store.attrs
    assert attrs["task"] == "peg" and attrs["pads"] == ["tactile_right"]
    assert attrs["arrays"]["tactile_right"] == {"meaning": "pressure", "unit": "kPa"}
    assert attrs["arrays"]["proprio"]["unit"] == "m (position), 1 (rotation), 1 open, 0 closed (gripper)"
    assert attrs["arrays"]["action"]["unit"] == "m, rad, 1"
    assert attrs["source"]["key_map"]["file"] == str(keymap)
    assert attrs["source"]["key_map"]["state"]["layout"]["rotation"] == [3, 4, 5, 6]


def _add_copies(root, camera: str, tactile: str) -> None:
    """Declare a second camera (a copy of the wrist video) first and a second tactile feature
    (a copy of observation.tactile) last, in a copy of the fixture."""
    info = json.loads((root / "meta/info.json").read_text())
    features = info["features"]
    info["features"] = {
        camera: features["observation.images.wrist"],
        **features,
        tactile: features["observation.tactile"],
    }
    (root / "meta/info.json").write_text(json.dumps(info))
    shutil.copytree(root / "videos/observation.images.wrist", root / "videos" / camera)
    episodes_file = root / "meta/episodes/chunk-000/file-000.parquet"
    episodes = pq.read_table(episodes_file)
    for name in [n for n in episodes.column_names if n.startswith("videos/observation.images.wrist/")]:
        episodes = episodes.append_column(name.replace("observation.images.wrist", camera), episodes.column(name))
    pq.write_table(episodes, episodes_file)
    data_file = root / "data/chunk-000/file-000.parquet"
    data = pq.read_table(data_file)
    pq.write_table(data.append_column(tactile, data.column("observation.tactile")), data_file)


def test_camera_and_tactile_choices(lerobot_copy, tmp_path):
    """Two cameras: the first observation.images.* in info.json order unless --camera. Two
    tactile features: a name ending in left/right says its pad, the other takes the free one."""
    _add_copies(lerobot_copy, "observation.images.side", "observation.tactile.left")
    summary = import_dataset(lerobot_copy, tmp_path / "a.zarr", KeyMap())
    assert summary.plan.camera == "observation.images.side"
    assert [(p.store_key, p.key) for p in summary.plan.pads] == [
        ("tactile_left", "observation.tactile.left"),
        ("tactile_right", "observation.tactile"),
    ]
    chosen = KeyMap().with_flags(camera="observation.images.wrist", tactile=("observation.tactile",))
    summary = import_dataset(lerobot_copy, tmp_path / "b.zarr", chosen)
    assert summary.plan.camera == "observation.images.wrist"
    assert [(p.store_key, p.key) for p in summary.plan.pads] == [("tactile_left", "observation.tactile")]
    store = EpisodeStore.open(tmp_path / "a.zarr", mode="r")
    assert store.attrs["pads"] == ["tactile_left", "tactile_right"]
    np.testing.assert_array_equal(store.load(("tactile_left",))["tactile_left"], store.load()["tactile_right"])
    with pytest.raises(ValueError, match=r"no feature 'observation.images.top' \(the camera, as the command line"):
        import_dataset(lerobot_copy, tmp_path / "c.zarr", KeyMap().with_flags(camera="observation.images.top"))


def test_image_features_stored_as_png_bytes(lerobot_copy, tmp_path):
    """An "image" feature (PNG bytes in the data file, as LeRobot stores it) decodes losslessly."""
    frames = np.random.default_rng(3).integers(0, 256, (37, 24, 32, 3), dtype=np.uint8)
    cells = [{"bytes": iio.imwrite("<bytes>", f, extension=".png"), "path": None} for f in frames]
    data_file = lerobot_copy / "data/chunk-000/file-000.parquet"
    data = pq.read_table(data_file)
    pq.write_table(data.append_column("observation.images.png", pa.array(cells)), data_file)
    info = json.loads((lerobot_copy / "meta/info.json").read_text())
    info["features"]["observation.images.png"] = {
        "dtype": "image",
        "shape": [24, 32, 3],
        "names": ["height", "width", "channels"],
    }
    (lerobot_copy / "meta/info.json").write_text(json.dumps(info))
    import_dataset(lerobot_copy, tmp_path / "png.zarr", KeyMap().with_flags(camera="observation.images.png"))
    store = EpisodeStore.open(tmp_path / "png.zarr", mode="r")
    np.testing.assert_array_equal(store.load(("image",))["image"], frames.transpose(0, 3, 1, 2))
    assert (store.attrs["image_height"], store.attrs["image_width"]) == (24, 32)
