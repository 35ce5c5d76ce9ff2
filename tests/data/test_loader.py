"""Batches are a function of the training step (resume-safe) and cover every window; held-out
batches are one fixed, seed-free spread of the held-out windows."""

from __future__ import annotations

import os

import pytest
import torch

from wam.data.loader import StepBatchSampler, held_out_loader, make_loader, spaced


def test_batches_depend_only_on_the_step():
    full = list(StepBatchSampler(10, 4, seed=1, start_step=0, total_steps=9))
    tail = list(StepBatchSampler(10, 4, seed=1, start_step=5, total_steps=9))
    assert len(full) == 9 and tail == full[5:]
    assert len(StepBatchSampler(10, 4, seed=1, start_step=5, total_steps=9)) == 4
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
    list(make_loader(torch.arange(10), batch_size=4, seed=0, start_step=0, total_steps=2))
    list(held_out_loader(torch.arange(10), batch_size=2, n_batches=2))
    assert torch.equal(torch.rand(1), expected)


def test_a_resume_inside_the_second_epoch_sees_the_same_batches():
    # step 3 starts at stream position 12: the first batch of the resumed sampler is in epoch 1
    full = list(StepBatchSampler(10, 4, seed=1, start_step=0, total_steps=6))
    assert list(StepBatchSampler(10, 4, seed=1, start_step=3, total_steps=6)) == full[3:]


def test_a_finished_run_has_no_batches_left_and_one_window_is_enough():
    assert len(StepBatchSampler(10, 4, seed=0, start_step=9, total_steps=5)) == 0
    assert list(StepBatchSampler(1, 2, seed=0, start_step=0, total_steps=2)) == [[0, 0], [0, 0]]
    with pytest.raises(ValueError, match="no windows"):
        StepBatchSampler(0, 2, seed=0, start_step=0, total_steps=2)


def test_the_loader_yields_the_samplers_batches_in_this_process():
    dataset = torch.arange(10) * 10
    loader = make_loader(dataset, batch_size=4, seed=3, start_step=2, total_steps=5)
    expected = list(StepBatchSampler(10, 4, seed=3, start_step=2, total_steps=5))
    assert [batch.tolist() for batch in loader] == [[10 * i for i in b] for b in expected]


class _ReaderPid(torch.utils.data.Dataset):
    """Each item is the id of the process that read it."""

    def __len__(self) -> int:
        return 4

    def __getitem__(self, index: int) -> int:
        return os.getpid()


def test_the_default_loader_reads_in_this_process_into_unpinned_memory():
    loader = make_loader(_ReaderPid(), batch_size=2, seed=0, start_step=0, total_steps=2)
    assert {int(pid) for batch in loader for pid in batch} == {os.getpid()}
    assert not loader.pin_memory  # pinned host memory only where the caller asks (a CUDA trainer)


def test_spaced_indices_keep_the_first_and_the_last_or_take_a_short_range_whole():
    assert spaced(10, 4).tolist() == [0, 3, 6, 9]
    assert spaced(41, 5).tolist() == [0, 10, 20, 30, 40]
    assert spaced(4, 4).tolist() == [0, 1, 2, 3] and spaced(3, 8).tolist() == [0, 1, 2]


def test_held_out_batches_are_spaced_windows_cut_into_batches_of_the_batch_size():
    dataset = torch.arange(40) * 10
    loader = held_out_loader(dataset, batch_size=4, n_batches=3)
    expected = [spaced(40, 12).tolist()[i : i + 4] for i in (0, 4, 8)]
    assert [batch.tolist() for batch in loader] == [[10 * i for i in b] for b in expected]
    assert [batch.tolist() for batch in loader] == [[10 * i for i in b] for b in expected]  # again: fixed
    short = held_out_loader(torch.arange(6), batch_size=4, n_batches=3)
    assert [batch.tolist() for batch in short] == [[0, 1, 2, 3], [4, 5]]
