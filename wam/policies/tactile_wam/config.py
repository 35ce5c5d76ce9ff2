"""Config sections and rules of the tactile_wam family (Tactile Asymmetric Attention, TAAM).

A transformer denoiser in the diffusion family's recipe (`diffusion`: the same DDPM
schedule as DP) over a joint sequence of visual, tactile and action tokens; see
wam.policies.tactile_wam.model for which parts are published and which are our choices.
Touch-aware bias on action-query -> tactile-key logits:

    b = clip(alpha * clip01(tanh(ReLU(||dc|| - theta) / temperature)), 0, b_max)
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, model_validator

from wam.config import SMALL_ENCODERS, Config, EncoderConfig, Section, rule_violation
from wam.policies.diffusion.config import DiffusionSchedule, check_schedule


class TaamModelConfig(EncoderConfig):
    d_model: int = Field(512, ge=8)
    heads: int = Field(8, ge=1)
    layers: int = Field(6, ge=1)
    ff_ratio: int = Field(4, ge=1)
    vis_queries: int = Field(4, ge=1)  # future-visual query tokens (their outputs predict z_vis)
    vis_latent_dim: int = Field(128, gt=0)  # dim of the future visual latent target
    target_ema_decay: float = Field(0.995, ge=0, lt=1)  # EMA target encoder of the future frame
    target_norm: Literal["batch", "layer"] = "batch"  # as the flow family's model.target_norm
    bias_alpha: float = Field(2.0, ge=0)  # the touch-aware bias: alpha, theta, temperature, b_max
    bias_theta: float = Field(0.1, ge=0)
    bias_temperature: float = Field(0.5, gt=0)
    bias_max: float = Field(2.0, ge=0)


class TaamLossConfig(Section):
    diffusion: float = Field(1.0, gt=0)  # MSE of the predicted noise on the action chunk
    vis: float = Field(1.0, ge=0)  # MSE of the predicted future visual latent (0: no visual queries trained)
    touch: float = Field(1.0, ge=0)  # MSE of the predicted touch summary at t + horizon.tac


class TaamConfig(Config):
    model: TaamModelConfig = TaamModelConfig()
    diffusion: DiffusionSchedule = DiffusionSchedule()
    loss: TaamLossConfig = TaamLossConfig()

    @model_validator(mode="after")
    def _rules(self) -> TaamConfig:
        check_schedule(self)
        if self.model.d_model % self.model.heads:
            raise rule_violation(
                "model.d_model", f"{self.model.d_model} must be divisible by model.heads ({self.model.heads})"
            )
        return self


POLICIES = {"tactile_wam": {"obs.tactile": True}}
DEFAULTS = {"horizon.obs": 2}  # as the tactile diffusion policy it is built into

CPU_SMALL = {"model.d_model": 128, "model.heads": 4, "model.layers": 3, "model.vis_latent_dim": 32}

PRESETS: dict[str, dict[str, Any]] = {
    "cpu_study": {**CPU_SMALL, **SMALL_ENCODERS},  # the laptop study
    "tiny": {
        **SMALL_ENCODERS,
        "model.d_model": 32,
        "model.heads": 2,
        "model.layers": 2,
        "model.vis_queries": 2,
        "model.vis_latent_dim": 8,
        "diffusion.train_steps": 10,
        "diffusion.inference_steps": 10,
    },
    "cpu_small": CPU_SMALL,
}
