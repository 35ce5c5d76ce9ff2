"""The exported policy against the PyTorch policy, on real observations from a store.

Both run the same observations (a batch of windows spread over the store, and the first of
them alone, which exercises the dynamic batch axis). Diffusion policies see the same noise: the
values a seeded torch generator draws in diffusers' order are handed to the host loop
(wam.runtime.ddpm). The error is measured per action dimension in units of the action scale
(the normaliser's half-range of that dimension in the training data); the export passes when
the largest is at most TOLERANCE.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch

from wam.config import Config
from wam.data.loader import spaced
from wam.data.sampler import EpisodeWindows
from wam.data.store import EpisodeStore
from wam.evaluate.offline import stack
from wam.policies.base import DDPM, OBS_KEYS, Policy
from wam.runtime.policy import ExportedPolicy

TOLERANCE = 1e-4  # largest |exported - torch| / action scale, per dimension
NOISE_SEED = 0


class ParityError(RuntimeError):
    """The exported graphs do not reproduce the PyTorch policy: nothing was written."""


@dataclass(frozen=True)
class Parity:
    max_error: float  # largest |exported - torch| / action scale over chunks, steps and dimensions
    max_abs_error: float  # the same in physical units
    tolerance: float
    observations: int
    passed: bool

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def store_observations(store: EpisodeStore, config: Config, n: int) -> dict[str, torch.Tensor]:
    """The observation keys of `n` windows evenly spaced over the store (batch first)."""
    windows = EpisodeWindows(store, config)
    batch = stack(windows, spaced(len(windows), n))
    return {k: batch[k] for k in OBS_KEYS}


def _noise(shape: tuple[int, ...], draws: int, seed: int) -> list[np.ndarray]:
    """What torch.randn(shape, generator=torch.Generator().manual_seed(seed)) gives, `draws` times."""
    g = torch.Generator().manual_seed(seed)
    return [torch.randn(shape, generator=g).numpy() for _ in range(draws)]


def torch_and_exported(
    policy: Policy, kind: str, exported: ExportedPolicy, obs: dict[str, torch.Tensor]
) -> tuple[np.ndarray, np.ndarray]:
    """((B, H, A) torch chunks, (B, H, A) exported chunks) for the same observations and noise."""
    numpy_obs = {k: v.numpy() for k, v in obs.items()}
    with torch.no_grad():
        if kind == DDPM:
            reference = policy.predict_action_chunk(obs, generator=torch.Generator().manual_seed(NOISE_SEED))  # type: ignore[call-arg]
            assert exported.schedule is not None  # every ddpm export has one
            draws = 1 + sum(step["noise_std"] > 0 for step in exported.schedule.steps)
            shape = (len(obs["proprio"]), *exported.manifest.chunk_shape)
            return reference.numpy(), exported.predict_action_chunk(numpy_obs, noise=_noise(shape, draws, NOISE_SEED))
        return policy.predict_action_chunk(obs).numpy(), exported.predict_action_chunk(numpy_obs)


def check_parity(policy: Policy, kind: str, exported: ExportedPolicy, obs: dict[str, torch.Tensor]) -> Parity:
    """Parity on the whole batch of `obs` and on its first observation alone."""
    scale = policy.normalizer.action_scale.numpy()  # type: ignore[union-attr]  # every family has a normaliser
    errors = []
    for batch in (obs, {k: v[:1] for k, v in obs.items()}):
        reference, chunk = torch_and_exported(policy, kind, exported, batch)
        errors.append(np.abs(chunk - reference))
    abs_error = max(float(e.max()) for e in errors)
    rel_error = max(float((e / scale).max()) for e in errors)
    return Parity(rel_error, abs_error, TOLERANCE, len(obs["proprio"]), bool(rel_error <= TOLERANCE))
