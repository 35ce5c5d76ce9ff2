"""The one small interface every policy family implements.

Observation dict (physical units, channels first):
    image    (B, 3, S, S) float in [0, 1]          S = obs.image_size
    tactile  (B, C, h, w) = obs.tactile_input_shape the simulator's: (3, 10, 14) newtons, channels
                                                     normal, shear x, shear y
    proprio  (B, P)                                  P = obs.proprio_dim
With horizon.obs = T > 1 each observation key gains a time axis after the batch: (B, T, ...).

A training batch adds
    action          (B, H, A)     H = horizon.action, A = action.dim, physical units
    action_is_pad   (B, H) bool   steps past the episode end (repeated last action)
    future_image    (B, 3, S, S)  the frame at t + horizon.vis
    future_tactile  (B, C, h, w)  the pad's reading at t + horizon.tac
"""

from __future__ import annotations

import contextlib
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import torch
from torch import nn

from wam.config import Config
from wam.device import seeded_rng

OBS_KEYS = ("image", "tactile", "proprio")  # what predict_action_chunk reads
CHUNK, DDPM = "chunk", "ddpm"  # the two inference structures a policy exports (InferenceGraphs.kind)

TensorFn = Callable[[dict[str, torch.Tensor]], dict[str, torch.Tensor]]


class GraphModule(nn.Module):
    """forward(*tensors) = fn(dict(zip(input_names, tensors))) as a tuple, in `output_names`
    order: a named-tensor function of a policy in the positional form an exporter traces."""

    def __init__(self, policy: nn.Module, fn: TensorFn, input_names: tuple[str, ...], output_names: tuple[str, ...]):
        super().__init__()
        self.policy, self.fn = policy, fn  # the policy as a submodule: its weights are the graph's
        self.input_names, self.output_names = input_names, output_names

    def forward(self, *tensors: torch.Tensor) -> tuple[torch.Tensor, ...]:
        out = self.fn(dict(zip(self.input_names, tensors)))
        return tuple(out[name] for name in self.output_names)


@dataclass(frozen=True)
class Graph:
    """One inference graph: `module` maps `inputs` (name -> example tensor, batch on axis 0,
    the order of the graph's inputs) to one batch-first tensor per name of `outputs`."""

    module: GraphModule
    inputs: dict[str, torch.Tensor]

    @property
    def outputs(self) -> tuple[str, ...]:
        return self.module.output_names

    @classmethod
    def of(cls, policy: nn.Module, fn: TensorFn, inputs: dict[str, torch.Tensor]) -> Graph:
        """The graph of `fn` on example `inputs`; its output names are those fn returns on them."""
        with torch.no_grad():
            names = tuple(fn(inputs))
        return cls(GraphModule(policy, fn, tuple(inputs), names), dict(inputs))


@dataclass(frozen=True)
class InferenceGraphs:
    """How a policy runs outside PyTorch (wam.export writes it, wam.runtime runs it).

    kind CHUNK: graphs {"policy"}: observation -> {"action": (B, H, A) physical}.
    kind DDPM:  graphs {"encoder", "denoiser"}; the denoising loop runs on the host:
        encoder:  observation -> the context tensors (`context`) and the loop state before the
                  first iteration (`state`);
        denoiser: {"sample": (B, H, A) normalised noisy chunk, "timestep": (B,) int64, *context,
                  *state} -> {"prediction": (B, H, A), "next_<s>" for each s of `state`};
        the host steps the DDPM schedule on `prediction` and un-normalises the final sample
        with `action_center` / `action_scale` (A,).
    """

    kind: str
    graphs: dict[str, Graph]
    context: tuple[str, ...] = ()
    state: tuple[str, ...] = ()
    host: dict[str, object] = field(default_factory=dict)  # JSON-able numbers the host loop needs (DDPM: the schedule)


class Policy(nn.Module, ABC):
    """A policy: a torch Module whose state (normalisation included) is its checkpoint."""

    #: Names of the loss terms `compute_loss` returns, in logging order.
    loss_names: tuple[str, ...] = ()
    #: state_dict key prefixes that training needs and inference does not (e.g. target encoders).
    training_only: tuple[str, ...] = ()

    def __init__(self, config: Config):
        super().__init__()
        self.config = config

    @abstractmethod
    def compute_loss(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """(total, terms): terms maps every name in `loss_names` to its unweighted value
        (a zero tensor where the term's weight is 0); total is the λ-weighted sum."""

    @abstractmethod
    def predict_action_chunk(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """(B, H, A) actions in physical units for the observations in `obs`."""

    def inference_graphs(self, obs: dict[str, torch.Tensor]) -> InferenceGraphs:
        """The inference of this policy as graphs an exporter can trace, on example `obs`
        (observation keys of `observation_keys()`, batch first). Every registered family
        implements it (tests/export run each one); `wam export` refuses a policy that does not."""
        raise NotImplementedError(f"{type(self).__name__} declares no inference graphs: it cannot be exported")

    def parameter_groups(self) -> list[tuple[list[nn.Parameter], float]]:
        """(trainable parameters, learning-rate multiple of train.lr) per optimiser group; one
        group at 1.0 unless a family trains a part at another rate."""
        return [([p for p in self.parameters() if p.requires_grad], 1.0)]

    def observation_keys(self) -> tuple[str, ...]:
        """The observation keys this policy reads, in OBS_KEYS order (no tactile without obs.tactile)."""
        return tuple(k for k in OBS_KEYS if k != "tactile" or self.config.obs.tactile)

    @abstractmethod
    def set_normalizer(self, stats: dict[str, dict[str, torch.Tensor]]) -> None:
        """Install dataset statistics (see wam.data.stats) into the policy's state."""

    def on_train_step_end(self) -> None:
        """Hook after each optimiser step (e.g. to update an EMA target encoder)."""

    def inference_state_dict(self) -> dict[str, torch.Tensor]:
        """The state_dict without the `training_only` entries: what a deployable checkpoint holds."""
        return {k: v for k, v in self.state_dict().items() if not k.startswith(self.training_only)}

    def load_inference_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        """Load a state_dict with or without the `training_only` entries; RuntimeError (listing
        the keys) for anything else that is missing or unexpected, or for a shape mismatch."""
        missing, unexpected = self.load_state_dict(state, strict=False)
        missing = [k for k in missing if not k.startswith(self.training_only)] if self.training_only else missing
        if missing or unexpected:
            raise RuntimeError(
                f"missing keys {missing[:8]}{' ...' if len(missing) > 8 else ''}, "
                f"unexpected keys {unexpected[:8]}{' ...' if len(unexpected) > 8 else ''}"
            )

    def reset(self) -> None:
        """Called at the start of every closed-loop episode (policies with per-episode state)."""

    def offline_metrics(self, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        """Family-specific held-out metrics on a training-layout batch (eval mode, no grad)."""
        return {}


def masked_mean(err: torch.Tensor, is_pad: torch.Tensor | None) -> torch.Tensor:
    """Mean of err (B, H, A) over the steps where is_pad (B, H) is False (every step if is_pad
    is None); 0 when every step is padding."""
    if is_pad is None:
        return err.mean()
    valid = (~is_pad).unsqueeze(-1).to(err.dtype)
    return (err * valid).sum() / (valid.sum() * err.shape[-1]).clamp_min(1.0)


def masked_l1(pred: torch.Tensor, target: torch.Tensor, is_pad: torch.Tensor | None) -> torch.Tensor:
    """Mean |pred - target| over (B, H, A), skipping steps where is_pad (B, H) is True."""
    return masked_mean((pred - target).abs(), is_pad)


@contextlib.contextmanager
def eval_mode(policy: nn.Module, seed: int | None = None) -> Iterator[None]:
    """The policy in eval mode (and, with `seed`, torch's RNG forked and seeded, so sampling
    policies give the same chunks every time and the caller's RNG stream is untouched);
    the training mode and the RNG are restored on exit."""
    was_training = policy.training
    policy.eval()
    try:
        with contextlib.ExitStack() as stack:
            if seed is not None:
                stack.enter_context(seeded_rng(next(policy.parameters()).device, seed))
            yield
    finally:
        policy.train(was_training)
