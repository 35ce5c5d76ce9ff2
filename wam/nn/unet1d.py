"""1-D conditional U-Net over an action chunk with FiLM conditioning (Diffusion Policy's denoiser).

    x (B, H, A) noisy normalised actions, step (B,) diffusion steps, cond (B, G) observation
    features  ->  (B, H, A) predicted noise (or clean chunk)

Layout: the chunk is a sequence of H steps with A channels. Each level of the encoder has
two residual blocks at width down_dims[i] and halves the length (all but the last level;
a Conv1d of kernel 3, stride 2, padding 1, as Diffusion Policy's);
two residual blocks in the middle; the decoder mirrors the encoder, concatenating each
level's skip features, and doubles the length back. Every residual block is

    h = Block(x); h = scale(c) * h + bias(c); h = Block(h); out = h + Res(x)

with Block = Conv1d(kernel) -> GroupNorm(n_groups) -> Mish, c = [step embedding, cond] and
(scale, bias) = Linear(Mish(c)) per channel (FiLM). H must be divisible by
2 ** (len(down_dims) - 1).
"""

from __future__ import annotations

import torch
from torch import nn

from wam.nn.embedding import sinusoidal_embedding


class ConvBlock(nn.Sequential):
    """(B, C_in, L) -> (B, C_out, L): Conv1d (same padding), GroupNorm, Mish."""

    def __init__(self, c_in: int, c_out: int, kernel: int, groups: int):
        super().__init__(nn.Conv1d(c_in, c_out, kernel, padding=kernel // 2), nn.GroupNorm(groups, c_out), nn.Mish())


class FiLMResBlock(nn.Module):
    """(B, C_in, L), cond (B, D) -> (B, C_out, L); see the module docstring."""

    def __init__(self, c_in: int, c_out: int, cond_dim: int, kernel: int, groups: int):
        super().__init__()
        self.first, self.second = ConvBlock(c_in, c_out, kernel, groups), ConvBlock(c_out, c_out, kernel, groups)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * c_out))
        self.residual = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        scale, bias = self.film(cond).unsqueeze(-1).chunk(2, dim=1)  # (B, C_out, 1) each
        h = self.second(scale * self.first(x) + bias)
        return h + self.residual(x)


class ConditionalUnet1D(nn.Module):
    """See the module docstring."""

    def __init__(
        self,
        action_dim: int,
        cond_dim: int,
        down_dims: tuple[int, ...],
        kernel: int,
        groups: int,
        step_embed_dim: int,
    ):
        super().__init__()
        self.step_embed_dim = step_embed_dim
        self.step_mlp = nn.Sequential(
            nn.Linear(step_embed_dim, 4 * step_embed_dim), nn.Mish(), nn.Linear(4 * step_embed_dim, step_embed_dim)
        )
        c = step_embed_dim + cond_dim
        widths = [action_dim, *down_dims]
        self.down = nn.ModuleList()
        for i, (w_in, w_out) in enumerate(zip(widths[:-1], widths[1:])):
            last = i == len(down_dims) - 1
            self.down.append(
                nn.ModuleList(
                    [
                        FiLMResBlock(w_in, w_out, c, kernel, groups),
                        FiLMResBlock(w_out, w_out, c, kernel, groups),
                        nn.Identity() if last else nn.Conv1d(w_out, w_out, 3, stride=2, padding=1),
                    ]
                )
            )
        mid = down_dims[-1]
        self.mid = nn.ModuleList([FiLMResBlock(mid, mid, c, kernel, groups), FiLMResBlock(mid, mid, c, kernel, groups)])
        self.up = nn.ModuleList()
        for w_out, w_in in zip(reversed(down_dims[:-1]), reversed(down_dims[1:])):
            self.up.append(
                nn.ModuleList(
                    [
                        FiLMResBlock(2 * w_in, w_out, c, kernel, groups),
                        FiLMResBlock(w_out, w_out, c, kernel, groups),
                        nn.ConvTranspose1d(w_out, w_out, 4, stride=2, padding=1),
                    ]
                )
            )
        self.final = nn.Sequential(
            ConvBlock(down_dims[0], down_dims[0], kernel, groups), nn.Conv1d(down_dims[0], action_dim, 1)
        )

    def forward(self, x: torch.Tensor, step: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        """x (B, H, A), step (B,) or (), cond (B, G) -> (B, H, A)."""
        step = step.expand(x.shape[0]) if step.dim() == 0 else step
        c = torch.cat([self.step_mlp(sinusoidal_embedding(step, self.step_embed_dim)), cond], dim=-1)
        h, skips = x.transpose(1, 2), []  # (B, A, H)
        for block_a, block_b, downsample in self.down:
            h = block_b(block_a(h, c), c)
            skips.append(h)
            h = downsample(h)
        for block in self.mid:
            h = block(h, c)
        for (block_a, block_b, upsample), skip in zip(self.up, reversed(skips[1:])):
            h = upsample(block_b(block_a(torch.cat([h, skip], dim=1), c), c))
        return self.final(h).transpose(1, 2)
