"""Config sections and rules of the diffusion family: Diffusion Policy (DP) and DP-VT.

The Diffusion Policy / ManiFeel recipe: a 1-D conditional U-Net over the action chunk, FiLM
conditioning (per-channel scale and bias) on the features of `horizon.obs` observation
frames plus a sinusoidal diffusion-step embedding; ResNet-18 encoders with BatchNorm
replaced by GroupNorm, from scratch; DDPM with 100 training and 100 inference steps,
squared-cosine betas, epsilon prediction, clipped samples. `diffusion` holds the scheduler
settings (diffusers' DDPMScheduler) and is shared with the tactile_wam family.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Literal, TypeAlias

from pydantic import Field, model_validator

from wam.config import SMALL_ENCODERS, Config, EncoderConfig, Section, rule_violation

if TYPE_CHECKING:
    from wam.policies.tactile_wam.config import TaamConfig

# The configs of the families that share this DDPM schedule (`diffusion`) and a `model` section.
ScheduledConfig: TypeAlias = "DiffusionConfig | TaamConfig"


class DiffusionSchedule(Section):
    train_steps: int = Field(100, ge=1)  # DDPM noise levels (num_train_timesteps)
    inference_steps: int = Field(100, ge=1)  # denoising steps at inference
    beta_schedule: Literal["squaredcos_cap_v2", "linear", "scaled_linear"] = "squaredcos_cap_v2"
    prediction_type: Literal["epsilon", "sample"] = "epsilon"
    clip_sample: bool = True  # clip the predicted clean chunk to [-1, 1] (normalised units)


class DiffusionLossConfig(Section):
    diffusion: float = Field(1.0, gt=0)  # MSE of the predicted noise (or sample)


class UNetConfig(EncoderConfig):
    """DP's denoiser; the encoders use GroupNorm instead of BatchNorm."""

    down_dims: tuple[int, ...] = Field((512, 1024, 2048), min_length=1)
    kernel_size: int = Field(5, ge=1)
    n_groups: int = Field(8, ge=1)
    step_embed_dim: int = Field(128, ge=2)


def check_schedule(config: ScheduledConfig) -> None:
    """Rules every diffusion-scheduled family shares."""
    d = config.diffusion
    if d.inference_steps > d.train_steps:
        raise rule_violation(
            "diffusion.inference_steps",
            f"{d.inference_steps} inference steps, but the schedule "
            f"has diffusion.train_steps={d.train_steps} noise levels; it must be <= that",
        )
    if d.clip_sample and config.action.normalization == "mean_std":
        raise rule_violation(
            "action.normalization",
            "mean_std with diffusion.clip_sample=true would clip every predicted chunk to one "
            "standard deviation of the demonstrations' actions; set diffusion.clip_sample=false "
            "(or keep min_max, whose [-1, 1] is the demonstrations' range)",
        )
    if config.model.visual_pretrained is not None:
        raise rule_violation(
            "model.visual_pretrained",
            f"cannot be used with {config.policy.name}: its ResNet-18 "
            "uses GroupNorm and trains from scratch (as Diffusion Policy does), while ImageNet "
            "weights carry BatchNorm statistics",
        )


class DiffusionConfig(Config):
    model: UNetConfig = UNetConfig()
    diffusion: DiffusionSchedule = DiffusionSchedule()
    loss: DiffusionLossConfig = DiffusionLossConfig()

    @model_validator(mode="after")
    def _rules(self) -> DiffusionConfig:
        check_schedule(self)
        levels = len(self.model.down_dims) - 1
        if self.horizon.action % 2**levels:
            raise rule_violation(
                "horizon.action",
                f"{self.horizon.action} is not divisible by 2 ** {levels}: the "
                f"U-Net halves the chunk {levels} times (model.down_dims has {levels + 1} levels)",
            )
        for dim in self.model.down_dims:
            if dim % self.model.n_groups:
                raise rule_violation(
                    "model.down_dims", f"{dim} is not divisible by model.n_groups={self.model.n_groups} (GroupNorm)"
                )
        return self


POLICIES = {"dp_vt": {"obs.tactile": True}, "dp": {"obs.tactile": False}}
DEFAULTS = {"horizon.obs": 2}  # n_obs_steps of Diffusion Policy / ManiFeel

CPU_SMALL = {"model.down_dims": [64, 128, 256], "model.step_embed_dim": 64}  # laptop U-Net widths

PRESETS: dict[str, dict[str, Any]] = {
    "cpu_study": {**CPU_SMALL, **SMALL_ENCODERS},  # the laptop study
    "tiny": {
        **SMALL_ENCODERS,
        "model.down_dims": [16, 32],
        "model.step_embed_dim": 16,
        "diffusion.train_steps": 10,
        "diffusion.inference_steps": 10,
    },
    "cpu_small": CPU_SMALL,
}
