"""Deterministic batches as a function of the training step, so a resumed run sees the
same batches as an uninterrupted one; held-out batches are a fixed, seed-free spread of
the held-out windows, so every trial on a store is scored on the same ones.

The sample stream is the concatenation of per-epoch permutations of the dataset
(epoch k shuffled by a generator seeded from (seed, k)); the batch of step s is stream
positions s * B .. s * B + B - 1. Nothing here touches the global torch RNG.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, Sampler


class StepBatchSampler(Sampler[list[int]]):
    """Index batches for steps start_step .. total_steps - 1."""

    def __init__(self, n_samples: int, batch_size: int, seed: int, start_step: int, total_steps: int):
        if n_samples < 1:
            raise ValueError("the training set holds no windows (no episodes selected)")
        self.n, self.batch_size, self.seed = n_samples, batch_size, seed
        self.start_step, self.total_steps = start_step, total_steps
        self._epoch, self._perm = -1, torch.empty(0, dtype=torch.long)

    def __len__(self) -> int:
        return max(0, self.total_steps - self.start_step)

    def _permutation(self, epoch: int) -> torch.Tensor:
        if epoch != self._epoch:
            generator = torch.Generator().manual_seed(self.seed * 1_000_003 + epoch)
            self._epoch, self._perm = epoch, torch.randperm(self.n, generator=generator)
        return self._perm

    def batch(self, step: int) -> list[int]:
        """The dataset indices of the batch of training step `step`."""
        positions = range(step * self.batch_size, (step + 1) * self.batch_size)
        return [int(self._permutation(p // self.n)[p % self.n]) for p in positions]

    def __iter__(self) -> Iterator[list[int]]:
        for step in range(self.start_step, self.total_steps):
            yield self.batch(step)


def make_loader(
    dataset: Dataset,
    batch_size: int,
    seed: int,
    start_step: int,
    total_steps: int,
    num_workers: int = 0,
    pin_memory: bool = False,
) -> DataLoader:
    """A DataLoader yielding one batch per step from start_step; workers seeded from `seed`."""
    sampler = StepBatchSampler(len(dataset), batch_size, seed, start_step, total_steps)
    return DataLoader(
        dataset,
        batch_sampler=sampler,
        num_workers=num_workers,
        pin_memory=pin_memory,
        generator=torch.Generator().manual_seed(seed),
        persistent_workers=False,
    )


def spaced(n_total: int, n_max: int) -> np.ndarray:
    """min(n_total, n_max) indices evenly spaced over range(n_total), first and last included."""
    if n_total <= n_max:
        return np.arange(n_total)
    return np.unique(np.linspace(0, n_total - 1, n_max).round().astype(np.int64))


def held_out_loader(dataset: Dataset, batch_size: int, n_batches: int) -> DataLoader:
    """At most `n_batches` batches of `batch_size` windows of `dataset`, evenly spaced over it
    (`spaced`): the same batches for every trial on a store, whatever its seed."""
    picks = spaced(len(dataset), batch_size * n_batches).tolist()
    batches = [picks[i : i + batch_size] for i in range(0, len(picks), batch_size)]
    # a generator of its own: without one, each iteration draws its base seed from torch's global RNG
    return DataLoader(dataset, batch_sampler=batches, generator=torch.Generator())
