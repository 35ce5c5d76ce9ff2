"""Where is the correction's information? A linear probe on demonstrations, from touch or from the image.

The samples are the contact-phase steps of a store's demonstrations: every step at which the
summed |change| of both pads' force fields since the episode start exceeds CONTACT_N (3 N,
the experts' own trigger) and the expert moves the part sideways (its lateral action is at
least MIN_LATERAL, 0.1 mm): the steps of a correction. The label is the 8-way direction
(`direction_class`) of that lateral action.

Two feature sets, each with proprioception (10 values) appended:
- touch: both pads' fields at that step minus at the episode start (2 x 3 x 10 x 14 N);
- image: the wrist image averaged to POOLED x POOLED (16 x 16) RGB, in [0, 1].

`probe_accuracy` is the held-out accuracy of a multinomial logistic regression (features
standardised on the training folds, L2 weight `l2`) under k-fold cross-validation over a
seeded shuffle; `chance` is the share of the most common label.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize
from scipy.special import log_softmax

from wam.data.store import EpisodeStore
from wam.sim.signals import CONTACT_N, PADS, contact_signal

MIN_LATERAL = 1e-4  # m: a lateral action at least this long is a correction step
POOLED = 16  # side of the averaged image
DIRECTIONS = 8


@dataclass
class ProbeSamples:
    """One sample per correction step: each pad's field change since the episode start
    fields (N, 2, 3 * 10 * 14) N, the pooled image (N, 3 * POOLED**2) in [0, 1], proprio (N, P)
    and labels (N,) in 0 .. DIRECTIONS - 1; episodes: how many were read, of which `touching`
    had at least one sample."""

    fields: np.ndarray
    pooled: np.ndarray
    proprio: np.ndarray
    labels: np.ndarray
    episodes: int
    touching: int

    @property
    def touch(self) -> np.ndarray:
        """(N, 2 * 3 * 10 * 14 + P): both force fields + proprioception."""
        return np.concatenate([self.fields.reshape(len(self.labels), -1), self.proprio], axis=1)

    @property
    def image(self) -> np.ndarray:
        """(N, 3 * POOLED**2 + P): the pooled image + proprioception."""
        return np.concatenate([self.pooled, self.proprio], axis=1)

    def pad(self, index: int) -> np.ndarray:
        """(N, 3 * 10 * 14 + P): the force field of PADS[index] + proprioception."""
        return np.concatenate([self.fields[:, index], self.proprio], axis=1)


def direction_class(lateral: np.ndarray) -> np.ndarray:
    """(N,) 8-way sector of lateral vectors (N, 2): k for angles within 22.5 deg of k * 45 deg."""
    angle = np.arctan2(lateral[:, 1], lateral[:, 0])
    return np.round(angle / (2 * np.pi / DIRECTIONS)).astype(int) % DIRECTIONS


def correction_steps(episode: Mapping[str, np.ndarray]) -> np.ndarray:
    """Indices of the steps whose fields have changed by more than CONTACT_N since step 0 and
    whose lateral action is at least MIN_LATERAL."""
    change = {pad: episode[pad] - episode[pad][:1] for pad in PADS}
    lateral = np.linalg.norm(episode["action"][:, :2], axis=1)
    return np.flatnonzero((contact_signal(change) > CONTACT_N) & (lateral >= MIN_LATERAL))


def pooled_image(image: np.ndarray) -> np.ndarray:
    """uint8 (3, S, S) -> float (3 * POOLED**2,) in [0, 1]: block means (S must be a multiple of POOLED)."""
    channels, side, _ = image.shape
    if side % POOLED:
        raise ValueError(f"image side {side} px is not a multiple of {POOLED}")
    block = side // POOLED
    return (image.reshape(channels, POOLED, block, POOLED, block).mean(axis=(2, 4)) / 255.0).ravel()


def samples_from_store(store: EpisodeStore) -> ProbeSamples:
    """The probe's samples of every episode of a demonstration store (see the module docstring)."""
    fields, pooled, proprio, labels, touching = [], [], [], [], 0
    for i in range(store.n_episodes):
        episode = store.episode(i)
        steps = correction_steps(episode)
        touching += len(steps) > 0
        for step in steps:
            fields.append([(episode[pad][step] - episode[pad][0]).ravel() for pad in PADS])
            pooled.append(pooled_image(episode["image"][step]))
            proprio.append(episode["proprio"][step])
            labels.append(episode["action"][step, :2])
    if not labels:
        empty = np.zeros((0, 0))
        return ProbeSamples(np.zeros((0, len(PADS), 0)), empty, empty, np.zeros(0, int), store.n_episodes, 0)
    lateral = direction_class(np.asarray(labels))
    fields_, pooled_, proprio_ = (np.asarray(a, dtype=np.float64) for a in (fields, pooled, proprio))
    return ProbeSamples(fields_, pooled_, proprio_, lateral, store.n_episodes, touching)


def chance(labels: np.ndarray) -> float:
    """Share of the most common label."""
    return float(np.bincount(labels, minlength=DIRECTIONS).max() / len(labels))


def probe_accuracy(features: np.ndarray, labels: np.ndarray, folds: int = 5, l2: float = 1.0, seed: int = 0) -> float:
    """Held-out accuracy of a logistic-regression probe under `folds`-fold cross-validation."""
    if len(labels) < folds:
        raise ValueError(f"probe: {len(labels)} samples cannot be split into {folds} folds")
    order = np.random.default_rng(seed).permutation(len(labels))
    correct = 0
    for held in np.array_split(order, folds):
        train = np.setdiff1d(order, held)
        mean, std = features[train].mean(axis=0), features[train].std(axis=0) + 1e-8
        weights = _fit((features[train] - mean) / std, labels[train], l2)
        correct += int((_logits((features[held] - mean) / std, weights).argmax(axis=1) == labels[held]).sum())
    return correct / len(labels)


def _logits(x: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """(N, DIRECTIONS) class scores of standardised features x (N, D); weights (D + 1, DIRECTIONS)."""
    return x @ weights[:-1] + weights[-1]


def _fit(x: np.ndarray, labels: np.ndarray, l2: float) -> np.ndarray:
    """Weights (D + 1, DIRECTIONS) minimising the mean cross-entropy + l2 / N * |W|^2 (no bias penalty)."""
    n, d = x.shape
    onehot = np.eye(DIRECTIONS)[labels]

    def loss(flat: np.ndarray) -> tuple[float, np.ndarray]:
        weights = flat.reshape(d + 1, DIRECTIONS)
        logp = log_softmax(_logits(x, weights), axis=1)
        residual = (np.exp(logp) - onehot) / n
        grad = np.vstack([x.T @ residual + 2 * l2 / n * weights[:-1], residual.sum(axis=0)])
        value = -(onehot * logp).sum() / n + l2 / n * (weights[:-1] ** 2).sum()
        return float(value), grad.ravel()

    result = minimize(loss, np.zeros((d + 1) * DIRECTIONS), jac=True, method="L-BFGS-B", options={"maxiter": 500})
    return result.x.reshape(d + 1, DIRECTIONS)
