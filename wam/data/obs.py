"""Raw (env or store) observations -> the policy's observation tensors.

One conversion for training and evaluation, so both see identical observation handling:
    image    uint8 (..., 3, H, W)        -> float32 in [0, 1], (..., 3, S, S), S = obs.image_size:
                                            a store of another size is converted by
                                            obs.image_fit (resize: the whole frame, bilinear
                                            with antialiasing; center_crop: the central square,
                                            then resized; exact: never reached, the store check
                                            refuses it)
    tactile  tactile_<pad> per pad of    -> float32 (..., C, h, w) = obs.tactile_input_shape, newtons:
             obs.tactile_pads               one pad's field, or both stacked on the channel axis
    proprio  (..., P)                    -> float32
With horizon.obs = T > 1 every key carries a time axis (T, ...) before the step shape;
frames before the episode start repeat the first frame (see ObsHistory and the sampler).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping

import numpy as np
import torch

from wam.config import Config


def tactile_keys(config: Config) -> tuple[str, ...]:
    """The store/env keys that feed the policy's `tactile` input, in channel order."""
    return tuple(f"tactile_{pad}" for pad in config.obs.tactile_pads)


def policy_tactile(raw: Mapping[str, np.ndarray], config: Config) -> torch.Tensor:
    """float32 (..., C, h, w) per pad of `raw` -> the policy's (..., n_pads * C, h, w)."""
    fields = [np.asarray(raw[key], dtype=np.float32) for key in tactile_keys(config)]
    return torch.as_tensor(fields[0] if len(fields) == 1 else np.concatenate(fields, axis=-3))


def image_to_float(image: np.ndarray | torch.Tensor) -> torch.Tensor:
    """uint8 (..., 3, S, S) -> float32 in [0, 1]."""
    image = torch.as_tensor(image)
    if image.dtype != torch.uint8:
        raise ValueError(f"image: expected uint8 pixels, got {image.dtype}")
    return image.to(torch.float32) / 255.0


def fit_image(image: torch.Tensor, size: int, fit: str) -> torch.Tensor:
    """(..., 3, H, W) float -> (..., 3, size, size) by `fit` (module docstring); unchanged when square of `size`."""
    h, w = image.shape[-2:]
    if (h, w) == (size, size):
        return image
    if fit == "center_crop":
        side = min(h, w)
        top, left = (h - side) // 2, (w - side) // 2
        image = image[..., top : top + side, left : left + side]
    elif fit != "resize":
        raise ValueError(f"image of {h}x{w} px, obs.image_size={size} and obs.image_fit={fit!r}: nothing converts it")
    flat = image.reshape(-1, 3, *image.shape[-2:])
    resized = torch.nn.functional.interpolate(
        flat, size=(size, size), mode="bilinear", antialias=True, align_corners=False
    )
    return resized.reshape(*image.shape[:-3], 3, size, size).clamp(0.0, 1.0)


def policy_image(image: np.ndarray | torch.Tensor, config: Config) -> torch.Tensor:
    """uint8 (..., 3, H, W) -> the policy's float32 (..., 3, S, S) in [0, 1]."""
    return fit_image(image_to_float(image), config.obs.image_size, config.obs.image_fit)


def raw_to_policy(raw: Mapping[str, np.ndarray], config: Config) -> dict[str, torch.Tensor]:
    """Unbatched conversion: {image, tactile_left/right, proprio} -> {image, tactile, proprio}.

    Leading axes (none, or a time axis) are kept as they are.
    """
    missing = [k for k in ("image", *tactile_keys(config), "proprio") if k not in raw]
    if missing:
        raise ValueError(f"observation lacks {missing} (has {sorted(raw)})")
    return {
        "image": policy_image(raw["image"], config),
        "tactile": policy_tactile(raw, config),
        "proprio": torch.as_tensor(np.asarray(raw["proprio"], dtype=np.float32)),
    }


def env_obs_to_policy(obs_np: Mapping[str, np.ndarray], config: Config) -> dict[str, torch.Tensor]:
    """One env observation (or a stacked history) -> policy input with batch dim 1.

    horizon.obs = 1: obs_np["image"] is (3, S, S); the result's image is (1, 3, S, S).
    horizon.obs = T > 1: obs_np values carry a time axis (T, ...) (use ObsHistory to build
    it from single env steps); the result's image is (1, T, 3, S, S).
    """
    n_obs = config.horizon.obs
    image_ndim = np.ndim(obs_np.get("image"))
    expected_ndim = 3 if n_obs == 1 else 4
    if image_ndim != expected_ndim:
        raise ValueError(
            f"env_obs_to_policy: horizon.obs={n_obs} needs an image with {expected_ndim} axes, "
            f"got {image_ndim}" + ("; stack steps with wam.data.obs.ObsHistory" if n_obs > 1 else "")
        )
    if n_obs > 1 and len(obs_np["image"]) != n_obs:
        raise ValueError(f"env_obs_to_policy: history of {len(obs_np['image'])} frames, horizon.obs={n_obs}")
    return {k: v.unsqueeze(0) for k, v in raw_to_policy(obs_np, config).items()}


class ObsHistory:
    """The last horizon.obs env observations, padded at the episode start by repetition.

    `reset()` at each new episode, then `push(obs)` every step -> policy input (batch 1),
    matching what the sampler feeds in training.
    """

    def __init__(self, config: Config):
        self.config = config
        self._frames: deque[Mapping[str, np.ndarray]] = deque(maxlen=config.horizon.obs)

    def reset(self) -> None:
        self._frames.clear()

    def push(self, obs_np: Mapping[str, np.ndarray]) -> dict[str, torch.Tensor]:
        """Add one env observation (unbatched) -> policy input of the last horizon.obs steps (batch 1)."""
        if not self._frames:
            self._frames.extend([obs_np] * self.config.horizon.obs)
        else:
            self._frames.append(obs_np)
        if self.config.horizon.obs == 1:
            return env_obs_to_policy(obs_np, self.config)
        stacked = {k: np.stack([f[k] for f in self._frames]) for k in obs_np}
        return env_obs_to_policy(stacked, self.config)
