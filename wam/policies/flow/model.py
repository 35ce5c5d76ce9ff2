"""Agile-WAM: observation-to-[action, future vision, future touch] flow matching.

Also VITA (obs.tactile=false, no future segments) and VITA-VT (tactile input, no future
segments): the same class under the presets in wam.policies.flow.config.POLICIES.

    z0 = Fusion(f_vis(image), f_tac(tactile), q)                   (B, D)
    z1 = [z_a, z_vis, z_tac]                                       (B, D) = (B, d_a + d_vis + d_tac)
         z_a   = E_a(a_{t:t+H})            (detached if model.detach_action_target)
         z_vis = target(image at t + horizon.vis)   only if predict.vis
         z_tac = target(force field at t + horizon.tac)  only if predict.tac
    L_FM  = ||v(z_tau, tau) - (z1 - z0)||^2,  tau ~ U(0, 1)
    z_hat = Euler(v, z0, model.flow_steps)    (differentiable unroll, shared by the next three)
    L_AE  = |a - D_a(E_a(a))|_1,  L_act = |a - D_a(z_hat_a)|_1
    L_vis = ||z_hat_vis - z_vis||^2,  L_tac = ||z_hat_tac - z_tac||^2
    L_consistency = ||z_hat_a - sg(z_a)||^2      (VITA's latent consistency term; weight 0 by default)
    total = sum_i loss.<i> * L_i; a weight of 0 skips the term's computation (logged as 0);
    with loss.act = loss.vis = loss.tac = loss.consistency = 0 the unroll is skipped.

Norms are means over batch and elements (the paper's sums divided by the element count, a
scale the λ weights absorb). Actions are compared in normalised units ([-1, 1] per
dimension), padded steps (`action_is_pad`) excluded; a future target past the episode end
is the last frame (the sampler's `future_*_is_pad` flags do not mask L_vis / L_tac).
A future segment with weight 0 (the "enlarged latent without world-model losses"
ablation) stays in z1: model.unsupervised_future = "zeros" makes its FM target zero
(capacity only), "future" keeps the future latent as FM target.
"""

from __future__ import annotations

import torch

from wam.nn.action_ae import ActionAutoencoder
from wam.nn.encoders import build_tactile_encoder, build_visual_encoder
from wam.nn.flow import euler_integrate, fm_loss, minibatch_ot_permutation, sample_tau
from wam.nn.fusion import ObservationEncoder
from wam.nn.normalizer import Normalizer
from wam.nn.targets import FutureTargetEncoder
from wam.nn.velocity import VelocityNet
from wam.policies.base import CHUNK, Graph, InferenceGraphs, Policy, masked_l1
from wam.policies.flow.config import LOSS_NAMES, FlowConfig

# future latent segment -> the batch key of the observation it encodes
_FUTURE_KEYS = {"vis": "future_image", "tac": "future_tactile"}


class AgileWAM(Policy):
    """See the module docstring. Observation and batch keys: wam.policies.base."""

    loss_names = LOSS_NAMES
    training_only = ("targets.",)  # the future-target encoders only make training targets
    config: FlowConfig

    def __init__(self, config: FlowConfig):
        super().__init__(config)
        m, H, A, P = config.model, config.horizon.action, config.action.dim, config.obs.proprio_dim
        self.weights = {n: float(getattr(config.loss, n)) for n in self.loss_names}
        self.segments = {"a": m.action_latent_dim}
        if config.predict.vis:
            self.segments["vis"] = m.vis_latent_dim
        if config.predict.tac:
            self.segments["tac"] = m.tac_latent_dim
        latent_dim = sum(self.segments.values())
        self.normalizer = Normalizer(
            A, P, config.obs.tactile_input_shape[0], config.obs.tactile_floor_n, config.action.normalization
        )
        visual = build_visual_encoder(m.visual_encoder, m.visual_pretrained)
        tactile = (
            build_tactile_encoder(m.tactile_encoder, config.obs.tactile_input_shape) if config.obs.tactile else None
        )
        self.obs_encoder = ObservationEncoder(visual, tactile, P, latent_dim, parallel=m.parallel_encoders)
        self.action_ae = ActionAutoencoder(
            H,
            A,
            m.action_latent_dim,
            m.action_ae_hidden,
            m.action_encoder_layers,
            m.action_encoder_kernel,
            m.action_encoder_stride,
            m.action_decoder_layers,
        )
        self.velocity = VelocityNet(latent_dim, m.velocity_width, m.velocity_hidden, m.velocity_blocks)
        self.targets = torch.nn.ModuleDict(
            {
                seg: FutureTargetEncoder(
                    self._online_encoder(seg), dim, m.target_encoder, m.target_ema_decay, m.target_norm
                )
                for seg, dim in self.segments.items()
                if seg != "a"
            }
        )

    # -- pieces -------------------------------------------------------------------------
    def _online_encoder(self, seg: str) -> torch.nn.Module:
        return self.obs_encoder.visual if seg == "vis" else self.obs_encoder.tactile

    def _prepare(self, seg: str, x: torch.Tensor) -> torch.Tensor:
        """Physical observation -> encoder input (force fields are standardised)."""
        return x if seg == "vis" else self.normalizer.normalize_tactile(x)

    def encode(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """Observation dict (physical units) -> z0 (B, D)."""
        tactile = obs.get("tactile") if self.obs_encoder.tactile is not None else None
        if tactile is not None:
            tactile = self.normalizer.normalize_tactile(_current(tactile, 4))
        proprio = self.normalizer.normalize_proprio(_current(obs["proprio"], 2))
        return self.obs_encoder(_current(obs["image"], 4), tactile, proprio)

    def split(self, z: torch.Tensor) -> dict[str, torch.Tensor]:
        """(B, D) -> {"a": (B, d_a), "vis": (B, d_vis), "tac": (B, d_tac)} (present segments)."""
        return dict(zip(self.segments, z.split(list(self.segments.values()), dim=-1)))

    def future_target(self, seg: str, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """(B, d_seg) target latent of the future observation of segment "vis" or "tac"."""
        key = _FUTURE_KEYS[seg]
        if key not in batch:
            raise ValueError(f"predict.{seg}=true needs '{key}' in the training batch (keys: {sorted(batch)})")
        return self.targets[seg](self._prepare(seg, batch[key]), self._online_encoder(seg))

    # -- training -----------------------------------------------------------------------
    def compute_loss(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """(total (), {fm, ae, act, vis, tac, consistency: () unweighted}) for a training batch.

        Terms whose weight is 0 are not computed and come back as a zero tensor.
        """
        w = self.weights
        action = self.normalizer.normalize_action(batch["action"])  # (B, H, A) in [-1, 1]
        is_pad = batch.get("action_is_pad")
        z0 = self.encode(batch)
        terms = {n: z0.new_zeros(()) for n in self.loss_names}
        futures = {seg: self.future_target(seg, batch) for seg in self.targets if self._needs_target(seg)}
        z_a = self.action_ae.encode(action) if w["fm"] or w["ae"] or w["consistency"] else None
        if w["ae"]:
            terms["ae"] = masked_l1(self.action_ae.decode(z_a), action, is_pad)
        if w["fm"]:
            terms["fm"] = self._fm_term(z0, z_a, futures)
        if w["act"] or w["vis"] or w["tac"] or w["consistency"]:
            z_hat = self.split(self._unroll(z0))
            if w["act"]:
                terms["act"] = masked_l1(self.action_ae.decode(z_hat["a"]), action, is_pad)
            if w["consistency"]:
                assert z_a is not None  # encoded above whenever the consistency weight is on
                terms["consistency"] = torch.mean((z_hat["a"] - z_a.detach()) ** 2)
            for seg in ("vis", "tac"):
                if w[seg]:
                    terms[seg] = torch.mean((z_hat[seg] - futures[seg]) ** 2)
        total = sum(w[n] * terms[n] for n in self.loss_names)
        return total, terms

    def _needs_target(self, seg: str) -> bool:
        """Encode the future observation only if a loss uses it."""
        fm_uses = self.weights["fm"] > 0 and self.config.model.unsupervised_future == "future"
        return self.weights[seg] > 0 or fm_uses

    def _fm_term(self, z0: torch.Tensor, z_a: torch.Tensor, futures: dict[str, torch.Tensor]) -> torch.Tensor:
        """L_FM with z1 = [z_a, z_vis, z_tac]; an unsupervised "zeros" segment has target 0."""
        if self.config.model.detach_action_target:
            z_a = z_a.detach()
        parts = [z_a] + [futures.get(seg, z0.new_zeros(len(z0), d)) for seg, d in self.segments.items() if seg != "a"]
        z1 = torch.cat(parts, dim=-1)
        if self.config.model.pairing == "minibatch_ot":
            z1 = z1[minibatch_ot_permutation(z0, z1)]
        return fm_loss(self.velocity, z0, z1, sample_tau(len(z0), z0.device))

    def _unroll(self, z0: torch.Tensor) -> torch.Tensor:
        """z_hat_1 (B, D): model.flow_steps Euler steps from z0 (differentiable)."""
        steps = self.config.model.flow_steps
        return euler_integrate(self.velocity.on_grid(steps, z0.device), z0, steps)

    def parameter_groups(self) -> list[tuple[list[torch.nn.Parameter], float]]:
        """The action autoencoder at model.action_ae_lr_scale, the rest at 1 (at a scale of 1 the
        one default group, so a run's optimiser state keeps its layout)."""
        if self.config.model.action_ae_lr_scale == 1.0:
            return super().parameter_groups()
        ae = {id(p) for p in self.action_ae.parameters()}
        trainable = [p for p in self.parameters() if p.requires_grad]
        return [
            ([p for p in trainable if id(p) not in ae], 1.0),
            ([p for p in trainable if id(p) in ae], self.config.model.action_ae_lr_scale),
        ]

    def on_train_step_end(self) -> None:
        for seg, target in self.targets.items():
            target.update(self._online_encoder(seg))

    # -- inference ----------------------------------------------------------------------
    @torch.no_grad()
    def predict_action_chunk(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """(B, H, A) physical actions: encode once, model.flow_steps Euler steps, decode z_a.

        Deterministic in eval mode (call .eval(): BatchNorm otherwise uses batch statistics).
        """
        z_hat = self._unroll(self.encode(obs))
        return self.normalizer.unnormalize_action(self.action_ae.decode(self.split(z_hat)["a"]))

    @torch.no_grad()
    def offline_metrics(self, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        """latent_<seg>_mse: mean squared error of the predicted future latent of each predicted
        segment against its target; latent_<seg>_mse_persist: the same for a persistence
        predictor (the target encoding of the current observation) — prediction beats it only
        if it anticipates change."""
        z_hat = self.split(self._unroll(self.encode(batch)))
        current = {"vis": "image", "tac": "tactile"}
        out = {}
        for seg, target_encoder in self.targets.items():
            target = self.future_target(seg, batch)
            now = target_encoder(self._prepare(seg, _current(batch[current[seg]], 4)), self._online_encoder(seg))
            out[f"latent_{seg}_mse"] = float(torch.mean((z_hat[seg] - target) ** 2))
            out[f"latent_{seg}_mse_persist"] = float(torch.mean((now - target) ** 2))
        return out

    def set_normalizer(self, stats: dict[str, dict[str, torch.Tensor]]) -> None:
        self.normalizer.load_stats(stats)

    def inference_graphs(self, obs: dict[str, torch.Tensor]) -> InferenceGraphs:
        """One graph: normalisation, the encoders, the model.flow_steps Euler steps (a fixed
        loop, unrolled when traced) and the action decoder."""
        inputs = {k: obs[k] for k in self.observation_keys()}
        graph = Graph.of(self, lambda o: {"action": self.predict_action_chunk(o)}, inputs)
        return InferenceGraphs(CHUNK, {"policy": graph})


def _current(x: torch.Tensor, ndim: int) -> torch.Tensor:
    """Drop a length-1 time axis (B, 1, ...) -> (B, ...); the policy sees one frame."""
    if x.dim() == ndim + 1 and x.shape[1] == 1:
        return x[:, 0]
    assert x.dim() == ndim, f"expected a {ndim}-d observation tensor (batch first), got shape {tuple(x.shape)}"
    return x
