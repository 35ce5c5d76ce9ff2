"""Expert demonstrations into an episode store: resumable, successes only, sampler-ready."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from wam.configure import load_config
from wam.data.sampler import EpisodeWindows
from wam.data.store import EpisodeStore, StoreError, data_layout
from wam.sim.demos import collect_demos, demo_cache_key, ensure_demos, store_attrs

from .conftest import tiny_config


def test_resumed_collection_equals_an_uninterrupted_one(tmp_path):
    config = tiny_config()
    first = collect_demos(config, tmp_path / "a.zarr", 2, workers=1, progress=False)
    assert first.new == 2 and first.attempts == first.new + first.discarded
    resumed = collect_demos(config, tmp_path / "a.zarr", 3, workers=1, progress=False)
    assert (resumed.new, resumed.episodes) == (1, 3)
    again = collect_demos(config, tmp_path / "a.zarr", 3, workers=1, progress=False)
    assert (again.new, again.attempts) == (0, 0)
    at_once = collect_demos(config, tmp_path / "b.zarr", 3, workers=2, progress=False)
    a, b = EpisodeStore.open(tmp_path / "a.zarr", "r"), EpisodeStore.open(tmp_path / "b.zarr", "r")
    assert a.seeds.tolist() == b.seeds.tolist() and len(set(a.seeds.tolist())) == 3
    assert at_once.discarded == first.discarded + resumed.discarded
    for key in ("image", "action", "tactile_left"):
        np.testing.assert_array_equal(a.episode(2)[key], b.episode(2)[key])


def test_collection_shows_its_progress_unless_asked_not_to_and_numbers_seeds_from_zero(tmp_path, capsys):
    config = tiny_config()
    result = collect_demos(config, tmp_path / "a.zarr", 2)  # by default: in this process, with a bar
    err = capsys.readouterr().err
    final = err.strip().split("\r")[-1]  # the bar as last drawn: stored episodes of those asked for
    assert final.startswith("demos peg_insertion: 100%") and "| 2/2 [" in final, err
    seeds = EpisodeStore.open(tmp_path / "a.zarr", "r").seeds.tolist()
    assert seeds == sorted(seeds) and seeds[-1] == result.attempts - 1  # attempts 0, 1, ...; the last stored
    collect_demos(config, tmp_path / "b.zarr", 1, workers=1, progress=False)
    assert "demos" not in capsys.readouterr().err


def test_by_default_demos_are_collected_in_this_process(tmp_path, monkeypatch):
    """One worker unless asked: the episodes run here, on one env, with no worker processes."""
    import wam.sim.demos as demos

    asked = []

    class Runner(demos.EpisodeRunner):
        def __init__(self, job, workers=1, preload=()):
            asked.append(workers)
            super().__init__(job, workers, preload)

    monkeypatch.setattr(demos, "EpisodeRunner", Runner)
    collect_demos(tiny_config(), tmp_path / "a.zarr", 1, progress=False)
    assert asked == [1]


def test_a_collection_whose_expert_keeps_failing_stops_after_its_attempt_budget(tmp_path):
    """One control step is too short for any insertion: every attempt fails. The budget is
    max_attempts, by default 3 attempts per missing episode + 10; the store keeps nothing."""
    config = tiny_config("task.max_steps=1")
    with pytest.raises(RuntimeError, match=r"succeeded in only 0 of 16 attempts, 2 were needed"):
        collect_demos(config, tmp_path / "f.zarr", 2, progress=False)
    with pytest.raises(RuntimeError, match=r"succeeded in only 0 of 3 attempts, 2 were needed"):
        collect_demos(config, tmp_path / "f.zarr", 2, progress=False, max_attempts=3)
    with pytest.raises(RuntimeError, match=r"succeeded in only 0 of 3 attempts, 2 were needed"):
        collect_demos(config, tmp_path / "f.zarr", 2, workers=2, progress=False, max_attempts=3)  # 4 in flight
    assert EpisodeStore.open(tmp_path / "f.zarr", "r").n_episodes == 0


def test_a_collection_counts_and_shows_the_failed_attempts_it_discarded(tmp_path, capsys):
    """With a 25-step limit the insertion expert (24-27 steps on seeds 0-11) fails seeds 4 and
    5: five demonstrations take seven attempts, two discarded (on the bar and in the result),
    and the store holds seeds 0-3 and 6."""
    result = collect_demos(tiny_config("task.max_steps=25"), tmp_path / "d.zarr", 5)
    assert (result.new, result.attempts, result.discarded) == (5, 7, 2)
    assert "discarded=2" in capsys.readouterr().err
    assert EpisodeStore.open(tmp_path / "d.zarr", "r").seeds.tolist() == [0, 1, 2, 3, 6]
    assert "5 episodes (5 new); this run made 7 attempts and discarded 2 failed ones" in result.summary()


def test_store_windows_have_the_training_layout(tmp_path):
    config = tiny_config("policy.name=dp", "horizon.obs=2")
    collect_demos(config, tmp_path / "d.zarr", 1, progress=False)
    store = EpisodeStore.open(tmp_path / "d.zarr", "r")
    store.validate_for(config)
    episode = store.episode(0)
    assert episode["image"].dtype == np.uint8 and episode["image"].shape[1:] == (3, 32, 32)
    assert np.abs(episode["action"][:, :3]).max() <= config.task.max_delta_m + 1e-7
    windows = EpisodeWindows(store, config)
    assert len(windows) == store.n_steps
    item = windows[len(windows) // 2]
    H, S = config.horizon.action, config.obs.image_size
    assert item["image"].shape == (2, 3, S, S) and item["tactile"].shape == (2, 3, 10, 14)
    assert item["proprio"].shape == (2, 10) and item["action"].shape == (H, 7)
    assert item["future_image"].shape == (3, S, S) and item["future_tactile"].shape == (3, 10, 14)


def _one_episode_store(path, attrs):
    store = EpisodeStore.create(path, attrs)
    store.append_episode({k: np.zeros((3, *shape), dtype) for k, (shape, dtype) in data_layout(attrs).items()}, seed=0)
    return path


def test_a_foreign_or_broken_store_is_refused(tmp_path):
    config = tiny_config()
    other = _one_episode_store(tmp_path / "other.zarr", {**store_attrs(config, 0.0), "task": "usb"})
    with pytest.raises(StoreError, match=r"other\.zarr.*attrs\.task is 'usb'.*'peg_insertion'"):
        collect_demos(config, other, 2, progress=False)
    broken = _one_episode_store(tmp_path / "broken.zarr", store_attrs(config, 0.0))
    shutil.rmtree(broken / "data" / "tactile_right")
    with pytest.raises(StoreError, match=r"broken\.zarr.*data/tactile_right"):
        collect_demos(config, broken, 2, progress=False)
    noisy = _one_episode_store(tmp_path / "noisy.zarr", store_attrs(config, 0.5))
    with pytest.raises(StoreError, match=r"noisy\.zarr.*expert_noise"):
        collect_demos(config, noisy, 2, progress=False)


def test_demo_cache_key_and_reuse(tmp_path):
    config = tiny_config("data.demos=1")
    key = demo_cache_key(config)
    assert key.startswith("peg_insertion_32px_1demos_10hz_v")
    for change in ("obs.image_size=48", "data.demos=2", "task.control_hz=20", "task.max_steps=99"):
        assert demo_cache_key(tiny_config("data.demos=1", change)) != key, change
    assert demo_cache_key(tiny_config("data.demos=1", "loss.vis=0")) == key
    path = ensure_demos(config, tmp_path)
    assert path == tmp_path / f"{key}.zarr"
    store = EpisodeStore.open(path, "r")
    assert store.n_episodes == 1
    ends_before = store.episode_ends.tolist()
    assert ensure_demos(config, tmp_path) == path  # cached: nothing is collected again
    assert EpisodeStore.open(path, "r").episode_ends.tolist() == ends_before


def test_cached_demos_are_collected_with_the_configured_expert_noise(tmp_path):
    """data.expert_noise_mm is in millimetres; the store records the noise in metres. The actions
    are stored clean (DART), so both start alike; the executed noise moves the noisy episode off
    the noiseless one's path by a fraction of a millimetre per step."""
    configs = [tiny_config("data.demos=1", f"data.expert_noise_mm={mm}") for mm in (0, 0.5)]
    clean, noisy = (ensure_demos(config, tmp_path) for config in configs)
    assert clean != noisy
    stores = [EpisodeStore.open(path, "r") for path in (clean, noisy)]
    assert [s.attrs["expert_noise"] for s in stores] == [0.0, 0.0005]
    actions = [s.episode(0)["action"] for s in stores]
    np.testing.assert_array_equal(actions[0][0], actions[1][0])
    paths = [s.episode(0)["proprio"][:4, :3] for s in stores]
    assert 0.0001 < np.abs(paths[1] - paths[0]).max() < 0.003, np.abs(paths[1] - paths[0]).max()


def test_stored_actions_replayed_from_the_stored_seed_reproduce_the_episode(tmp_path):
    """Action/observation alignment: observation t is the one the expert acted on with
    action t, so stepping a stored episode's actions from its stored seed gives the stored
    observations again, step by step, and the episode's success."""
    from wam.sim import make_env

    config = tiny_config("task.setting=laptop")
    collect_demos(config, tmp_path / "d.zarr", 2, progress=False)
    store = EpisodeStore.open(tmp_path / "d.zarr", "r")
    env = make_env(config.task, config.obs.image_size)
    try:
        for i, seed in enumerate(store.seeds.tolist()):
            episode = store.episode(i)
            obs = env.reset(seed)
            for t, action in enumerate(episode["action"]):
                np.testing.assert_array_equal(obs["proprio"], episode["proprio"][t])
                np.testing.assert_array_equal(obs["image"], episode["image"][t])
                obs, info = env.step(action)
            assert info["success"] and info["step"] == len(episode["action"])
    finally:
        env.close()


def test_stored_actions_served_as_receding_chunks_reproduce_the_episode(tmp_path):
    """Chunk execution: an act_fn that answers each call with the stored actions from the
    current step on (H of them, the first `execute` applied) is asked exactly at steps 0, h,
    2h, ..., sees the stored observation of that step, and the rollout ends in the episode's
    success at its stored length."""
    from wam.sim import make_env
    from wam.sim.rollout import rollout

    config = tiny_config("task.setting=laptop")
    collect_demos(config, tmp_path / "d.zarr", 1, progress=False)
    store = EpisodeStore.open(tmp_path / "d.zarr", "r")
    episode, seed = store.episode(0), int(store.seeds[0])
    actions, horizon, execute = episode["action"], config.horizon.action, config.horizon.execute
    asked_at = []

    def replay(obs):
        t = execute * len(asked_at)
        asked_at.append(t)
        np.testing.assert_array_equal(obs["proprio"], episode["proprio"][t])
        rows = np.minimum(np.arange(t, t + horizon), len(actions) - 1)
        return actions[rows]

    env = make_env(config.task, config.obs.image_size)
    try:
        result = rollout(env, replay, seed, execute)
    finally:
        env.close()
    assert result.success and result.failure is None and result.length == len(actions)
    assert asked_at == list(range(0, len(actions), execute))


def test_the_cache_name_of_a_config_does_not_change_between_versions():
    """A new name for the same demonstrations re-collects every user's cache (minutes per
    task): the name changes only with what the demonstrations depend on, or with DEMO_FORMAT
    on purpose (then update these)."""
    assert demo_cache_key(load_config("cpu_small")) == "peg_insertion_64px_20demos_10hz_v5_1227cdbcd6"
    assert demo_cache_key(load_config("cpu_small", ["task.setting=laptop"])) == (
        "peg_insertion_64px_20demos_10hz_v5_1357c73fed"
    )
