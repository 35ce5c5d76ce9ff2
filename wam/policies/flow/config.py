"""Config sections and rules of the flow family (Agile-WAM; VITA and VITA-VT are its presets).

Sections: `predict` (which future latent segments are in the flow target), `loss` (the λ
weights) and `model` (sizes and the decisions the paper leaves open; docs/design.md, "Model,
flow family"). Where the Agile-WAM paper is silent the `paper` sizes follow VITA's published
configuration (512-d action latent, a 3-layer Conv1d action encoder with kernel 5 and
stride 2, a 4-layer MLP decoder of width 512, a velocity net of 4 adaLN blocks of width 512
and ratio 4); the future latent sizes are ours.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, model_validator

from wam.config import SMALL_ENCODERS, Config, EncoderConfig, Section, rule_violation


class PredictConfig(Section):
    vis: bool = True  # the flow target carries a future visual latent segment
    tac: bool = True  # the flow target carries a future tactile latent segment


class FlowLossConfig(Section):
    """The λ weights. A weight of 0 skips computing that term (it is logged as 0)."""

    fm: float = Field(1.0, ge=0)
    ae: float = Field(0.5, ge=0)
    act: float = Field(0.5, ge=0)
    vis: float = Field(1.0, ge=0)
    tac: float = Field(1.0, ge=0)
    consistency: float = Field(0.0, ge=0)  # VITA's ||z_hat_a - sg(E_a(a))||^2 (VITA uses 1.0)


LOSS_NAMES = tuple(FlowLossConfig.model_fields)


class FlowModelConfig(EncoderConfig):
    action_latent_dim: int = Field(512, gt=0)  # dim(z_a)
    vis_latent_dim: int = Field(256, gt=0)  # dim(z_vis)
    tac_latent_dim: int = Field(128, gt=0)  # dim(z_tac)
    velocity_width: int = Field(512, gt=0)
    velocity_hidden: int = Field(2048, gt=0)
    velocity_blocks: int = Field(4, ge=1)
    flow_steps: int = Field(6, ge=1)  # explicit Euler steps at training unroll and inference
    target_encoder: Literal["ema", "stop_grad"] = "ema"  # how future targets are encoded
    target_ema_decay: float = Field(0.995, ge=0, lt=1)
    target_norm: Literal["batch", "layer"] = "batch"  # how target latents are standardised (wam.nn.targets)
    unsupervised_future: Literal["zeros", "future"] = "zeros"  # predict.* on, λ = 0
    pairing: Literal["linear", "minibatch_ot"] = "linear"
    detach_action_target: bool = True  # FM target z_a = sg(E_a(a)); only L_AE trains E_a
    action_ae_hidden: int = Field(512, gt=0)  # width of the action encoder and decoder
    action_encoder_layers: int = Field(3, ge=1)  # Conv1d layers of E_a
    action_encoder_kernel: int = Field(5, ge=1)
    action_encoder_stride: int = Field(2, ge=1)
    action_decoder_layers: int = Field(4, ge=2)  # Linear layers of D_a
    # the action autoencoder's learning rate as a multiple of train.lr (same warm-up and decay):
    # at a laptop budget (2,000 steps) it otherwise stays near the best constant chunk
    action_ae_lr_scale: float = Field(1.0, gt=0)
    parallel_encoders: bool = False  # run visual and tactile encoders in two threads


class FlowConfig(Config):
    predict: PredictConfig = PredictConfig()
    loss: FlowLossConfig = FlowLossConfig()
    model: FlowModelConfig = FlowModelConfig()

    @model_validator(mode="after")
    def _rules(self) -> FlowConfig:
        who = f"(flow family, policy {self.policy.name})"
        if self.horizon.obs != 1:
            raise rule_violation(
                "horizon.obs",
                f"the flow policies read one observation frame: it must be 1, got {self.horizon.obs} {who}",
            )
        if self.predict.tac and not self.obs.tactile:
            raise rule_violation(
                "predict.tac",
                f"predict.tac=true needs obs.tactile=true (the tactile target encoder copies the input encoder) {who}",
            )
        for seg in ("vis", "tac"):
            weight = getattr(self.loss, seg)
            if weight > 0 and not getattr(self.predict, seg):
                raise rule_violation(
                    f"loss.{seg}", f"loss.{seg}={weight} needs predict.{seg}=true (or set loss.{seg}=0) {who}"
                )
        if not any(getattr(self.loss, n) > 0 for n in LOSS_NAMES):
            raise rule_violation(
                "loss", f"every loss weight is 0 (loss.{', loss.'.join(LOSS_NAMES)}); nothing would be trained {who}"
            )
        return self


NO_PREDICTION = {"predict.vis": False, "predict.tac": False, "loss.vis": 0.0, "loss.tac": 0.0}

POLICIES = {
    "agile_wam": {},
    "vita_vt": dict(NO_PREDICTION),
    "vita": {"obs.tactile": False, **NO_PREDICTION},
}

CPU_SMALL = {  # laptop widths, paper encoders (ResNet-18)
    "model.velocity_width": 256,
    "model.velocity_hidden": 1024,
    "model.action_latent_dim": 64,
    "model.vis_latent_dim": 32,
    "model.tac_latent_dim": 16,
    "model.action_ae_hidden": 128,
}

PRESETS: dict[str, dict[str, Any]] = {
    "cpu_study": {**CPU_SMALL, **SMALL_ENCODERS},  # the laptop study
    "tiny": {  # smoke tests: builds and runs in well under a second on one core
        **SMALL_ENCODERS,
        "model.velocity_width": 64,
        "model.velocity_hidden": 128,
        "model.velocity_blocks": 2,
        "model.action_latent_dim": 16,
        "model.vis_latent_dim": 8,
        "model.tac_latent_dim": 8,
        "model.action_ae_hidden": 32,
        "model.action_decoder_layers": 2,
    },
    "cpu_small": CPU_SMALL,
}
