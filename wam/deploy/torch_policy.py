"""A checkpoint's PyTorch policy as a chunk policy: numpy observations in policy units -> a
torch batch of 1 -> an (H, A) numpy chunk, checked exactly as the exported runtime checks its
input (wam.runtime.observation), so both kinds of target fail alike on a bad observation."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch

from wam.evaluate.actors import predict_chunks
from wam.policies.base import Policy
from wam.runtime.manifest import ObservationSpec
from wam.runtime.observation import batched_observation
from wam.shapes import OBSERVATION_UNITS


def observation_specs(policy: Policy) -> tuple[ObservationSpec, ...]:
    """The inputs `policy` reads as an export's manifest lists them: one sample, float32, with
    a leading time axis (T, ...) when horizon.obs = T > 1."""
    config = policy.config
    size, frames = config.obs.image_size, (config.horizon.obs,) if config.horizon.obs > 1 else ()
    step = {"image": (3, size, size), "tactile": tuple(config.obs.tactile_shape), "proprio": (config.obs.proprio_dim,)}
    return tuple(
        ObservationSpec(key, (*frames, *step[key]), "float32", OBSERVATION_UNITS[key])
        for key in policy.observation_keys()
    )


class TorchChunkPolicy:
    """predict_action_chunk(obs) -> (H, A) (or (B, H, A) for a batch) of a PyTorch policy, on
    its device; `source` names it in errors. The policy is put in eval mode."""

    def __init__(self, policy: Policy, source: str):
        self.policy, self.source = policy.eval(), source
        self.observations = observation_specs(policy)

    def reset(self) -> None:
        """The policy's per-episode state (Policy.reset)."""
        self.policy.reset()

    def predict_action_chunk(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        inputs, batched = batched_observation(obs, self.observations, self.source)
        chunks = predict_chunks(self.policy, {k: torch.from_numpy(v) for k, v in inputs.items()})
        return chunks if batched else chunks[0]
