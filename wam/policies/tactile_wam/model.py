"""Tactile-WAM, reproduced as the Agile-WAM paper did: its Tactile Asymmetric Attention (TAAM,
wam.nn.taam) inside the tactile diffusion policy (DDPM over the action chunk, the encoders,
loss and sampling loop of wam.policies.diffusion.base).

Published (Tactile-WAM's description of TAAM):
- a joint sequence of visual(-future), tactile and action tokens;
- visual queries cannot attend to tactile keys, action and tactile queries can;
- a touch-aware bias on action-query -> tactile-key logits,
  b = clip(alpha * clip01(tanh(ReLU(|dc| - theta) / T)), 0, b_max), where dc is the change of
  a touch-state summary: ground truth in training, the previous step's prediction at
  inference, none at the first step.

Our choices (the paper is silent; keys in wam.policies.tactile_wam.config):
- tokens: per observation frame one visual token (visual features + proprio) and one tactile
  token; `model.vis_queries` future-visual query tokens, whose pooled output predicts the
  latent of the frame at t + horizon.vis (an EMA target encoder as Agile-WAM's, loss.vis);
  one touch query token, whose output predicts the touch summary at t + horizon.tac
  (loss.touch); H action tokens carrying the noisy chunk plus the diffusion-step embedding;
  learned position embeddings over the whole sequence; the queries and the positions start
  as N(0, 0.02^2), BERT's initialisation;
- visual queries read visual keys only (see wam.nn.taam), so touch never reaches them;
- touch summary c: the mean standardised normal force over the taxels of the input pad;
  dc = c(t + horizon.tac) - c(t). "The previous step" is the previous denoising iteration:
  iteration k uses dc = c_hat_(k-1) - c(t) from the touch query's output of iteration k - 1,
  and b = 0 at the first iteration.
"""

from __future__ import annotations

import torch
from torch import nn

from wam.nn.embedding import sinusoidal_embedding
from wam.nn.taam import TAAMTransformer, TokenLayout, touch_bias
from wam.nn.targets import FutureTargetEncoder
from wam.policies.diffusion.base import DiffusionBase, masked_mse, with_time_axis
from wam.policies.tactile_wam.config import TaamConfig


class TactileWAM(DiffusionBase):
    loss_names = ("diffusion", "vis", "touch")
    training_only = ("target.",)  # the future-visual target encoder
    config: TaamConfig

    def __init__(self, config: TaamConfig):
        super().__init__(config)
        m, T, H, A, P, D = (
            config.model,
            config.horizon.obs,
            config.horizon.action,
            config.action.dim,
            config.obs.proprio_dim,
            config.model.d_model,
        )
        self.layout = TokenLayout(vis=T + m.vis_queries, tac=T + 1, act=H)
        self.vis_in = nn.Linear(self.visual.out_dim + P, D)
        assert self.tactile is not None  # the family's policy reads touch (obs.tactile=true)
        self.tac_in = nn.Linear(self.tactile.out_dim, D)
        self.act_in = nn.Linear(A, D)
        self.queries = nn.Parameter(torch.randn(m.vis_queries + 1, D) * 0.02)  # future-visual queries, touch query
        self.position = nn.Parameter(torch.randn(self.layout.length, D) * 0.02)
        self.step_mlp = nn.Sequential(nn.Linear(D, D), nn.SiLU(), nn.Linear(D, D))
        self.transformer = TAAMTransformer(self.layout, D, m.heads, m.layers, m.ff_ratio)
        self.eps_out, self.vis_out, self.touch_out = nn.Linear(D, A), nn.Linear(D, m.vis_latent_dim), nn.Linear(D, 1)
        self.target = FutureTargetEncoder(self.visual, m.vis_latent_dim, "ema", m.target_ema_decay, m.target_norm)

    # -- pieces -------------------------------------------------------------------------
    def touch_summary(self, tactile: torch.Tensor) -> torch.Tensor:
        """(B, C, h, w) reading -> (B,) mean standardised channel 0 (normal force / pressure: the touch state c)."""
        return self.normalizer.normalize_tactile(tactile)[:, 0].mean(dim=(1, 2))

    def bias(self, delta: torch.Tensor) -> torch.Tensor:
        m = self.config.model
        return touch_bias(delta, m.bias_alpha, m.bias_theta, m.bias_temperature, m.bias_max)

    def context(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Observation tokens (B, 2T, D) and the current touch state c(t) (B,)."""
        f = self.frame_features(obs)
        vis = self.vis_in(torch.cat([f["vis"], f["proprio"]], dim=-1))  # (B, T, D)
        tac = self.tac_in(f["tac"])  # (B, T, D)
        now = self.touch_summary(with_time_axis(obs["tactile"], 3)[:, -1])
        return {"vis": vis, "tac": tac, "touch_now": now}

    def initial_state(self, context: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """{"touch_hat": (B,) the previous iteration's touch prediction, "bias_on": (B,) 0 before
        the first iteration (no bias), 1 after}: tensors, so the loop state leaves an exported
        denoiser as outputs and comes back as inputs."""
        return {"touch_hat": context["touch_now"], "bias_on": torch.zeros_like(context["touch_now"])}

    def run(
        self, context: dict[str, torch.Tensor], noisy: torch.Tensor, step: torch.Tensor, bias: torch.Tensor
    ) -> dict[str, torch.Tensor]:
        """One transformer pass -> {"eps": (B, H, A), "z_vis": (B, d_vis), "touch": (B,), "tokens": (B, L, D)}."""
        b, q = noisy.shape[0], self.config.model.vis_queries
        queries = self.queries.expand(b, -1, -1)
        step_emb = self.step_mlp(sinusoidal_embedding(step.float(), self.config.model.d_model))
        act = self.act_in(noisy) + step_emb[:, None]
        tokens = torch.cat([context["vis"], queries[:, :q], context["tac"], queries[:, q:], act], dim=1) + self.position
        out = self.transformer(tokens, bias)
        vis, tac, act_out = (out[:, s] for s in (self.layout.vis_slice, self.layout.tac_slice, self.layout.act_slice))
        return {
            "eps": self.eps_out(act_out),
            "z_vis": self.vis_out(vis[:, -q:].mean(1)),
            "touch": self.touch_out(tac[:, -1]).squeeze(-1),
            "tokens": out,
        }

    def denoise(
        self, noisy: torch.Tensor, step: torch.Tensor, context: dict[str, torch.Tensor], state: dict[str, torch.Tensor]
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """One denoising iteration, biased by the previous iteration's touch prediction (none at
        the first); hands this iteration's prediction to the next."""
        bias = state["bias_on"] * self.bias(state["touch_hat"] - context["touch_now"])
        out = self.run(context, noisy, step, bias)
        return out["eps"], {"touch_hat": out["touch"], "bias_on": torch.ones_like(state["bias_on"])}

    # -- training -----------------------------------------------------------------------
    def compute_loss(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """(total, {diffusion, vis, touch}): the bias uses the true touch change (teacher forcing)."""
        w = self.config.loss
        context = self.context(batch)
        touch_next = self.touch_summary(batch["future_tactile"])
        noisy, steps, target = self.noised(batch)
        out = self.run(context, noisy, steps, self.bias(touch_next - context["touch_now"]))
        zero = out["eps"].new_zeros(())
        terms = {"diffusion": masked_mse(out["eps"], target, batch.get("action_is_pad")), "vis": zero, "touch": zero}
        if w.touch:
            terms["touch"] = torch.mean((out["touch"] - touch_next) ** 2)
        if w.vis:
            terms["vis"] = torch.mean((out["z_vis"] - self.target(batch["future_image"], self.visual)) ** 2)
        total = sum(getattr(w, n) * terms[n] for n in self.loss_names)
        return total, terms

    def on_train_step_end(self) -> None:
        self.target.update(self.visual)

    @torch.no_grad()
    def offline_metrics(self, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        """latent_vis_mse (and its persistence reference) and touch_mse, as the flow family's."""
        context = self.context(batch)
        noisy = torch.zeros(
            len(batch["proprio"]), self.config.horizon.action, self.config.action.dim, device=batch["proprio"].device
        )
        out = self.run(context, noisy, torch.zeros(len(noisy), device=noisy.device), noisy.new_zeros(len(noisy)))
        target = self.target(batch["future_image"], self.visual)
        now = self.target(with_time_axis(batch["image"], 3)[:, -1], self.visual)
        touch_next = self.touch_summary(batch["future_tactile"])
        return {
            "latent_vis_mse": float(torch.mean((out["z_vis"] - target) ** 2)),
            "latent_vis_mse_persist": float(torch.mean((now - target) ** 2)),
            "touch_mse": float(torch.mean((out["touch"] - touch_next) ** 2)),
        }
