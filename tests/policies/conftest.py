"""Tiny configs and batches for fast policy tests (32 px images, narrow nets)."""

from __future__ import annotations

import torch

from tests.tiny import TINY_MODEL
from wam.config import Config
from wam.configure import load_config

TINY = ("obs.image_size=32", *TINY_MODEL)


def tiny_config(name: str = "agile_wam", *overrides: str) -> Config:
    return load_config("cpu_small", (f"policy.name={name}", *TINY, *overrides))


def built_policy(name: str, *overrides: str):
    """(tiny policy `name` with normaliser stats of its batch, that batch); seeded, train mode."""
    from wam.policies import make_policy

    torch.manual_seed(0)
    config = tiny_config(name, *overrides)
    policy = make_policy(config)
    batch = make_batch(config)
    policy.set_normalizer(stats_for(batch))
    return policy, batch


def observation(batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The observation keys of a training batch."""
    return {k: batch[k] for k in ("image", "tactile", "proprio")}


def make_batch(config: Config, batch: int = 4, seed: int = 0) -> dict[str, torch.Tensor]:
    """A random training batch in physical units with every key of wam.policies.base."""
    g = torch.Generator().manual_seed(seed)
    S, H, A, P = config.obs.image_size, config.horizon.action, config.action.dim, config.obs.proprio_dim
    is_pad = torch.zeros(batch, H, dtype=torch.bool)
    is_pad[0, -3:] = True
    T = config.horizon.obs
    frames = (T,) if T > 1 else ()  # observation keys gain a time axis with horizon.obs > 1
    touch = config.obs.tactile_input_shape
    return {
        "image": torch.rand(batch, *frames, 3, S, S, generator=g),
        "tactile": torch.randn(batch, *frames, *touch, generator=g) * 2.0,
        "proprio": torch.randn(batch, *frames, P, generator=g),
        "action": torch.randn(batch, H, A, generator=g) * 0.02,
        "action_is_pad": is_pad,
        "future_image": torch.rand(batch, 3, S, S, generator=g),
        "future_tactile": torch.randn(batch, *touch, generator=g) * 2.0,
    }


def stats_for(batch: dict[str, torch.Tensor]) -> dict[str, dict[str, torch.Tensor]]:
    """Normalizer stats (wam.nn.normalizer format) computed from a batch."""
    return {
        "action": {"min": batch["action"].amin(dim=(0, 1)), "max": batch["action"].amax(dim=(0, 1))},
        "proprio": {"min": batch["proprio"].flatten(0, -2).amin(0), "max": batch["proprio"].flatten(0, -2).amax(0)},
        "tactile": {
            "mean": batch["future_tactile"].mean(dim=(0, 2, 3)),
            "std": batch["future_tactile"].std(dim=(0, 2, 3)),
        },
    }


class CallCounter:
    """Counts forward calls of a module (a forward hook); `.remove()` detaches it."""

    def __init__(self, module: torch.nn.Module):
        self.calls = 0
        self._handle = module.register_forward_hook(self._hook)

    def _hook(self, module, args, output):
        self.calls += 1

    def remove(self) -> None:
        self._handle.remove()
