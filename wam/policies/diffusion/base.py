"""What the DDPM-based policies (DP, DP-VT, Tactile-WAM) share: per-frame observation
encoders, the noise-prediction loss and the denoising loop (diffusers' DDPMScheduler).

Observation (wam.policies.base), T = horizon.obs frames: image (B, T, 3, S, S), tactile
(B, T, C, h, w) (obs.tactile_input_shape), proprio (B, T, P); a batch without the time axis is one frame (T = 1).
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
from wam.policies.base import DDPM, Graph, InferenceGraphs, Policy, masked_mean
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
        self.normalizer = Normalizer(
            A, P, config.obs.tactile_input_shape[0], config.obs.tactile_floor_n, config.action.normalization
        )
        self.visual = build_visual_encoder(m.visual_encoder, m.visual_pretrained, norm="group")
        shape = config.obs.tactile_input_shape
        self.tactile = build_tactile_encoder(m.tactile_encoder, shape, norm="group") if config.obs.tactile else None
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
        """Whatever `denoise` needs from the observation, computed once per chunk: batch-first tensors."""

    def initial_state(self, context: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """What one denoising iteration hands to the next (batch-first tensors), before the first."""
        return {}

    @abstractmethod
    def denoise(
        self, noisy: torch.Tensor, step: torch.Tensor, context: dict[str, torch.Tensor], state: dict[str, torch.Tensor]
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """(B, H, A) noisy normalised chunk, (B,) int diffusion steps, the chunk's context and the
        previous iteration's state -> ((B, H, A) prediction, the state for the next iteration)."""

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
        prediction, _ = self.denoise(noisy, steps, context, self.initial_state(context))
        return masked_mse(prediction, target, batch.get("action_is_pad"))

    # -- inference ----------------------------------------------------------------------
    @torch.no_grad()
    def predict_action_chunk(
        self, obs: dict[str, torch.Tensor], generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """(B, H, A) physical actions after diffusion.inference_steps denoising steps."""
        context = self.context(obs)
        state = self.initial_state(context)
        b, device = len(obs["proprio"]), obs["proprio"].device
        shape = (b, self.config.horizon.action, self.config.action.dim)
        chunk = torch.randn(shape, generator=generator, device=device)
        self.scheduler.set_timesteps(self.config.diffusion.inference_steps, device=device)
        for step in self.scheduler.timesteps:
            prediction, state = self.denoise(chunk, step.expand(b), context, state)
            chunk = self.scheduler.step(prediction, step, chunk, generator=generator).prev_sample
        return self.normalizer.unnormalize_action(chunk)

    def set_normalizer(self, stats: dict[str, dict[str, torch.Tensor]]) -> None:
        self.normalizer.load_stats(stats)

    # -- export -------------------------------------------------------------------------
    def inference_graphs(self, obs: dict[str, torch.Tensor]) -> InferenceGraphs:
        """The encoder (observation -> context + initial loop state) and one denoiser call as
        graphs; the DDPM loop runs on the host (wam.policies.base.InferenceGraphs, DDPM)."""
        inputs = {k: obs[k] for k in self.observation_keys()}

        def encode(o: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
            context = self.context(o)
            return {**context, **self.initial_state(context)}

        with torch.no_grad():
            context = self.context(inputs)
            state = self.initial_state(context)
        b, H, A = len(inputs["proprio"]), self.config.horizon.action, self.config.action.dim
        step_inputs = {
            "sample": torch.zeros(b, H, A, device=inputs["proprio"].device),
            "timestep": torch.zeros(b, dtype=torch.long, device=inputs["proprio"].device),
            **context,
            **state,
        }

        def denoise(d: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
            prediction, after = self.denoise(
                d["sample"], d["timestep"], {k: d[k] for k in context}, {k: d[k] for k in state}
            )
            return {"prediction": prediction, **{f"next_{k}": v for k, v in after.items()}}

        graphs = {"encoder": Graph.of(self, encode, inputs), "denoiser": Graph.of(self, denoise, step_inputs)}
        return InferenceGraphs(DDPM, graphs, tuple(context), tuple(state), host=self.sampling_schedule())

    def sampling_schedule(self) -> dict[str, object]:
        """The host's DDPM loop as numbers (JSON-able), from diffusers' scheduler itself:

            x0     = x0_from_sample * sample + x0_from_prediction * prediction   (then clipped
                     to [-clip, clip] when clip is not None)
            sample = mean_from_x0 * x0 + mean_from_sample * sample + noise_std * eps,
                     eps ~ N(0, I) drawn only where noise_std > 0 (diffusers draws none at t = 0)

        per inference step, in order; the chunk starts as N(0, I) of shape (B, H, A) and ends
        un-normalised by action_center + action_scale * sample (physical units)."""
        sched = self.scheduler
        if sched.config.variance_type != "fixed_small" or sched.config.thresholding:
            raise ValueError(
                f"the host DDPM loop implements variance_type 'fixed_small' without thresholding, "
                f"the scheduler has {sched.config.variance_type!r} (thresholding={sched.config.thresholding})"
            )
        sched.set_timesteps(self.config.diffusion.inference_steps)
        kind = sched.config.prediction_type
        steps = []
        for t in sched.timesteps:
            prev = int(sched.previous_timestep(t))
            ab = sched.alphas_cumprod[t]  # float32, as diffusers computes
            ab_prev = sched.alphas_cumprod[prev] if prev >= 0 else sched.one
            alpha, beta = ab / ab_prev, 1 - ab / ab_prev
            from_sample, from_prediction = {
                "epsilon": (1 / ab**0.5, -((1 - ab) ** 0.5) / ab**0.5),
                "sample": (torch.zeros(()), torch.ones(())),
                "v_prediction": (ab**0.5, -((1 - ab) ** 0.5)),
            }[kind]
            variance = torch.clamp((1 - ab_prev) / (1 - ab) * beta, min=1e-20)
            steps.append(
                {
                    "timestep": int(t),
                    "x0_from_sample": float(from_sample),
                    "x0_from_prediction": float(from_prediction),
                    "mean_from_x0": float(ab_prev**0.5 * beta / (1 - ab)),
                    "mean_from_sample": float(alpha**0.5 * (1 - ab_prev) / (1 - ab)),
                    "noise_std": float(variance**0.5) if int(t) > 0 else 0.0,
                }
            )
        return {
            "steps": steps,
            "clip": float(sched.config.clip_sample_range) if sched.config.clip_sample else None,
            "action_center": self.normalizer.action_center.tolist(),
            "action_scale": self.normalizer.action_scale.tolist(),
        }


def flat_condition(features: dict[str, torch.Tensor]) -> torch.Tensor:
    """Per-frame features {"vis", "tac"?, "proprio"} -> (B, T * F) global condition (frames in order)."""
    parts = [features["vis"]] + ([features["tac"]] if "tac" in features else []) + [features["proprio"]]
    return torch.cat(parts, dim=-1).flatten(1)
