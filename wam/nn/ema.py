"""The one exponential moving average of a module's weights. The deployed policy (wam.train's
`Ema`, with a warm-up) and the future-target encoders (wam.nn.targets, a fixed decay) both
step with `ema_step`:

    average <- decay * average + (1 - decay) * live    for every parameter, and for every
                                                       floating-point buffer unless copy_buffers
    integer buffers (BatchNorm's batch counter) are copied, as are all buffers with copy_buffers

`warmup_decay(decay, n)` = min(decay, (1 + n) / (10 + n)) after n updates (n >= 1): the first
updates follow the live weights closely (2/11, 3/12, ... until `decay`).

diffusers' EMAModel has the same (1 + s) / (10 + s) warm-up but is not used: it averages
parameters only (BatchNorm running statistics of the average would stay at their initial
values; frozen parameters are copied, not averaged), and it counts one update later (s =
updates - 1: its first update is a plain copy, decay 0). tests/nn/test_ema.py pins both.
"""

from __future__ import annotations

import copy

import torch
from torch import nn


def warmup_decay(decay: float, updates: int) -> float:
    """The decay of update number `updates` (1, 2, ...): min(decay, (1 + n) / (10 + n))."""
    return min(decay, (1 + updates) / (10 + updates))


@torch.no_grad()
def ema_step(average: nn.Module, live: nn.Module, decay: float, copy_buffers: bool = False) -> None:
    """One step of `average` (the same architecture as `live`) towards `live`, in place."""
    for a, x in zip(average.parameters(), live.parameters()):
        a.lerp_(x, 1.0 - decay)
    for a, x in zip(average.buffers(), live.buffers()):
        if a.is_floating_point() and not copy_buffers:
            a.lerp_(x, 1.0 - decay)
        else:
            a.copy_(x)


class Ema:
    """A frozen copy of a module (eval mode, no gradients) that follows it with the warm-up decay."""

    def __init__(self, model: nn.Module, decay: float):
        self.module = copy.deepcopy(model).eval().requires_grad_(False)
        self.decay, self.updates = decay, 0

    def update(self, model: nn.Module) -> None:
        """One EMA step towards `model` (same architecture); integer buffers are copied."""
        self.updates += 1
        ema_step(self.module, model, warmup_decay(self.decay, self.updates))
