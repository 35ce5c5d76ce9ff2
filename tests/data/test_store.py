"""Episode store: round trip, interrupted appends, validation errors."""

from __future__ import annotations

import numpy as np
import pytest
import zarr

from wam.configure import load_config
from wam.data.store import EpisodeStore, StoreError, data_layout

ATTRS = {"task": "peg_insertion", "image_size": 8, "control_hz": 10.0, "proprio_dim": 10, "action_dim": 7}


def make_episode(length: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    out = {}
    for key, (shape, dtype) in data_layout(ATTRS).items():
        if dtype == np.uint8:
            out[key] = rng.integers(0, 256, size=(length, *shape), dtype=np.uint8)
        else:
            out[key] = rng.normal(size=(length, *shape)).astype(dtype)
    return out


@pytest.fixture
def config():
    return load_config(overrides=["obs.image_size=8"])


def test_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    episodes = [make_episode(n, rng) for n in (5, 3, 7)]
    store = EpisodeStore.create(tmp_path / "s.zarr", ATTRS)
    for seed, ep in enumerate(episodes):
        store.append_episode(ep, seed=10 + seed)
    reopened = EpisodeStore.open(tmp_path / "s.zarr", mode="r")
    assert reopened.n_episodes == 3 and reopened.n_steps == 15
    assert reopened.seeds.tolist() == [10, 11, 12]
    assert reopened.episode_ends.tolist() == [5, 8, 15]
    assert reopened.attrs["format"] == "wam-episodes/1" and reopened.attrs["task"] == "peg_insertion"
    for i, ep in enumerate(episodes):
        got = reopened.episode(i)
        for key in ep:
            np.testing.assert_array_equal(got[key], ep[key])
            assert got[key].dtype == ep[key].dtype
    np.testing.assert_array_equal(reopened.load(("action",))["action"][5:8], episodes[1]["action"])


def test_interrupted_append_leaves_readable_store(tmp_path):
    rng = np.random.default_rng(1)
    store = EpisodeStore.create(tmp_path / "s.zarr", ATTRS)
    store.append_episode(make_episode(4, rng), seed=1)
    # simulate a crash after the data arrays (and the seed) were written, before episode_ends
    group = store._group
    for key in data_layout(ATTRS):
        group[f"data/{key}"].resize((9, *group[f"data/{key}"].shape[1:]))
    group["meta/episode_seeds"].resize((2,))
    group["meta/episode_seeds"][1] = 2
    reopened = EpisodeStore.open(tmp_path / "s.zarr")
    assert reopened.n_episodes == 1 and reopened.n_steps == 4 and reopened.seeds.tolist() == [1]
    assert len(reopened.load()["image"]) == 4
    last = make_episode(3, rng)
    reopened.append_episode(last, seed=3)
    again = EpisodeStore.open(tmp_path / "s.zarr")
    assert again.episode_ends.tolist() == [4, 7] and again.seeds.tolist() == [1, 3]
    np.testing.assert_array_equal(again.episode(1)["proprio"], last["proprio"])
    assert group["data/image"].shape[0] == 7  # trailing rows were overwritten, not kept


def test_append_rejects_bad_episodes(tmp_path):
    store = EpisodeStore.create(tmp_path / "s.zarr", ATTRS)
    ep = make_episode(3, np.random.default_rng(0))
    with pytest.raises(StoreError, match="missing \\['action'\\]"):
        store.append_episode({k: v for k, v in ep.items() if k != "action"}, seed=0)
    with pytest.raises(StoreError, match="'proprio' steps have shape"):
        store.append_episode({**ep, "proprio": ep["proprio"][:, :4]}, seed=0)
    with pytest.raises(StoreError, match="one non-zero length"):
        store.append_episode({**ep, "action": ep["action"][:2]}, seed=0)
    assert EpisodeStore.open(tmp_path / "s.zarr").n_episodes == 0


def test_create_and_open_errors_name_the_path(tmp_path):
    with pytest.raises(StoreError, match="attrs lack"):
        EpisodeStore.create(tmp_path / "a.zarr", {"task": "x"})
    EpisodeStore.create(tmp_path / "b.zarr", ATTRS)
    with pytest.raises(StoreError, match="already exists"):
        EpisodeStore.create(tmp_path / "b.zarr", ATTRS)
    with pytest.raises(StoreError, match="no episode store"):
        EpisodeStore.open(tmp_path / "missing.zarr")


def test_validate_for_accepts_matching_config(tmp_path, config):
    store = EpisodeStore.create(tmp_path / "s.zarr", ATTRS)
    store.append_episode(make_episode(3, np.random.default_rng(0)), seed=0)
    store.validate_for(config)


@pytest.mark.parametrize(
    "override, message",
    [
        ("task.name=usb_insertion", "attrs.task is 'peg_insertion', config expects 'usb_insertion'"),
        ("obs.image_size=16", "attrs.image_size is 8, config expects 16"),
        ("obs.proprio_dim=9", "attrs.proprio_dim is 10, config expects 9"),
        ("action.dim=6", "attrs.action_dim is 7, config expects 6"),
    ],
)
def test_validate_for_names_path_and_mismatch(tmp_path, override, message):
    store = EpisodeStore.create(tmp_path / "s.zarr", ATTRS)
    store.append_episode(make_episode(3, np.random.default_rng(0)), seed=0)
    cfg = load_config(overrides=["obs.image_size=8", override])
    with pytest.raises(StoreError) as info:
        store.validate_for(cfg)
    assert str(tmp_path / "s.zarr") in str(info.value) and message in str(info.value)


def test_validate_for_missing_key_and_empty_store(tmp_path, config):
    store = EpisodeStore.create(tmp_path / "s.zarr", ATTRS)
    with pytest.raises(StoreError, match="holds no episodes"):
        store.validate_for(config)
    store.append_episode(make_episode(3, np.random.default_rng(0)), seed=0)
    del store._group["data/tactile_right"]
    with pytest.raises(StoreError, match="missing array 'data/tactile_right'"):
        EpisodeStore.open(tmp_path / "s.zarr").validate_for(config)


@pytest.mark.parametrize(
    "ends, entry",
    [([3, 3, 9], "entry 1 is 3 after 3"), ([0, 4], "entry 0 is 0 after 0"), ([1, 1], "entry 1 is 1 after 1")],
)
def test_episode_ends_that_do_not_increase_are_refused_naming_the_entry(tmp_path, ends, entry):
    store = EpisodeStore.create(tmp_path / "s.zarr", ATTRS)
    rng = np.random.default_rng(0)
    for seed in range(len(ends)):
        store.append_episode(make_episode(3, rng), seed=seed)
    store._group["meta/episode_ends"][:] = np.asarray(ends, dtype=np.int64)
    with pytest.raises(StoreError) as info:
        EpisodeStore.open(tmp_path / "s.zarr")
    assert str(tmp_path / "s.zarr") in str(info.value) and entry in str(info.value)


def test_episodes_out_of_range_are_refused(tmp_path):
    store = EpisodeStore.create(tmp_path / "s.zarr", ATTRS)
    store.append_episode(make_episode(3, np.random.default_rng(0)), seed=0)
    assert store.episode_bounds(0) == (0, 3)
    for i in (1, -1):
        with pytest.raises(IndexError, match=f"episode {i} out of range"):
            store.episode_bounds(i)


def test_a_one_step_episode_is_an_episode(tmp_path):
    store = EpisodeStore.create(tmp_path / "s.zarr", ATTRS)
    store.append_episode(make_episode(1, np.random.default_rng(0)), seed=4)
    assert EpisodeStore.open(tmp_path / "s.zarr").episode_ends.tolist() == [1]


def test_non_finite_values_are_refused_naming_array_step_and_episode(tmp_path):
    store = EpisodeStore.create(tmp_path / "s.zarr", ATTRS)
    rng = np.random.default_rng(0)
    for seed in range(3):
        store.append_episode(make_episode(3, rng), seed=seed)
    store.check_finite()
    action = store._group["data/action"]
    row = action[5]
    row[2] = np.inf
    action[5] = row
    with pytest.raises(StoreError) as info:
        EpisodeStore.open(tmp_path / "s.zarr").check_finite()
    assert str(tmp_path / "s.zarr") in str(info.value)
    assert "'data/action' holds NaN or inf at step 5 (episode 1, 1 bad steps in all)" in str(info.value)


def test_validate_for_names_arrays_that_do_not_fit_the_attrs(tmp_path, config):
    store = EpisodeStore.create(tmp_path / "s.zarr", ATTRS)
    store.append_episode(make_episode(3, np.random.default_rng(0)), seed=0)
    group = store._group
    del group["data/proprio"]
    group.create_array("data/proprio", shape=(3, 10), dtype=np.float64)
    del group["data/tactile_left"]
    group.create_array("data/tactile_left", shape=(3, 3, 10, 13), dtype=np.float32)
    group["data/action"].resize((2, 7))
    with pytest.raises(StoreError) as info:
        EpisodeStore.open(tmp_path / "s.zarr").validate_for(config)
    message = str(info.value)
    assert "'data/proprio' has dtype float64, expected float32" in message
    assert "'data/tactile_left' steps have shape (3, 10, 13), expected (3, 10, 14)" in message
    assert "'data/action' has 2 rows, episode_ends needs 3" in message


def test_a_store_of_full_size_images_round_trips(tmp_path):
    """Images large enough that a time chunk holds fewer than 1024 steps (the default 256 px
    holds 21): the store is created, appended to and read back."""
    attrs = {**ATTRS, "image_size": 64}
    rng = np.random.default_rng(0)
    episode = {
        key: rng.integers(0, 256, size=(3, *shape), dtype=np.uint8)
        if dtype == np.uint8
        else rng.normal(size=(3, *shape)).astype(dtype)
        for key, (shape, dtype) in data_layout(attrs).items()
    }
    EpisodeStore.create(tmp_path / "s.zarr", attrs).append_episode(episode, seed=0)
    got = EpisodeStore.open(tmp_path / "s.zarr", mode="r").episode(0)
    for key in episode:
        np.testing.assert_array_equal(got[key], episode[key])


@pytest.mark.parametrize("image_size", [96, 1200])
def test_time_chunks_hold_about_four_mib_capped_at_1024_steps_and_at_least_one(tmp_path, image_size):
    """A chunk is the unit zarr reads and writes: ~4 MiB per file, not one file per step."""
    attrs = {**ATTRS, "image_size": image_size}
    EpisodeStore.create(tmp_path / "s.zarr", attrs)
    group = zarr.open_group(str(tmp_path / "s.zarr"), mode="r")
    steps = {key: group[f"data/{key}"].chunks[0] for key in data_layout(attrs)}
    image_step = 3 * image_size * image_size  # bytes of one uint8 image
    assert steps["image"] == max(1, 4 * 2**20 // image_step)  # 151 steps at 96 px, 1 at 1200 px
    assert steps["tactile_left"] == steps["proprio"] == steps["action"] == 1024  # small steps: the cap
    assert group["data/image"].shape[0] == 0  # nothing committed, nothing allocated
