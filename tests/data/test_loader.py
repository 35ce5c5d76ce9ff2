"""Batches are a function of the training step (resume-safe) and cover every window."""

from __future__ import annotations

import torch

from wam.data.loader import StepBatchSampler


def test_batches_depend_only_on_the_step():
    full = list(StepBatchSampler(10, 4, seed=1, start_step=0, total_steps=9))
    tail = list(StepBatchSampler(10, 4, seed=1, start_step=5, total_steps=9))
    assert len(full) == 9 and tail == full[5:]
    assert list(StepBatchSampler(10, 4, seed=2, start_step=0, total_steps=9)) != full


def test_each_epoch_is_a_permutation():
    batches = list(StepBatchSampler(6, 4, seed=0, start_step=0, total_steps=3))  # 12 samples = 2 epochs
    stream = [i for b in batches for i in b]
    assert sorted(stream[:6]) == list(range(6)) and sorted(stream[6:]) == list(range(6))


def test_global_rng_is_untouched():
    torch.manual_seed(0)
    expected = torch.rand(1)
    torch.manual_seed(0)
    list(StepBatchSampler(10, 4, seed=0, start_step=0, total_steps=5))
    assert torch.equal(torch.rand(1), expected)
