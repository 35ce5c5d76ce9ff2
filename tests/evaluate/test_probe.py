"""The touch/image probe: its labels, its samples from a store, and a classifier that can fail."""

from __future__ import annotations

import numpy as np
import pytest

from wam.evaluate.probe import (
    MIN_LATERAL,
    POOLED,
    chance,
    correction_steps,
    direction_class,
    pooled_image,
    probe_accuracy,
    samples_from_store,
)
from wam.sim.signals import CONTACT_N


def test_direction_classes_are_the_eight_45_degree_sectors_centred_on_the_axes():
    angles = np.radians([0, 22, 23, 45, 90, 180, -90, -23, 337])
    lateral = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    np.testing.assert_array_equal(direction_class(lateral), [0, 0, 1, 1, 2, 4, 6, 7, 7])


def test_a_pooled_image_is_the_mean_of_each_block_scaled_to_one():
    image = np.zeros((3, 2 * POOLED, 2 * POOLED), np.uint8)
    image[1, :2, :2] = [[255, 255], [0, 0]]
    pooled = pooled_image(image).reshape(3, POOLED, POOLED)
    assert pooled[1, 0, 0] == pytest.approx(0.5)
    assert pooled.sum() == pytest.approx(0.5)
    with pytest.raises(ValueError, match="multiple of 16"):
        pooled_image(np.zeros((3, 20, 20), np.uint8))


def _episode(steps: int = 6) -> dict[str, np.ndarray]:
    """A synthetic episode: touch changes by 5 N from step 2 on; the action moves sideways at steps 1, 3, 4."""
    episode = {
        "tactile_left": np.full((steps, 3, 10, 14), 0.2, np.float32),
        "tactile_right": np.zeros((steps, 3, 10, 14), np.float32),
        "image": np.zeros((steps, 3, POOLED, POOLED), np.uint8),
        "proprio": np.zeros((steps, 10), np.float32),
        "action": np.zeros((steps, 7), np.float32),
    }
    episode["tactile_left"][2:, 0, 0, 0] += 1.1 * CONTACT_N
    for step, direction in ((1, (1, 0)), (3, (0, -1)), (4, (-1, 1))):
        episode["action"][step, :2] = 2 * MIN_LATERAL * np.asarray(direction)
    return episode


def test_correction_steps_are_the_touching_steps_that_move_sideways():
    np.testing.assert_array_equal(correction_steps(_episode()), [3, 4])


class _Store:
    """The two members of EpisodeStore that samples_from_store reads."""

    def __init__(self, episodes):
        self.episodes = episodes
        self.n_episodes = len(episodes)

    def episode(self, i):
        return self.episodes[i]


def test_store_samples_are_one_per_correction_step_labelled_with_its_lateral_direction():
    touching, untouched = _episode(), _episode()
    untouched["tactile_left"][:] = 0.2
    samples = samples_from_store(_Store([touching, untouched]))
    assert (samples.episodes, samples.touching) == (2, 1)
    np.testing.assert_array_equal(samples.labels, [6, 3])
    assert samples.touch.shape == (2, 2 * 3 * 10 * 14 + 10)
    assert samples.image.shape == (2, 3 * POOLED**2 + 10)
    assert samples.touch[0, 0] == pytest.approx(1.1 * CONTACT_N)  # the change since the episode start


def test_the_probe_reads_a_feature_that_carries_the_label_and_not_one_that_does_not():
    rng = np.random.default_rng(0)
    labels = rng.integers(0, 8, 400)
    angle = labels * np.pi / 4
    informative = np.stack([np.cos(angle), np.sin(angle)], axis=1) + rng.normal(0, 0.05, (400, 2))
    noise = rng.normal(size=(400, 2))
    assert probe_accuracy(informative, labels) > 0.95
    assert probe_accuracy(noise, labels) < chance(labels) + 0.1


def test_the_probe_needs_a_sample_per_fold():
    with pytest.raises(ValueError, match="3 samples cannot be split into 5 folds"):
        probe_accuracy(np.zeros((3, 2)), np.zeros(3, int))
