"""Action autoencoder (VITA style): Conv1d encoder over the chunk, MLP decoder.

    E_a: (B, H, A) normalised actions -> (B, d_a)
    D_a: (B, d_a)                      -> (B, H, A) normalised actions

The encoder is `layers` temporal Conv1d layers (kernel `kernel`, stride `stride`, width
`hidden`, GELU), flattened into one linear map to d_a; VITA's published sizes are 3 layers,
kernel 5, stride 2, width 512 (16 steps -> 8 -> 4 -> 2). The decoder is an MLP of
`decoder_layers` linear layers (width `hidden`, GELU between them).
"""

from __future__ import annotations

import torch
from torch import nn


def conv_length(length: int, kernel: int, stride: int, layers: int) -> int:
    """Sequence length after `layers` Conv1d layers with padding kernel // 2 (always >= 1)."""
    for _ in range(layers):
        length = (length + 2 * (kernel // 2) - kernel) // stride + 1
    return length


class ActionEncoder(nn.Module):
    """(B, H, A) -> (B, d_a)."""

    def __init__(
        self,
        horizon: int,
        action_dim: int,
        latent_dim: int,
        hidden: int,
        layers: int,
        kernel: int,
        stride: int,
    ):
        super().__init__()
        self.horizon, self.action_dim = horizon, action_dim
        convs: list[nn.Module] = []
        for i in range(layers):
            convs += [nn.Conv1d(action_dim if i == 0 else hidden, hidden, kernel, stride, kernel // 2), nn.GELU()]
        self.conv = nn.Sequential(*convs)
        self.out = nn.Linear(hidden * conv_length(horizon, kernel, stride, layers), latent_dim)

    def forward(self, action: torch.Tensor) -> torch.Tensor:
        expected = (self.horizon, self.action_dim)
        assert action.shape[1:] == expected, (
            f"action must be (B, {expected[0]}, {expected[1]}), got {tuple(action.shape)}"
        )
        h = self.conv(action.transpose(1, 2))  # (B, hidden, L)
        return self.out(h.flatten(1))


class ActionDecoder(nn.Module):
    """(B, d_a) -> (B, H, A): an MLP of `layers` linear layers."""

    def __init__(self, horizon: int, action_dim: int, latent_dim: int, hidden: int, layers: int):
        super().__init__()
        self.horizon, self.action_dim = horizon, action_dim
        widths = [latent_dim] + [hidden] * (layers - 1) + [horizon * action_dim]
        mlp: list[nn.Module] = []
        for i, (w_in, w_out) in enumerate(zip(widths[:-1], widths[1:])):
            mlp += [nn.Linear(w_in, w_out)] + ([nn.GELU()] if i < layers - 1 else [])
        self.net = nn.Sequential(*mlp)

    def forward(self, z_a: torch.Tensor) -> torch.Tensor:
        return self.net(z_a).view(-1, self.horizon, self.action_dim)


class ActionAutoencoder(nn.Module):
    """E_a and D_a together; `forward` reconstructs (B, H, A) -> (B, H, A)."""

    def __init__(
        self,
        horizon: int,
        action_dim: int,
        latent_dim: int,
        hidden: int,
        encoder_layers: int,
        kernel: int,
        stride: int,
        decoder_layers: int,
    ):
        super().__init__()
        self.encoder = ActionEncoder(horizon, action_dim, latent_dim, hidden, encoder_layers, kernel, stride)
        self.decoder = ActionDecoder(horizon, action_dim, latent_dim, hidden, decoder_layers)

    def encode(self, action: torch.Tensor) -> torch.Tensor:
        return self.encoder(action)

    def decode(self, z_a: torch.Tensor) -> torch.Tensor:
        return self.decoder(z_a)

    def forward(self, action: torch.Tensor) -> torch.Tensor:
        return self.decode(self.encode(action))
