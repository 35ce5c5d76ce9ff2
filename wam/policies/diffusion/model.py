"""Diffusion Policy (DP) and DP-VT: a 1-D conditional U-Net denoiser (wam.nn.unet1d) over the
action chunk, FiLM-conditioned on the flattened features of horizon.obs frames.

    cond = [f_vis, (f_tac,) q] for each of the T frames, flattened    (B, T * F)
    eps_hat = UNet(a_k, k, cond)                                        (B, H, A)

DP-VT adds the force field through its own from-scratch ResNet-18 (GroupNorm), concatenated
with the visual features and the proprioception (ManiFeel's recipe). Loss and sampling:
wam.policies.diffusion.base.
"""

from __future__ import annotations

import torch

from wam.nn.unet1d import ConditionalUnet1D
from wam.policies.diffusion.base import DiffusionBase, flat_condition
from wam.policies.diffusion.config import DiffusionConfig


class DiffusionPolicy(DiffusionBase):
    loss_names = ("diffusion",)
    config: DiffusionConfig

    def __init__(self, config: DiffusionConfig):
        super().__init__(config)
        m, T, P = config.model, config.horizon.obs, config.obs.proprio_dim
        per_frame = self.visual.out_dim + (self.tactile.out_dim if self.tactile is not None else 0) + P
        self.unet = ConditionalUnet1D(
            config.action.dim, T * per_frame, tuple(m.down_dims), m.kernel_size, m.n_groups, m.step_embed_dim
        )

    def context(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {"cond": flat_condition(self.frame_features(obs))}

    def denoise(
        self, noisy: torch.Tensor, step: torch.Tensor, context: dict[str, torch.Tensor], state: dict[str, torch.Tensor]
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        return self.unet(noisy, step, context["cond"]), state

    def compute_loss(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """(total, {"diffusion": ...}) with total = loss.diffusion * the denoising MSE."""
        term = self.noise_loss(batch, self.context(batch))
        return self.config.loss.diffusion * term, {"diffusion": term}
