"""Dataset normalisation as a module: the statistics are buffers, so they live in the checkpoint.

Stats dict format (what `set_normalizer` / `Normalizer.load_stats` accept; values are
torch tensors, numpy arrays or lists, float, per channel):

    {
        "action":  {"min": (A,), "max": (A,),       physical action units (m, rad, m); mean and
                    "mean": (A,), "std": (A,)},     std are read only for "mean_std"
        "proprio": {"min": (P,), "max": (P,)},      physical proprio units (m, 6D rotation, m)
        "tactile": {"mean": (C,), "std": (C,)},     per channel of the pad's reading (newtons)
    }

Proprio is min-max scaled to [-1, 1] per dimension; actions too under `action_normalization`
"min_max", or standardised per dimension, (x - mean) / std, under "mean_std" (action.normalization:
why a policy would want it is in that key's comment). A dimension whose half-range (min-max) or
std (mean-std) is below `EPS` = 1e-4 (of its unit) is only centred (scale 1), so a constant
gripper channel does not blow up. Either way the module holds a per-dimension center and scale,
so a checkpoint or an exported graph does not depend on which one fitted them.
Tactile is standardised per channel: (x - mean) / std, the std floored at
`tactile_floor` N (obs.tactile_floor_n, a physical resolution: a force field that hardly varies
in the demonstrations is not blown up to unit scale; see the config's docstring).
Before `load_stats` the module is the identity (`fitted` is False).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
from torch import nn

EPS = 1e-4

ACTION_NORMALIZATIONS = ("min_max", "mean_std")

_EXPECTED = {
    "action": ("min", "max"),
    "proprio": ("min", "max"),
    "tactile": ("mean", "std"),
}


class Normalizer(nn.Module):
    """Physical units <-> network units for action (B, ..., A), proprio (B, P), tactile (B, C, h, w)."""

    def __init__(
        self,
        action_dim: int,
        proprio_dim: int,
        tactile_channels: int = 3,
        tactile_floor: float = EPS,
        action_normalization: str = "min_max",
    ):
        super().__init__()
        if action_normalization not in ACTION_NORMALIZATIONS:
            raise ValueError(
                f"action normalization must be one of {ACTION_NORMALIZATIONS}, got {action_normalization!r}"
            )
        self.tactile_floor = float(tactile_floor)
        self.action_normalization = action_normalization
        self.register_buffer("action_center", torch.zeros(action_dim))
        self.register_buffer("action_scale", torch.ones(action_dim))
        self.register_buffer("proprio_center", torch.zeros(proprio_dim))
        self.register_buffer("proprio_scale", torch.ones(proprio_dim))
        self.register_buffer("tactile_mean", torch.zeros(tactile_channels))
        self.register_buffer("tactile_std", torch.ones(tactile_channels))
        self.register_buffer("fitted", torch.tensor(False))

    def load_stats(self, stats: Mapping[str, Mapping[str, Any]]) -> None:
        """Install statistics in the format of the module docstring; errors name the key."""
        expected = dict(_EXPECTED)
        if self.action_normalization == "mean_std":
            expected["action"] = ("mean", "std")
        for key, fields in expected.items():
            if key not in stats:
                raise ValueError(f"normalizer stats: missing key '{key}' (expected {list(expected)})")
            missing = [f for f in fields if f not in stats[key]]
            if missing:
                raise ValueError(f"normalizer stats: '{key}' lacks {missing} (expected {list(fields)})")
        for key in ("action", "proprio"):
            if key == "action" and self.action_normalization == "mean_std":
                center, scale = self._stat(stats, key, "mean"), self._stat(stats, key, "std")
            else:
                lo, hi = self._stat(stats, key, "min"), self._stat(stats, key, "max")
                center, scale = (hi + lo) / 2, (hi - lo) / 2
            getattr(self, f"{key}_center").copy_(center)
            getattr(self, f"{key}_scale").copy_(torch.where(scale < EPS, torch.ones_like(scale), scale))
        self.tactile_mean.copy_(self._stat(stats, "tactile", "mean"))
        self.tactile_std.copy_(self._stat(stats, "tactile", "std").clamp_min(self.tactile_floor))
        self.fitted.fill_(True)

    def _stat(self, stats: Mapping[str, Mapping[str, Any]], key: str, field: str) -> torch.Tensor:
        target = getattr(self, f"{key}_center" if key != "tactile" else "tactile_mean")
        value = torch.as_tensor(stats[key][field], dtype=torch.float32).reshape(-1)
        if value.shape != target.shape:
            raise ValueError(
                f"normalizer stats: '{key}.{field}' has shape {tuple(value.shape)}, expected {tuple(target.shape)}"
            )
        if not torch.isfinite(value).all():
            raise ValueError(f"normalizer stats: '{key}.{field}' contains NaN or inf")
        return value.to(target.device)

    def normalize_action(self, action: torch.Tensor) -> torch.Tensor:
        """(..., A) physical -> (..., A) network units: about [-1, 1] (min-max) or standardised (mean-std)."""
        return (action - self.action_center) / self.action_scale

    def unnormalize_action(self, action: torch.Tensor) -> torch.Tensor:
        """(..., A) network units -> (..., A) physical."""
        return action * self.action_scale + self.action_center

    def normalize_proprio(self, proprio: torch.Tensor) -> torch.Tensor:
        """(..., P) physical -> (..., P) in about [-1, 1]."""
        return (proprio - self.proprio_center) / self.proprio_scale

    def normalize_tactile(self, tactile: torch.Tensor) -> torch.Tensor:
        """(B, C, h, w) physical (newtons) -> standardised per channel."""
        shape = (-1, 1, 1)
        return (tactile - self.tactile_mean.view(shape)) / self.tactile_std.view(shape)
