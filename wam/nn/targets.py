"""Future-observation targets z_vis, z_tac: a gradient-free copy of an input encoder + projection.

    target(x) = Norm( P( E_target(x) ) )      x: future image or force field -> (B, d)

- E_target is `model.target_encoder`:
  "ema":       an exponential moving average of the online encoder (decay
               `model.target_ema_decay`, updated by `update()` after each optimiser step),
               always in eval mode (BatchNorm uses the copied running statistics);
  "stop_grad": the online encoder itself, run under no_grad.
- P is a fixed random linear map F -> d (seeded by the module's init, stored in the
  checkpoint, never trained).
- Norm is `model.target_norm`, without affine parameters:
  "batch" (default): each of the d channels standardised by its running mean and std over
               the training batches (BatchNorm1d statistics, momentum 0.01: updated while the
               policy trains, frozen in eval mode), so every target channel varies across
               observations with unit variance and a constant prediction scores about 1;
  "layer":     each target vector standardised over its own d channels (LayerNorm). When the
               encoder's features share a large common component this leaves targets that
               hardly differ between observations (measured with the small CNN: spread 0.03),
               and L_vis / L_tac become nearly trivial.

Why the latent cannot collapse: the targets never carry gradients, so L_vis / L_tac can
only move the *prediction* (z0, the velocity net, the online encoders through z0), never
pull the targets towards a constant. The target encoder's weights are the online
encoder's (or their slow average), and those are shaped by the action losses, which need
z0 to tell observations apart; a collapsed encoder would raise L_act / L_FM. The fixed P
cannot shrink, and the affine-free normalisation fixes the targets' scale, so the MSE cannot
be lowered by scaling targets down.
"""

from __future__ import annotations

import copy
from typing import Literal

import torch
from torch import nn

from wam.nn.ema import ema_step


class FutureTargetEncoder(nn.Module):
    """(B, ...) future observation -> (B, d) normalised target latent, without gradients."""

    def __init__(
        self,
        online: nn.Module,
        latent_dim: int,
        mode: Literal["ema", "stop_grad"],
        decay: float,
        norm: Literal["batch", "layer"] = "batch",
    ):
        super().__init__()
        if mode not in ("ema", "stop_grad"):
            raise ValueError(f"model.target_encoder={mode!r}: expected 'ema' or 'stop_grad'")
        self.mode, self.decay = mode, decay
        self.ema = copy.deepcopy(online).requires_grad_(False).eval() if mode == "ema" else None
        self.projection = nn.Linear(online.out_dim, latent_dim, bias=False).requires_grad_(False)
        norms = {
            "batch": lambda: nn.BatchNorm1d(latent_dim, affine=False, momentum=0.01),
            "layer": lambda: nn.LayerNorm(latent_dim, elementwise_affine=False),
        }
        self.norm = norms[norm]()

    def train(self, mode: bool = True) -> FutureTargetEncoder:
        super().train(mode)
        if self.ema is not None:
            self.ema.eval()
        return self

    @torch.no_grad()
    def forward(self, x: torch.Tensor, online: nn.Module) -> torch.Tensor:
        encoder = self.ema if self.ema is not None else online
        features = self.projection(encoder(x))
        if isinstance(self.norm, nn.BatchNorm1d) and len(features) < 2:  # no batch statistics of one sample
            return nn.functional.batch_norm(features, self.norm.running_mean, self.norm.running_var, eps=self.norm.eps)
        return self.norm(features)

    def update(self, online: nn.Module) -> None:
        """EMA step (wam.nn.ema): target <- decay * target + (1 - decay) * online; buffers (the
        online encoder's BatchNorm statistics) are copied."""
        if self.ema is not None:
            ema_step(self.ema, online, self.decay, copy_buffers=True)
