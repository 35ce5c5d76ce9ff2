"""The one EMA (wam/nn/ema.py): its warm-up schedule, what it averages and copies, and why
diffusers' EMAModel is not it."""

from __future__ import annotations

import pytest
import torch

from wam.nn.ema import Ema, ema_step, warmup_decay


def test_the_warmup_schedule_is_pinned():
    """min(decay, (1 + n) / (10 + n)) after n updates: 2/11, 3/12, ..., and `decay` from the update
    where the warm-up reaches it (0.999: update 8990; 0.9: update 80)."""
    assert [warmup_decay(0.999, n) for n in (1, 2, 3, 90)] == pytest.approx([2 / 11, 3 / 12, 4 / 13, 91 / 100])
    assert warmup_decay(0.999, 8989) < 0.999 == warmup_decay(0.999, 8991) == warmup_decay(0.999, 10**6)
    assert warmup_decay(0.9, 79) < 0.9 == warmup_decay(0.9, 81)


def test_the_policy_average_follows_the_schedule_step_by_step():
    live = torch.nn.Linear(1, 1, bias=False)
    ema = Ema(live, decay=0.5)
    expected = float(ema.module.weight)
    for n, target in enumerate((1.0, -2.0, 3.0, 0.5), start=1):
        with torch.no_grad():
            live.weight.fill_(target)
        ema.update(live)
        d = min(0.5, (1 + n) / (10 + n))
        expected = d * expected + (1 - d) * target
        assert float(ema.module.weight) == pytest.approx(expected) and ema.updates == n


def test_float_buffers_are_averaged_or_copied_and_integer_buffers_copied():
    live = torch.nn.BatchNorm1d(2)
    average = torch.nn.BatchNorm1d(2)
    with torch.no_grad():
        live.running_mean.fill_(1.0)
        live.num_batches_tracked.fill_(7)
    ema_step(average, live, 0.75)
    assert torch.allclose(average.running_mean, torch.full((2,), 0.25)) and int(average.num_batches_tracked) == 7
    ema_step(average, live, 0.75, copy_buffers=True)
    assert torch.equal(average.running_mean, live.running_mean)


def test_diffusers_ema_model_is_not_our_schedule():
    """Why wam keeps its own: EMAModel's first update is a plain copy (decay 0) and its warm-up
    runs one update behind ours; it steps parameters only (buffers are not its)."""
    from diffusers.training_utils import EMAModel

    library = EMAModel(torch.nn.Linear(1, 1).parameters(), decay=0.999, use_ema_warmup=False)
    assert library.get_decay(1) == 0.0 != warmup_decay(0.999, 1)
    assert library.get_decay(2) == pytest.approx(warmup_decay(0.999, 1))  # one update behind
