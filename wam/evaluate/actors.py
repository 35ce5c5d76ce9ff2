"""Trained policies as actor factories for the simulator ((env, seed) -> act_fn).

`LivePolicy` runs a policy object in this process (through `predict_chunks`, the PyTorch
inference call wam.deploy's PyTorch adapter shares); its act_fns join batches when episodes run
in lockstep (eval.batch, wam.sim.lockstep). `HeldTouch` wraps any factory so its
actors see both force fields held at the episode's first reading (the grasp at rest in free
air): the control that tells a policy's use of touch from the capacity its tactile branch adds.
`ShippedPolicy` carries only the config dict and the path of a weights file, so it pickles
small and travels to evaluation worker processes with every episode; each worker builds the
policy once and reloads weights only when `version` changes (a training trial ships new
weights at every evaluation, ~0.1 s to load instead of ~2-3 s to rebuild).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from wam.config import Config
from wam.configure import build_config
from wam.data.obs import env_obs_to_policy
from wam.policies import make_policy
from wam.sim.signals import PADS

_BUILT: dict[str, tuple[int, LivePolicy]] = {}  # per worker process: state path -> (version, actor)


class LivePolicy:
    """Runs `policy` in this process on its own device; resets it at every episode start. Its
    act_fns join batches (wam.sim.lockstep): one forward pass answers every running episode."""

    def __init__(self, policy: Any, config: Config):
        self.policy, self.config = policy, config

    def __call__(self, env: Any, seed: int) -> PolicyActor:
        self.policy.reset()
        return PolicyActor(self)

    def prepare(self, history: Mapping[str, np.ndarray]) -> dict[str, torch.Tensor]:
        """An observation history -> policy-input tensors with batch dim 1."""
        return env_obs_to_policy(history, self.config)

    def act_many(self, inputs: list[dict[str, torch.Tensor]]) -> np.ndarray:
        """(B, H, A) physical actions for B `prepare`d inputs, in one forward pass."""
        return predict_chunks(self.policy, {k: torch.cat([x[k] for x in inputs]) for k in inputs[0]})


class PolicyActor:
    """One episode's act_fn of a LivePolicy (wam.sim.lockstep.BatchedActFn): alone it is a
    batch of one; in lockstep its `prepare`d history joins the others' in `batch`."""

    def __init__(self, live: LivePolicy):
        self.prepare, self.batch = live.prepare, live.act_many

    def __call__(self, history: Mapping[str, np.ndarray]) -> np.ndarray:
        """(H, A) physical actions for the observation history."""
        return self.batch([self.prepare(history)])[0]


def predict_chunks(policy: Any, obs: Mapping[str, torch.Tensor]) -> np.ndarray:
    """(B, H, A) float32 physical actions of `policy` for policy-input tensors (batch first),
    run on the policy's device under inference_mode."""
    device = next(policy.parameters()).device
    with torch.inference_mode():
        chunk = policy.predict_action_chunk({k: v.to(device) for k, v in obs.items()})
    return chunk.float().cpu().numpy()


class HeldTouch:
    """An actor factory whose actors see the pads' fields frozen at the episode's first observation."""

    def __init__(self, factory: Any):
        self.factory = factory

    def __call__(self, env: Any, seed: int) -> Any:
        return _HeldTouchActor(self.factory(env, seed))


class _HeldTouchActor:
    """act_fn wrapper: the first history's force fields (every frame of it is the episode's
    first observation) replace the pads' fields of every later history. It joins the batches
    of the act_fn it wraps (wam.sim.lockstep), if that one does."""

    def __init__(self, act: Any):
        self.act = act
        self.batch = getattr(act, "batch", None)
        self.held: dict[str, np.ndarray] | None = None

    def held_view(self, history: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        if self.held is None:
            self.held = {pad: np.array(history[pad]) for pad in PADS}
        return {**history, **self.held}

    def prepare(self, history: Mapping[str, np.ndarray]) -> Any:
        return self.act.prepare(self.held_view(history))

    def __call__(self, history: Mapping[str, np.ndarray]) -> np.ndarray:
        return self.act(self.held_view(history))


class ShippedPolicy:
    """A policy as (config dict, weights file, version); see the module docstring."""

    def __init__(self, config: dict[str, Any], state_path: Path, version: int = 0):
        self.config, self.state_path, self.version = config, Path(state_path), int(version)

    @classmethod
    def save(cls, policy: Any, config: Config, path: Path, version: int = 0) -> ShippedPolicy:
        """Write `policy`'s weights to `path` (atomically) and return the factory for them."""
        tmp = path.with_name(path.name + ".tmp")
        torch.save({k: v.detach().cpu() for k, v in policy.inference_state_dict().items()}, tmp)
        tmp.replace(path)
        return cls(config.to_dict(), path, version)

    def __call__(self, env: Any, seed: int) -> Any:
        key = str(self.state_path)
        built = _BUILT.get(key)
        if built is None:
            config = build_config(self.config, f"<shipped policy {key}>")
            built = (-1, LivePolicy(make_policy(config).eval(), config))
        version, actor = built
        if version != self.version:
            actor.policy.load_inference_state_dict(torch.load(self.state_path, weights_only=True, mmap=True))
            _BUILT[key] = (self.version, actor)
        return actor(env, seed)
