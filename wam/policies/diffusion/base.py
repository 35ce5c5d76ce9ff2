"""What the DDPM-based policies (DP, DP-VT, Tactile-WAM) share: per-frame observation
encoders, the noise-prediction loss and the denoising loop (diffusers' DDPMScheduler).

Observation (wam.policies.base), T = horizon.obs frames: image (B, T, 3, S, S), tactile
(B, T, 3, 10, 14), proprio (B, T, P); a batch without the time axis is one frame (T = 1).
Encoders (GroupNorm instead of BatchNorm, from scratch): f_vis (B, T, F_vis), f_tac (B, T,
F_tac) when obs.tactile, proprio scaled to [-1, 1].

Training: a_0 = normalised chunk (B, H, A); k ~ U{0 .. diffusion.train_steps - 1}; noise
eps ~ N(0, I); a_k = scheduler.add_noise(a_0, eps, k); the denoiser predicts eps (or a_0 for
prediction_type "sample"); loss = mean squared error over non-padded steps.
Inference: a ~ N(0, I); diffusion.inference_steps DDPM steps, each calling the denoiser once;
clip_sample clips the predicted clean chunk to [-1, 1]; un-normalised to physical units.
`predict_action_chunk(obs, generator=...)` draws every random number from `generator`, so a
fixed generator gives a fixed chunk.
"""

from __future__ import annotations

from abc import abstractmethod

import torch

from wam.nn.encoders import build_tactile_encoder, build_visual_encoder
from wam.nn.normalizer import Normalizer
from wam.policies.base import Policy, masked_mean
from wam.policies.diffusion.config import ScheduledConfig


def make_scheduler(config: ScheduledConfig):
    """diffusers' DDPMScheduler from the `diffusion` section."""
    from diffusers.schedulers.scheduling_ddpm import DDPMScheduler  # heavy import: only when built

    d = config.diffusion
    return DDPMScheduler(
        num_train_timesteps=d.train_steps,
        beta_schedule=d.beta_schedule,
        prediction_type=d.prediction_type,
        clip_sample=d.clip_sample,
    )


def with_time_axis(x: torch.Tensor, step_dims: int) -> torch.Tensor:
    """(B, ...) one frame -> (B, 1, ...); (B, T, ...) unchanged."""
    return x.unsqueeze(1) if x.dim() == step_dims + 1 else x


def masked_mse(pred: torch.Tensor, target: torch.Tensor, is_pad: torch.Tensor | None) -> torch.Tensor:
    """Mean squared error over (B, H, A), skipping steps where is_pad (B, H) is True."""
    return masked_mean((pred - target) ** 2, is_pad)


class DiffusionBase(Policy):
    """Encoders, loss and sampling loop; subclasses build `denoise` and its context."""

    config: ScheduledConfig

    def __init__(self, config: ScheduledConfig):
        super().__init__(config)
        m, A, P = config.model, config.action.dim, config.obs.proprio_dim
        self.normalizer = Normalizer(A, P, tactile_floor=config.obs.tactile_floor_n)
        self.visual = build_visual_encoder(m.visual_encoder, m.visual_pretrained, norm="group")
        self.tactile = build_tactile_encoder(m.tactile_encoder, norm="group") if config.obs.tactile else None
        self.scheduler = make_scheduler(config)

    # -- observation --------------------------------------------------------------------
    def frame_features(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """{"vis": (B, T, F_vis), "proprio": (B, T, P), "tac": (B, T, F_tac) if obs.tactile}."""
        image = with_time_axis(obs["image"], 3)
        b, t = image.shape[:2]
        assert t == self.config.horizon.obs, f"expected horizon.obs={self.config.horizon.obs} frames, got {t}"
        out = {
            "vis": self.visual(image.flatten(0, 1)).view(b, t, -1),
            "proprio": self.normalizer.normalize_proprio(with_time_axis(obs["proprio"], 1)),
        }
        if self.tactile is not None:
            tactile = self.normalizer.normalize_tactile(with_time_axis(obs["tactile"], 3).flatten(0, 1))
            out["tac"] = self.tactile(tactile).view(b, t, -1)
        return out

    @abstractmethod
    def context(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Whatever `denoise` needs from the observation, computed once per chunk."""

    @abstractmethod
    def denoise(self, noisy: torch.Tensor, step: torch.Tensor, context: dict[str, torch.Tensor]) -> torch.Tensor:
        """(B, H, A) noisy normalised chunk, (B,) diffusion steps -> (B, H, A) prediction."""

    # -- training -----------------------------------------------------------------------
    def noised(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(a_k (B, H, A), k (B,), what the denoiser must predict (B, H, A)) for a training batch."""
        clean = self.normalizer.normalize_action(batch["action"])
        noise = torch.randn_like(clean)
        steps = torch.randint(0, self.scheduler.config.num_train_timesteps, (len(clean),), device=clean.device)
        target = noise if self.scheduler.config.prediction_type == "epsilon" else clean
        return self.scheduler.add_noise(clean, noise, steps), steps, target

    def noise_loss(self, batch: dict[str, torch.Tensor], context: dict[str, torch.Tensor]) -> torch.Tensor:
        """The denoising loss of one random diffusion step per sample (module docstring)."""
        noisy, steps, target = self.noised(batch)
        return masked_mse(self.denoise(noisy, steps, context), target, batch.get("action_is_pad"))

    # -- inference ----------------------------------------------------------------------
    @torch.no_grad()
    def predict_action_chunk(
        self, obs: dict[str, torch.Tensor], generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """(B, H, A) physical actions after diffusion.inference_steps denoising steps."""
        context = self.context(obs)
        b, device = len(obs["proprio"]), obs["proprio"].device
        shape = (b, self.config.horizon.action, self.config.action.dim)
        chunk = torch.randn(shape, generator=generator, device=device)
        self.scheduler.set_timesteps(self.config.diffusion.inference_steps, device=device)
        for step in self.scheduler.timesteps:
            prediction = self.denoise(chunk, step.expand(b), context)
            chunk = self.scheduler.step(prediction, step, chunk, generator=generator).prev_sample
        return self.normalizer.unnormalize_action(chunk)

    def set_normalizer(self, stats: dict[str, dict[str, torch.Tensor]]) -> None:
        self.normalizer.load_stats(stats)


def flat_condition(features: dict[str, torch.Tensor]) -> torch.Tensor:
    """Per-frame features {"vis", "tac"?, "proprio"} -> (B, T * F) global condition (frames in order)."""
    parts = [features["vis"]] + ([features["tac"]] if "tac" in features else []) + [features["proprio"]]
    return torch.cat(parts, dim=-1).flatten(1)
