"""A checkpoint's PyTorch policy as a chunk policy: numpy observations in policy units -> a
torch batch of 1 -> an (H, A) numpy chunk, checked exactly as the exported runtime checks its
input (wam.runtime.observation), so both kinds of target fail alike on a bad observation."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch

from wam.evaluate.actors import predict_chunks
from wam.export.manifest import observation_specs
from wam.policies.base import Policy
from wam.runtime.observation import batched_observation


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
