"""Normalisation statistics of an episode store, in the format of wam.nn.normalizer:

    {"action":  {"min": (A,), "max": (A,), "mean": (A,), "std": (A,)},     physical units
     "proprio": {"min": (P,), "max": (P,)},
     "tactile": {"mean": (C,), "std": (C,)}}    per channel of the pad's reading (newtons)

Computed over the committed steps of the chosen episodes (the training split), tactile
from the pads that feed the policy (obs.tactile_pads, stacked on the channel axis as the policy
sees them). Values are float32 torch tensors.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from wam.config import Config
from wam.data.obs import policy_tactile, tactile_keys
from wam.data.store import EpisodeStore


def episode_rows(store: EpisodeStore, episodes: Sequence[int] | None) -> np.ndarray:
    """Global step indices of the chosen episodes (all committed steps when None)."""
    if episodes is None:
        return np.arange(store.n_steps)
    return np.concatenate([np.arange(*store.episode_bounds(i)) for i in episodes] or [np.zeros(0, np.int64)])


def compute_stats(
    store: EpisodeStore, config: Config, episodes: Sequence[int] | None = None
) -> dict[str, dict[str, torch.Tensor]]:
    """Stats over the chosen episodes of `store` (see module docstring for the format)."""
    keys = tactile_keys(config)
    data = store.load(("action", "proprio", *keys))
    rows = episode_rows(store, episodes)
    if len(rows) == 0:
        raise ValueError(f"{store.path}: no steps to compute normalisation statistics from")
    action, proprio = data["action"][rows], data["proprio"][rows]
    tactile = policy_tactile({k: data[k][rows] for k in keys}, config).numpy().astype(np.float64)  # (N, C, h, w)
    return {
        "action": {
            "min": _tensor(action.min(0)),
            "max": _tensor(action.max(0)),
            "mean": _tensor(action.astype(np.float64).mean(0)),
            "std": _tensor(action.astype(np.float64).std(0)),
        },
        "proprio": {"min": _tensor(proprio.min(0)), "max": _tensor(proprio.max(0))},
        "tactile": {"mean": _tensor(tactile.mean((0, 2, 3))), "std": _tensor(tactile.std((0, 2, 3)))},
    }


def _tensor(values: np.ndarray) -> torch.Tensor:
    return torch.as_tensor(np.asarray(values, dtype=np.float32))
