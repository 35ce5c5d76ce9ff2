"""`wam data export`: LeRobot v3.0 as lerobot 0.7.1 lays it out, and the round trip back."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from tests.datasets.conftest import LEROBOT, nothing_left
from wam.cli import main
from wam.data.store import EpisodeStore
from wam.data.synthetic import synthetic_episode
from wam.datasets.importer import import_dataset
from wam.datasets.keymap import KeyMap

EPISODES = [14, 9, 11]


@pytest.fixture(scope="module")
def sim_store(tmp_path_factory) -> EpisodeStore:
    """A simulator-style store: square 64 px images, both pads, our proprio and action."""
    path = tmp_path_factory.mktemp("sim") / "synthetic.zarr"
    attrs = {"task": "synthetic", "image_size": 64, "control_hz": 10.0, "proprio_dim": 10, "action_dim": 7}
    store = EpisodeStore.create(path, attrs)
    for seed, steps in enumerate(EPISODES):
        store.append_episode(synthetic_episode(np.random.default_rng(seed), steps, 64), seed=100 + seed)
    return EpisodeStore.open(path, mode="r")


@pytest.fixture(scope="module")
def exported(sim_store, tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "lerobot_synthetic"
    result = CliRunner().invoke(main, ["data", "export", str(sim_store.path), str(out)])
    assert result.exit_code == 0, result.output
    return out


def test_round_trip_is_exact_for_numbers_and_close_for_video(sim_store, exported, tmp_path):
    back = import_dataset(exported, tmp_path / "back.zarr", KeyMap())
    store = EpisodeStore.open(back.out, mode="r")
    assert store.episode_ends.tolist() == sim_store.episode_ends.tolist()
    assert store.seeds.tolist() == [0, 1, 2]  # the export's episode indices (LeRobot keeps no seeds)
    before, after = sim_store.load(), store.load()
    for key in ("tactile_left", "tactile_right", "proprio", "action"):
        np.testing.assert_array_equal(after[key], before[key], err_msg=key)
    error = np.abs(after["image"].astype(np.float64) - before["image"]) / 255
    assert error.mean() < 0.02 and error.mean(axis=(1, 2, 3)).max() < 0.04, error.mean()
    attrs = store.attrs
    assert attrs["control_hz"] == 10.0 and (attrs["image_height"], attrs["image_width"]) == (64, 64)
    assert attrs["pads"] == ["tactile_left", "tactile_right"] and attrs["tactile_shape"] == [3, 10, 14]
    assert attrs["arrays"]["proprio"]["names"][3:9] == ["r11", "r21", "r31", "r12", "r22", "r32"]
    assert attrs["arrays"]["action"]["names"] == ["dx", "dy", "dz", "drx", "dry", "drz", "gripper"]


def test_layout_follows_lerobots(exported):
    """info.json keys, the episodes table's columns, the data file's schema and row groups, and
    stats.json: as in the fixture lerobot 0.7.1 wrote (tactile feature names aside)."""
    ours, theirs = (
        json.loads((exported / "meta/info.json").read_text()),
        json.loads((LEROBOT / "meta/info.json").read_text()),
    )
    assert list(ours) == list(theirs) and ours["codebase_version"] == "v3.0" and ours["fps"] == 10
    assert ours["total_episodes"] == 3 and ours["total_frames"] == sum(EPISODES) and ours["splits"] == {"train": "0:3"}
    camera = ours["features"]["observation.images.wrist"]
    assert camera["shape"] == [64, 64, 3] and camera["info"]["video.codec"] in ("av1", "h264")
    assert set(camera["info"]) <= set(theirs["features"]["observation.images.wrist"]["info"])
    assert list(ours["features"])[-5:] == list(theirs["features"])[-5:]

    def renamed(names):  # our two pads vs the fixture's one tactile feature
        return [n for n in names if "tactile" not in n]

    path = "meta/episodes/chunk-000/file-000.parquet"
    assert renamed(pq.read_schema(exported / path).names) == renamed(pq.read_schema(LEROBOT / path).names)
    episodes = pq.read_table(exported / path).to_pylist()
    assert [(e["dataset_from_index"], e["dataset_to_index"]) for e in episodes] == [(0, 14), (14, 23), (23, 34)]
    assert [e["videos/observation.images.wrist/from_timestamp"] for e in episodes] == [0.0, 1.4, 2.3]
    ours_schema, theirs_schema = (
        pq.read_schema(root / "data/chunk-000/file-000.parquet") for root in (exported, LEROBOT)
    )
    for name in renamed(theirs_schema.names):
        ours_type, theirs_type = ours_schema.field(name).type, theirs_schema.field(name).type
        if isinstance(theirs_type, pa.FixedSizeListType):  # the widths differ: compare the kind
            ours_type, theirs_type = (
                (type(ours_type), ours_type.value_type),
                (type(theirs_type), theirs_type.value_type),
            )
        assert ours_type == theirs_type, name
    pad = ours_schema.field("observation.tactile.left")
    assert pad.type == theirs_schema.field("observation.tactile").type
    assert (
        pad.metadata[b"ARROW:extension:name"]
        == theirs_schema.field("observation.tactile").metadata[b"ARROW:extension:name"]
    )
    assert pq.ParquetFile(exported / "data/chunk-000/file-000.parquet").metadata.num_row_groups == 3
    tasks = pd.read_parquet(exported / "meta/tasks.parquet")
    assert tasks.index.name == "task" and tasks.loc["synthetic", "task_index"] == 0
    stats, fixture_stats = (json.loads((root / "meta/stats.json").read_text()) for root in (exported, LEROBOT))
    for feature in ("observation.images.wrist", "observation.state", "action", "timestamp", "index"):
        assert list(stats[feature]) == list(fixture_stats[feature]), feature
    assert np.shape(stats["observation.images.wrist"]["mean"]) == (3, 1, 1)
    assert stats["index"]["max"] == [sum(EPISODES) - 1] and stats["observation.state"]["count"] == [sum(EPISODES)]


def test_stats_match_the_data(sim_store, exported):
    stats = json.loads((exported / "meta/stats.json").read_text())
    proprio = sim_store.load(("proprio",))["proprio"].astype(np.float64)
    np.testing.assert_allclose(stats["observation.state"]["mean"], proprio.mean(axis=0), rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(stats["observation.state"]["q50"], np.median(proprio, axis=0), rtol=1e-6, atol=1e-9)
    images = sim_store.load(("image",))["image"] / 255.0
    np.testing.assert_allclose(np.ravel(stats["observation.images.wrist"]["mean"]), images.mean(axis=(0, 2, 3)))
    np.testing.assert_allclose(np.ravel(stats["observation.images.wrist"]["max"]), images.max(axis=(0, 2, 3)))


def test_lerobot_fixture_through_our_store_and_back(tmp_path):
    """LeRobot -> store -> LeRobot -> store: the numbers survive both trips unchanged."""
    first = import_dataset(LEROBOT, tmp_path / "a.zarr", KeyMap())
    result = CliRunner().invoke(main, ["data", "export", str(first.out), str(tmp_path / "lerobot")])
    assert result.exit_code == 0, result.output
    second = import_dataset(tmp_path / "lerobot", tmp_path / "b.zarr", KeyMap())
    a, b = (EpisodeStore.open(s.out, mode="r").load() for s in (first, second))
    for key in ("tactile_left", "proprio", "action"):
        np.testing.assert_array_equal(a[key], b[key])
    assert np.abs(a["image"].astype(float) - b["image"]).mean() / 255 < 0.02


def test_existing_output_needs_force(sim_store, exported, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    result = CliRunner().invoke(main, ["data", "export", str(sim_store.path), str(out)])
    assert result.exit_code == 2 and "already exists; give --force" in result.output
    assert (out / "keep.txt").read_text() == "mine"
    result = CliRunner().invoke(main, ["data", "export", str(sim_store.path), str(out), "--force"])
    assert result.exit_code == 0, result.output
    assert not (out / "keep.txt").exists() and (out / "meta/info.json").is_file()
    assert not list(tmp_path.glob(".out.*"))


def test_odd_image_sizes_are_refused(tmp_path):
    store = EpisodeStore.create(
        tmp_path / "odd.zarr",
        {
            "task": "t",
            "image_height": 7,
            "image_width": 8,
            "control_hz": 10,
            "proprio_dim": 2,
            "action_dim": 1,
            "pads": ["tactile_left"],
        },
    )
    rng = np.random.default_rng(0)
    store.append_episode(
        {
            "image": rng.integers(0, 255, (3, 3, 7, 8), dtype=np.uint8),
            "tactile_left": np.zeros((3, 3, 10, 14), np.float32),
            "proprio": np.zeros((3, 2), np.float32),
            "action": np.zeros((3, 1), np.float32),
        },
        seed=0,
    )
    result = CliRunner().invoke(main, ["data", "export", str(store.path), str(tmp_path / "out")])
    assert result.exit_code == 2 and "even height and width" in result.output
    assert nothing_left(tmp_path / "out")
