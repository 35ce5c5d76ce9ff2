"""Held-out metrics (wam.evaluate.offline): the demonstrations' own actions score 0, the zero
predictor scores the mean absolute action, each window's contact flag is the force at its own
step over 3 N and the phase split partitions the windows, and a briefly trained policy beats the
constant reference only when there is something to learn."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from wam import schema
from wam.configure import load_config
from wam.data.loader import spaced
from wam.data.store import EpisodeStore
from wam.data.synthetic import ensure_synthetic_store, synthetic_attrs, synthetic_episode
from wam.evaluate.offline import chunk_errors, contact_fraction, held_out_windows, reference_metrics
from wam.sim.signals import CONTACT_N
from wam.train import run_trial

TINY = [
    "task.name=synthetic",
    "meta.preset=tiny",
    "obs.image_size=16",
    "data.synthetic_episodes=10",
    "data.synthetic_steps=30",
    "data.val_fraction=0.3",
    "train.batch_size=16",
    "train.lr=1e-3",
    "train.warmup_steps=5",
    "train.log_every=50",
    "train.checkpoint_every=1000",
    "train.threads=1",
    "train.device=cpu",
    "train.ema_decay=0.9",
]


@pytest.fixture(scope="module")
def held(tmp_path_factory):
    config = load_config("cpu_small", TINY)
    store = ensure_synthetic_store(config, tmp_path_factory.mktemp("data"))
    return config, store, held_out_windows(store, config, [7, 8, 9])


def _summed_field(store: EpisodeStore) -> np.ndarray:
    """(n_steps,) both pads' |field| summed at every stored step, in newtons."""
    pads = store.load(("tactile_left", "tactile_right"))
    return np.abs(pads["tactile_left"]).sum((1, 2, 3)) + np.abs(pads["tactile_right"]).sum((1, 2, 3))


def test_the_demonstrations_own_actions_score_zero(held):
    config, _, windows = held
    errors = chunk_errors(windows.batch["action"], windows, config.horizon.execute)
    assert set(errors) == set(schema.OFFLINE_METRICS) and all(v == 0.0 for v in errors.values())


def test_the_zero_predictor_scores_the_mean_absolute_action(held):
    config, _, windows = held
    h = config.horizon.execute
    errors = chunk_errors(torch.zeros_like(windows.batch["action"]), windows, h)
    action, valid = windows.batch["action"][:, :h].numpy(), ~windows.batch["action_is_pad"][:, :h].numpy()
    assert errors["pos_mm_h"] == pytest.approx(1000 * np.abs(action[..., :3])[valid].mean(), rel=1e-5)
    assert errors["rot_deg_h"] == pytest.approx(np.degrees(np.abs(action[..., 3:6])[valid].mean()), rel=1e-5)


def test_the_phase_split_partitions_the_windows(held):
    config, store, windows = held
    h = config.horizon.execute
    total = _summed_field(store)
    assert 0 < windows.contact.sum() < len(windows) and (total > CONTACT_N).any()  # both phases occur
    errors = chunk_errors(torch.zeros_like(windows.batch["action"]), windows, h)
    steps = (~windows.batch["action_is_pad"][:, :h]).sum(1).numpy()
    free, touch = steps[~windows.contact].sum(), steps[windows.contact].sum()
    blended = (errors["pos_mm_h_free"] * free + errors["pos_mm_h_contact"] * touch) / (free + touch)
    assert blended == pytest.approx(errors["pos_mm_h"], rel=1e-5)


def test_each_held_out_windows_contact_flag_is_the_force_over_the_threshold_at_its_step(held):
    """contact[i] == (summed field > 3 N) at the current step of window i, for 25 windows spread
    over the held-out episodes (row i is the window of that step: its first action is that step's)."""
    _, store, _ = held
    config = load_config("cpu_small", [*TINY, "eval.offline_windows=25"])
    windows = held_out_windows(store, config, [7, 8, 9])
    episode_steps = np.concatenate([np.arange(*store.episode_bounds(i)) for i in (7, 8, 9)])
    steps = episode_steps[spaced(len(episode_steps), 25)]
    actions = store.load(("action",))["action"]
    np.testing.assert_array_equal(windows.batch["action"][:, 0].numpy(), actions[steps])
    expected = _summed_field(store)[steps] > 3.0  # 3 N, as documented
    assert 0 < expected.sum() < len(steps)  # both phases among the windows
    np.testing.assert_array_equal(windows.contact, expected)


def test_the_contact_share_counts_the_steps_over_the_threshold(held):
    _, store, _ = held
    total = _summed_field(store)
    share = contact_fraction(store)
    assert 0 < share < 1 and share == pytest.approx(np.mean(total > 3.0))  # 3 N, as documented


def test_a_step_is_in_contact_from_3_n_of_summed_field_on(tmp_path):
    """The documented threshold (signals: above 3 N of both pads' |field| summed), on four steps
    whose fields sum to 0, 2.9, 3.1 and 10 N, split over the two pads and both signs."""
    config = load_config("cpu_small", TINY)
    store = EpisodeStore.create(tmp_path / "s.zarr", synthetic_attrs(config))
    episode = synthetic_episode(np.random.default_rng(0), 4, config.obs.image_size)
    for pad in ("tactile_left", "tactile_right"):
        episode[pad] = np.zeros_like(episode[pad])
    for step, total in enumerate((0.0, 2.9, 3.1, 10.0)):
        episode["tactile_left"][step, 0, 0, 0] = total / 2
        episode["tactile_right"][step, 1, 2, 3] = -total / 2
    store.append_episode(episode, seed=0)
    assert contact_fraction(store) == 0.5


def test_references_bracket_a_perfect_and_a_blind_predictor(held):
    config, store, windows = held
    refs = reference_metrics(store, config, list(range(7)), windows)
    assert set(refs) == set(schema.REFERENCE_PREDICTORS)
    assert 0 < refs["nn"]["pos_mm_h"] < refs["const"]["pos_mm_h"]  # neighbours know something


def _store_with(tmp_path, shuffle: bool) -> str:
    config = load_config("cpu_small", TINY)
    path = tmp_path / "store.zarr"
    store = EpisodeStore.create(path, synthetic_attrs(config))
    rng = np.random.default_rng(0)
    for seed in range(config.data.synthetic_episodes):
        episode = synthetic_episode(np.random.default_rng(seed), config.data.synthetic_steps, config.obs.image_size)
        if shuffle:  # actions no longer follow from the observations
            episode["action"] = episode["action"][rng.permutation(len(episode["action"]))]
        store.append_episode(episode, seed=seed)
    return str(path)


@pytest.mark.parametrize("shuffle", [False, True], ids=["demonstrations", "shuffled_actions"])
def test_a_briefly_trained_policy_beats_the_constant_predictor_only_when_it_can(tmp_path, shuffle):
    torch.manual_seed(0)
    config = load_config(
        "cpu_small", [*TINY, f"data.path={_store_with(tmp_path, shuffle)}", "train.steps=300", "eval.every=300"]
    )
    result = run_trial(config, tmp_path / "run")
    policy = result.metrics[schema.val_metric("pos_mm_h")]
    constant = result.metrics[schema.ref_metric("const", "pos_mm_h")]
    assert (policy < 0.8 * constant) == (not shuffle), (policy, constant)
