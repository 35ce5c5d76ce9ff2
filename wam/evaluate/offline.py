"""Held-out (offline) metrics: how far a policy's predicted chunks are from the demonstrations
of episodes it never trained on, beside two reference predictors that give the numbers a scale.

Windows: up to eval.offline_windows start steps of the held-out episodes, evenly spaced over
them (the same windows at every evaluation, for every policy), in the training batch layout.

Metrics, physical units, mean absolute error per action dimension over the steps of each
window that lie inside its episode (`action_is_pad` steps excluded):

    pos_mm_h, pos_mm_H        position deltas (mm) over the first h = horizon.execute steps / all H
    rot_deg_h, rot_deg_H      rotation deltas (degrees), likewise
    pos_mm_h_free             pos_mm_h over windows whose current step is in free space ...
    pos_mm_h_contact          ... and in contact (recorded force field of both pads > CONTACT_N N)

A phase with no window is left out (never NaN). Reference predictors on the same windows:

    const   the mean action of the training episodes at every step of the chunk
    nn      the chunk of the nearest training window ("replay the closest demonstration"):
            distance over [8x8 average-pooled image, proprio scaled to [-1, 1]], each block
            divided by the square root of its size so both weigh alike

A policy family may add its own metrics (Policy.offline_metrics: the flow family scores its
predicted future latents against the targets and against a persistence predictor).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from wam import schema
from wam.config import Config
from wam.data.loader import spaced
from wam.data.sampler import EpisodeWindows
from wam.data.stats import episode_rows
from wam.data.store import EpisodeStore
from wam.data.store import pads as store_pads
from wam.policies.base import OBS_KEYS, Policy, eval_mode
from wam.sim.signals import ACTION_GROUPS, CONTACT_N, contact_signal

NN_POOL = 8  # side of the pooled image in the nearest-neighbour features
Predictor = Callable[[dict[str, torch.Tensor]], torch.Tensor]  # batch -> (N, H, A) physical


@dataclass
class HeldOut:
    """Held-out windows, stacked: `batch` in the training layout (CPU), `contact` (N,) bool."""

    batch: dict[str, torch.Tensor]
    contact: np.ndarray

    def __len__(self) -> int:
        return len(self.contact)


def stack(windows: EpisodeWindows, indices: Sequence[int] | np.ndarray) -> dict[str, torch.Tensor]:
    items = [windows[int(i)] for i in indices]
    return {k: torch.stack([item[k] for item in items]) for k in items[0]}


def held_out_windows(store: EpisodeStore, config: Config, episodes: Sequence[int]) -> HeldOut | None:
    """Up to eval.offline_windows windows of `episodes`; None when there are none."""
    if not episodes:
        return None
    windows = EpisodeWindows(store, config, episodes)
    pick = spaced(len(windows), config.eval.offline_windows)
    steps = windows.start_steps[pick]
    pads = store.load(store_pads(store.attrs))
    contact = contact_signal({k: v[steps] for k, v in pads.items()}) > CONTACT_N
    return HeldOut(stack(windows, pick), np.asarray(contact, dtype=bool))


def contact_fraction(store: EpisodeStore) -> float:
    """Share of all stored steps in contact (the pads' tared |field| summed > CONTACT_N)."""
    pads = store.load(store_pads(store.attrs))
    return float(np.mean(contact_signal(pads) > CONTACT_N)) if store.n_steps else 0.0


def chunk_errors(pred: torch.Tensor, held: HeldOut, execute: int) -> dict[str, float]:
    """The module docstring's metrics of predicted chunks `pred` (N, H, A), physical units."""
    target, valid = held.batch["action"], ~held.batch["action_is_pad"]  # (N, H, A), (N, H)
    err = (pred.float() - target.float()).abs()
    out: dict[str, float] = {}
    for group in schema.OFFLINE_GROUPS:
        lo, hi, scale = ACTION_GROUPS[group]
        per_step = err[..., lo:hi].mean(-1) * scale  # (N, H)
        for span, steps in zip(schema.OFFLINE_SPANS, (execute, per_step.shape[1])):
            out[f"{group}_{span}"] = _masked_mean(per_step[:, :steps], valid[:, :steps])
        if group == "pos_mm":
            for phase, rows in zip(schema.OFFLINE_PHASES, (~held.contact, held.contact)):
                if rows.any():
                    rows_t = torch.as_tensor(rows)
                    out[f"pos_mm_h_{phase}"] = _masked_mean(per_step[rows_t, :execute], valid[rows_t, :execute])
    return out


def _masked_mean(values: torch.Tensor, valid: torch.Tensor) -> float:
    n = valid.sum()
    return float((values * valid).sum() / n) if n > 0 else float("nan")


@torch.no_grad()
def predict_chunks(policy: Policy, held: HeldOut, batch_size: int = 64) -> torch.Tensor:
    """(N, H, A) physical predictions of `policy` (eval mode, a fixed RNG) on the held-out windows."""
    device = next(policy.parameters()).device
    chunks = []
    with eval_mode(policy, seed=0):
        for start in range(0, len(held), batch_size):
            obs = {k: held.batch[k][start : start + batch_size].to(device) for k in OBS_KEYS}
            policy.reset()
            chunks.append(policy.predict_action_chunk(obs).float().cpu())
    return torch.cat(chunks)


FAMILY_WINDOWS = 256  # held-out windows the family's own metrics (Policy.offline_metrics) use


@torch.no_grad()
def policy_metrics(policy: Policy, held: HeldOut, config: Config) -> dict[str, float]:
    """Chunk errors of `policy` plus its family's own offline metrics, on the held-out windows."""
    out = chunk_errors(predict_chunks(policy, held), held, config.horizon.execute)
    device = next(policy.parameters()).device
    with eval_mode(policy, seed=0):
        out.update(policy.offline_metrics({k: v[:FAMILY_WINDOWS].to(device) for k, v in held.batch.items()}))
    return out


# ---- reference predictors ----------------------------------------------------------------


def constant_predictor(store: EpisodeStore, train_episodes: Sequence[int], horizon: int) -> Predictor:
    """Predicts the mean training action at every step of every chunk."""
    mean = torch.as_tensor(store.load(("action",))["action"][episode_rows(store, train_episodes)].mean(0))
    return lambda batch: mean.expand(len(batch["action"]), horizon, -1)


def _current(x: torch.Tensor, step_dims: int) -> torch.Tensor:
    """The current frame of an observation key: (N, T, ...) -> (N, ...) when it has a time axis."""
    return x[:, -1] if x.dim() == step_dims + 2 else x


def nn_features(image: torch.Tensor, proprio: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor) -> torch.Tensor:
    """(N, F) nearest-neighbour features of images (N, 3, S, S) in [0, 1] and proprio (N, P)."""
    pooled = torch.nn.functional.adaptive_avg_pool2d(image.float(), NN_POOL).flatten(1)
    scaled = 2 * (proprio.float() - lo) / (hi - lo).clamp_min(1e-6) - 1
    return torch.cat([pooled / pooled.shape[1] ** 0.5, scaled / scaled.shape[1] ** 0.5], dim=1)


def nearest_neighbour_predictor(store: EpisodeStore, config: Config, train_episodes: Sequence[int]) -> Predictor:
    """Replays the action chunk of the training window nearest to each observation."""
    windows = EpisodeWindows(store, config, train_episodes)
    steps = windows.start_steps
    data = store.load(("image", "proprio"))
    proprio = torch.as_tensor(data["proprio"][steps])
    lo, hi = proprio.amin(0), proprio.amax(0)
    keys = torch.cat(
        [
            nn_features(torch.as_tensor(data["image"][steps[i : i + 1024]]) / 255.0, proprio[i : i + 1024], lo, hi)
            for i in range(0, len(steps), 1024)
        ]
    )

    def predict(batch: dict[str, torch.Tensor]) -> torch.Tensor:
        query = nn_features(_current(batch["image"], 3), _current(batch["proprio"], 1), lo, hi)
        nearest = torch.cdist(query, keys).argmin(dim=1)
        return torch.stack([windows[int(i)]["action"] for i in nearest])

    return predict


def reference_metrics(
    store: EpisodeStore, config: Config, train_episodes: Sequence[int], held: HeldOut
) -> dict[str, dict[str, float]]:
    """{"const": metrics, "nn": metrics} of the two reference predictors on `held`."""
    predictors = dict(
        zip(
            schema.REFERENCE_PREDICTORS,
            (
                constant_predictor(store, train_episodes, config.horizon.action),
                nearest_neighbour_predictor(store, config, train_episodes),
            ),
        )
    )
    return {
        name: chunk_errors(predict(held.batch), held, config.horizon.execute) for name, predict in predictors.items()
    }
