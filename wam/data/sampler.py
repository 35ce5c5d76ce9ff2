"""Training windows over an episode store, with every index derived from config.horizon.

For a start step t of an episode whose steps are lo .. last (last = end - 1):

    obs frames       t - horizon.obs + 1 .. t   before lo: the first frame repeated, obs_is_pad
    action           t .. t + horizon.action - 1  past last: the last action repeated, action_is_pad
    future_image     t + horizon.vis              past last: the last frame, future_image_is_pad
    future_tactile   t + horizon.tac              past last: the last frame, future_tactile_is_pad

Every step of every episode is a valid start step: windows that run past the episode end
are padded (flags say where), never dropped, so short episodes and long horizons still train.
Observation keys go through wam.data.obs.raw_to_policy, the conversion evaluation uses.
With horizon.obs = 1 the observation keys have no time axis and there is no obs_is_pad.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch.utils.data import Dataset

from wam.config import Config
from wam.data.obs import policy_image, policy_tactile, raw_to_policy, tactile_keys
from wam.data.store import EpisodeStore


@dataclass(frozen=True)
class WindowOffsets:
    """Step offsets relative to the start step t, all from config.horizon."""

    obs: np.ndarray  # (T,) -T+1 .. 0
    action: np.ndarray  # (H,) 0 .. H-1
    vis: int
    tac: int

    @classmethod
    def from_config(cls, config: Config) -> WindowOffsets:
        h = config.horizon
        return cls(obs=np.arange(-h.obs + 1, 1), action=np.arange(h.action), vis=h.vis, tac=h.tac)


def split_episodes(n_episodes: int, val_fraction: float) -> tuple[list[int], list[int]]:
    """(train, val) episode indices: the last round(val_fraction * E) episodes validate, at least
    one whenever val_fraction > 0 (a small store still reports held-out metrics) and never all."""
    n_val = min(max(1, int(round(val_fraction * n_episodes))), n_episodes - 1) if val_fraction > 0 else 0
    return list(range(n_episodes - n_val)), list(range(n_episodes - n_val, n_episodes))


def _clamped(indices: np.ndarray, lo: int, last: int) -> tuple[np.ndarray, np.ndarray]:
    """(indices clipped to [lo, last], bool mask of the ones that were outside)."""
    return np.clip(indices, lo, last), (indices < lo) | (indices > last)


class EpisodeWindows(Dataset):
    """torch Dataset of training windows (the batch layout of wam.policies.base).

    Loads the store's image, chosen tactile pad, proprio and action into memory once.
    """

    def __init__(self, store: EpisodeStore, config: Config, episodes: Sequence[int] | None = None):
        self.config = config
        self.offsets = WindowOffsets.from_config(config)
        self._tactile_keys = tactile_keys(config)
        self._data = store.load(("image", *self._tactile_keys, "proprio", "action"))
        episodes = range(store.n_episodes) if episodes is None else episodes
        bounds = [store.episode_bounds(i) for i in episodes]
        self._steps = np.concatenate([np.arange(lo, end) for lo, end in bounds]).astype(np.int64)
        self._lo = np.concatenate([np.full(end - lo, lo) for lo, end in bounds]).astype(np.int64)
        self._last = np.concatenate([np.full(end - lo, end - 1) for lo, end in bounds]).astype(np.int64)

    def __len__(self) -> int:
        return len(self._steps)

    @property
    def start_steps(self) -> np.ndarray:
        """(N,) int64 store step index of each window's current step t."""
        return self._steps.copy()

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        t, lo, last = int(self._steps[i]), int(self._lo[i]), int(self._last[i])
        item = self._observation(t, lo, last)
        action_idx, action_pad = _clamped(t + self.offsets.action, lo, last)
        item["action"] = torch.from_numpy(self._data["action"][action_idx])
        item["action_is_pad"] = torch.from_numpy(action_pad)
        vis_idx, vis_pad = _clamped(np.array(t + self.offsets.vis), lo, last)
        tac_idx, tac_pad = _clamped(np.array(t + self.offsets.tac), lo, last)
        item["future_image"] = policy_image(self._data["image"][int(vis_idx)], self.config)
        item["future_image_is_pad"] = torch.tensor(bool(vis_pad))
        item["future_tactile"] = policy_tactile(
            {k: self._data[k][int(tac_idx)] for k in self._tactile_keys}, self.config
        )
        item["future_tactile_is_pad"] = torch.tensor(bool(tac_pad))
        return item

    def _observation(self, t: int, lo: int, last: int) -> dict[str, torch.Tensor]:
        idx, pad = _clamped(t + self.offsets.obs, lo, last)
        if len(idx) == 1:
            frames = {k: self._data[k][int(idx[0])] for k in ("image", *self._tactile_keys, "proprio")}
            return raw_to_policy(frames, self.config)
        frames = {k: self._data[k][idx] for k in ("image", *self._tactile_keys, "proprio")}
        return {**raw_to_policy(frames, self.config), "obs_is_pad": torch.from_numpy(pad)}
