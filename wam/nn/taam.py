"""Tactile Asymmetric Attention (TAAM): a transformer over visual, tactile and action tokens
whose attention is asymmetric between the modalities, with a touch-aware bias.

Token groups of one sequence (length L), in this order:

    vis     visual tokens: one per observation frame (visual features + proprio) and
            `vis_queries` future-visual query tokens                         V = T + Q
    tac     tactile tokens: one per observation frame, plus one touch query  K = T + 1
    act     the H noisy action tokens                                         H

Who attends to whom (a query row may read a key column):

    vis  -> vis only         (published: video queries are masked from tactile keys; ours:
                              from action keys too, which carry touch after the first layer,
                              so no tactile information reaches a visual position by any path)
    tac  -> everything
    act  -> everything, with the touch-aware bias b added to its logits on tactile keys

    b = clip(alpha * clip01(tanh(ReLU(|dc| - theta) / temperature)), 0, b_max)    per sample

where dc is the change of the touch-state summary (see wam.policies.tactile_wam.model). The
blocks are pre-norm transformer layers (LayerNorm, multi-head attention with the additive
mask, LayerNorm, GELU MLP of ratio `ff_ratio`).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class TokenLayout:
    """Sizes of the three token groups; slices into the sequence."""

    vis: int
    tac: int
    act: int

    @property
    def length(self) -> int:
        return self.vis + self.tac + self.act

    @property
    def vis_slice(self) -> slice:
        return slice(0, self.vis)

    @property
    def tac_slice(self) -> slice:
        return slice(self.vis, self.vis + self.tac)

    @property
    def act_slice(self) -> slice:
        return slice(self.vis + self.tac, self.length)


def touch_bias(delta: torch.Tensor, alpha: float, theta: float, temperature: float, b_max: float) -> torch.Tensor:
    """(B,) or (B, C) touch-state change -> (B,) bias b of the module docstring (>= 0)."""
    magnitude = delta.abs() if delta.dim() == 1 else delta.norm(dim=-1)
    gate = torch.tanh(torch.relu(magnitude - theta) / temperature).clamp(0.0, 1.0)
    return (alpha * gate).clamp(0.0, b_max)


def attention_mask(layout: TokenLayout, bias: torch.Tensor) -> torch.Tensor:
    """(B, 1, L, L) additive mask: -inf where a query may not read a key, `bias` (B,) on
    action-query -> tactile-key logits, 0 elsewhere."""
    positions = torch.arange(layout.length, device=bias.device)
    vis, tac, act = (_within(positions, s) for s in (layout.vis_slice, layout.tac_slice, layout.act_slice))
    blocked = vis[:, None] & ~vis[None, :]  # (L, L): vis reads vis only
    biased = (act[:, None] & tac[None, :]).to(bias.dtype)  # (L, L): action queries on tactile keys
    # built without in-place writes, so it traces to one static graph for any batch (wam.export)
    mask = torch.zeros(blocked.shape, device=bias.device, dtype=bias.dtype).masked_fill(blocked, float("-inf"))
    mask = mask + bias.view(-1, 1, 1, 1) * biased
    return mask


def _within(positions: torch.Tensor, part: slice) -> torch.Tensor:
    """(L,) bool: which sequence positions lie in `part`."""
    return (positions >= part.start) & (positions < part.stop)


class TransformerLayer(nn.Module):
    """Pre-norm layer: x + MHA(LN(x), mask), then x + MLP(LN(x)). (B, L, D) -> (B, L, D)."""

    def __init__(self, d_model: int, heads: int, ff_ratio: int):
        super().__init__()
        self.heads = heads
        self.norm1, self.norm2 = nn.LayerNorm(d_model), nn.LayerNorm(d_model)
        self.qkv = nn.Linear(d_model, 3 * d_model)
        self.proj = nn.Linear(d_model, d_model)
        self.mlp = nn.Sequential(
            nn.Linear(d_model, ff_ratio * d_model), nn.GELU(), nn.Linear(ff_ratio * d_model, d_model)
        )

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        b, length, d = x.shape
        q, k, v = self.qkv(self.norm1(x)).view(b, length, 3, self.heads, d // self.heads).permute(2, 0, 3, 1, 4)
        attended = nn.functional.scaled_dot_product_attention(q, k, v, attn_mask=mask)  # (B, heads, L, d_h)
        x = x + self.proj(attended.transpose(1, 2).reshape(b, length, d))
        return x + self.mlp(self.norm2(x))


class TAAMTransformer(nn.Module):
    """tokens (B, L, D), bias (B,) -> (B, L, D) through `layers` TransformerLayers with the TAAM mask."""

    def __init__(self, layout: TokenLayout, d_model: int, heads: int, layers: int, ff_ratio: int):
        super().__init__()
        self.layout = layout
        self.layers = nn.ModuleList(TransformerLayer(d_model, heads, ff_ratio) for _ in range(layers))
        self.norm = nn.LayerNorm(d_model)

    def forward(self, tokens: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
        assert tokens.shape[1] == self.layout.length, f"expected {self.layout.length} tokens, got {tokens.shape[1]}"
        mask = attention_mask(self.layout, bias.to(tokens.dtype))
        for layer in self.layers:
            tokens = layer(tokens, mask)
        return self.norm(tokens)
