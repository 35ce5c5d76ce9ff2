"""Action autoencoder (VITA style): Conv1d encoder over the chunk, MLP decoder.

    E_a: (B, H, A) normalised actions -> (B, d_a)
    D_a: (B, d_a)                      -> (B, H, A) normalised actions
"""

from __future__ import annotations

import torch
from torch import nn


class ActionEncoder(nn.Module):
    """(B, H, A) -> (B, d_a): two temporal Conv1d layers (kernel 3), flatten, linear."""

    def __init__(self, horizon: int, action_dim: int, latent_dim: int, hidden: int):
        super().__init__()
        self.horizon, self.action_dim = horizon, action_dim
        self.conv = nn.Sequential(
            nn.Conv1d(action_dim, hidden, 3, padding=1),
            nn.GELU(),
            nn.Conv1d(hidden, hidden, 3, padding=1),
            nn.GELU(),
        )
        self.out = nn.Linear(hidden * horizon, latent_dim)

    def forward(self, action: torch.Tensor) -> torch.Tensor:
        expected = (self.horizon, self.action_dim)
        assert action.shape[1:] == expected, f"action must be (B, {expected[0]}, {expected[1]}), got {tuple(action.shape)}"
        h = self.conv(action.transpose(1, 2))  # (B, hidden, H)
        return self.out(h.flatten(1))


class ActionDecoder(nn.Module):
    """(B, d_a) -> (B, H, A): MLP with two hidden layers."""

    def __init__(self, horizon: int, action_dim: int, latent_dim: int, hidden: int):
        super().__init__()
        self.horizon, self.action_dim = horizon, action_dim
        self.net = nn.Sequential(
            nn.Linear(latent_dim, hidden),
            nn.GELU(),
            nn.Linear(hidden, hidden),
            nn.GELU(),
            nn.Linear(hidden, horizon * action_dim),
        )

    def forward(self, z_a: torch.Tensor) -> torch.Tensor:
        return self.net(z_a).view(-1, self.horizon, self.action_dim)


class ActionAutoencoder(nn.Module):
    """E_a and D_a together; `forward` reconstructs (B, H, A) -> (B, H, A)."""

    def __init__(self, horizon: int, action_dim: int, latent_dim: int, hidden: int):
        super().__init__()
        self.encoder = ActionEncoder(horizon, action_dim, latent_dim, hidden)
        self.decoder = ActionDecoder(horizon, action_dim, latent_dim, hidden)

    def encode(self, action: torch.Tensor) -> torch.Tensor:
        return self.encoder(action)

    def decode(self, z_a: torch.Tensor) -> torch.Tensor:
        return self.decoder(z_a)

    def forward(self, action: torch.Tensor) -> torch.Tensor:
        return self.decode(self.encode(action))
