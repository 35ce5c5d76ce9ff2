"""One training trial: data -> policy -> AdamW steps -> periodic evaluation and checkpoints.

`run_trial` orchestrates small pieces; everything a run reports goes through a Callback
(the sweep's reports to Ray Tune, `wam train`'s prints lines and can log to MLflow). This
module imports neither Ray nor MLflow.

- Optimiser: AdamW (train.lr, train.weight_decay), gradient-norm clipping (train.grad_clip); a
  family may train a part at a multiple of train.lr (Policy.parameter_groups).
- Schedule: linear warm-up over train.warmup_steps from lr / (warmup + 1) to lr, then
  cosine decay to 0 at train.steps (torch LinearLR + CosineAnnealingLR in SequentialLR).
- EMA of all weights (wam.nn.ema.Ema: train.ema_decay, warmed up as min(decay, (1 + n) / (10 + n))
  after n updates) is the policy that is evaluated, checkpointed and deployed.
- Determinism: train.seed seeds python/numpy/torch; batches are a function of the step
  (wam.data.loader), so resuming from last.pt gives the run an uninterrupted one gives.
- Evaluation every eval.every steps and at the end (wam.evaluate.trial): held-out chunk
  errors (and the reference predictors' once, at step 0) and, on simulated tasks, the
  closed-loop success rate.
- Files in the workdir: config.yaml (the resolved config); metrics.jsonl (one JSON line per
  logged step); checkpoints/last.pt (resume state, every train.checkpoint_every steps,
  deleted at the end unless train.keep_last); checkpoints/best.pt (deployable, at each new
  best success rate) or, without closed-loop evaluation, checkpoints/final.pt; result.json
  (the summary of a finished trial: re-running a finished workdir trains nothing).
"""

from __future__ import annotations

import json
import math
import random
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
import yaml

from wam import schema
from wam.checkpoint import load_policy, read_checkpoint, rng_state, save_checkpoint, set_rng_state
from wam.config import (
    LATER_KEYS_AT_THEIR_ORIGIN,
    RESULT_NEUTRAL_KEYS,
    SYNTHETIC_TASK,
    Config,
    TrainConfig,
    flatten,
    read_config_file,
)
from wam.data.loader import held_out_loader, make_loader
from wam.data.sampler import EpisodeWindows, split_episodes
from wam.data.stats import compute_stats
from wam.data.store import EpisodeStore
from wam.device import pins_memory, resolve_device, seeded_rng
from wam.evaluate.trial import TrialEvaluator, closed_loop_enabled, evaluation_due
from wam.nn.ema import Ema
from wam.policies import make_policy
from wam.policies.base import OBS_KEYS, Policy, eval_mode, masked_l1

__all__ = ["Both", "Callback", "NonFiniteLossError", "TrialResult", "load_policy", "run_trial"]

VAL_BATCHES = 4  # held-out batches averaged into val/loss at each log step


class Callback:
    """No-op receiver of a trial's metrics and checkpoints."""

    def on_metrics(self, step: int, metrics: dict[str, float]) -> None:
        pass

    def on_checkpoint(self, step: int, path: Path, is_best: bool) -> None:
        pass

    def on_history(self, points: list[schema.MetricPoint]) -> None:
        """What a resumed trial emitted before the step it resumes from (a finished one: all it
        emitted), read back from workdir/metrics.jsonl with the times the points were taken,
        oldest first; sent once, before any new point. A receiver that did not see them (an
        MLflow run a new sweep driver or a second `wam train` opened) records them; one that
        did skips them."""


class NonFiniteLossError(RuntimeError):
    """The loss became NaN or inf; the message names the step and the bad terms."""


@dataclass
class TrialResult:
    steps: int
    success_rate_best: float | None  # None when the task has no closed-loop eval
    success_rate_final: float | None
    best_checkpoint: Path | None
    deployable: Path  # best.pt, or final.pt without closed-loop evaluation
    metrics: dict[str, float] = field(default_factory=dict)  # the latest value of every metric

    def to_json(self) -> str:
        return json.dumps({k: str(v) if isinstance(v, Path) else v for k, v in asdict(self).items()}, indent=2)

    @classmethod
    def from_json(cls, text: str) -> TrialResult:
        data = json.loads(text)
        best = data["best_checkpoint"]
        return cls(**{**data, "best_checkpoint": Path(best) if best else None, "deployable": Path(data["deployable"])})


@dataclass
class Trainer:
    """Everything a checkpoint restores, plus where the run writes."""

    config: Config
    policy: Policy
    ema: Ema
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.LRScheduler
    device: torch.device
    checkpoints: Path
    step: int = 0
    best_success: float = -math.inf
    latest: dict[str, float] = field(default_factory=dict)


# ---- setup ------------------------------------------------------------------------------
def seed_everything(seed: int) -> None:
    """Seed Python's, numpy's and torch's global generators (wam draws from its own; libraries may not)."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def open_training_store(config: Config) -> EpisodeStore:
    """data.path, else the synthetic store (task synthetic), else the task's demo cache;
    checked against the config and for non-finite values before anything trains."""
    if config.data.path:
        store = EpisodeStore.open(config.data.path, mode="r")
    elif config.task.name == SYNTHETIC_TASK:
        from wam.data.synthetic import ensure_synthetic_store

        store = ensure_synthetic_store(config)  # cache: $WAM_DEMO_CACHE or ~/.cache/wam/demos
    else:
        from wam.sim.demos import ensure_demos

        store = EpisodeStore.open(ensure_demos(config), mode="r")  # cache: $WAM_DEMO_CACHE or ~/.cache/wam/demos
    store.validate_for(config)
    store.check_finite()
    return store


def build_optimizer(policy: Policy, config: Config):
    """AdamW + linear warm-up + cosine decay (see the module docstring), one parameter group per
    `policy.parameter_groups()` at its multiple of train.lr."""
    return scheduled_adamw(policy.parameter_groups(), config.train)


def scheduled_adamw(groups: list[tuple[list[torch.nn.Parameter], float]], t: TrainConfig):
    """(AdamW, its warm-up + cosine schedule) over `groups` of (parameters, multiple of t.lr)."""
    optimizer = torch.optim.AdamW(
        [{"params": params, "lr": t.lr * scale} for params, scale in groups if params],
        lr=t.lr,
        weight_decay=t.weight_decay,
    )
    warmup = min(t.warmup_steps, t.steps - 1)
    cosine = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=max(1, t.steps - warmup))
    if warmup == 0:
        return optimizer, cosine
    linear = torch.optim.lr_scheduler.LinearLR(optimizer, 1.0 / (warmup + 1), 1.0, total_iters=warmup)
    return optimizer, torch.optim.lr_scheduler.SequentialLR(optimizer, [linear, cosine], [warmup])


def build_trainer(config: Config, store: EpisodeStore, train_episodes: list[int], workdir: Path) -> Trainer:
    """A fresh policy (normaliser fitted on `train_episodes`), its EMA, optimiser and schedule."""
    device = resolve_device(config.train.device, "train.device")
    policy = make_policy(config)
    policy.set_normalizer(compute_stats(store, config, train_episodes))
    policy.to(device)
    optimizer, scheduler = build_optimizer(policy, config)
    return Trainer(
        config, policy, Ema(policy, config.train.ema_decay), optimizer, scheduler, device, workdir / "checkpoints"
    )


def build_loaders(trainer: Trainer, store: EpisodeStore, train_eps: list[int], val_eps: list[int]):
    """(training batches from the trainer's step on, held-out batches or None)."""
    config, t = trainer.config, trainer.config.train
    windows = EpisodeWindows(store, config, train_eps)
    pin = pins_memory(trainer.device)
    loader = make_loader(windows, t.batch_size, t.seed, trainer.step, t.steps, t.num_workers, pin)
    if not val_eps:
        return loader, None
    return loader, held_out_loader(EpisodeWindows(store, config, val_eps), t.batch_size, VAL_BATCHES)


# ---- checkpoints ------------------------------------------------------------------------
def save_last(trainer: Trainer) -> Path:
    """checkpoints/last.pt: the EMA policy plus everything `resume` restores."""
    return save_checkpoint(
        trainer.checkpoints / "last.pt",
        {
            "config": trainer.config.to_dict(),
            "step": trainer.step,
            "policy": trainer.ema.module.state_dict(),
            "train": {
                "model": trainer.policy.state_dict(),
                "optimizer": trainer.optimizer.state_dict(),
                "scheduler": trainer.scheduler.state_dict(),
                "ema_updates": trainer.ema.updates,
                "best_success": trainer.best_success,
                "metrics": trainer.latest,
                "rng": rng_state(),
            },
        },
    )


def save_deployable(trainer: Trainer, name: str) -> Path:
    """checkpoints/<name>: config, step and the EMA policy's inference weights (deployable alone)."""
    return save_checkpoint(
        trainer.checkpoints / name,
        {"config": trainer.config.to_dict(), "step": trainer.step, "policy": trainer.ema.module.inference_state_dict()},
    )


def resume(trainer: Trainer) -> None:
    """Restore weights, optimiser, schedule, EMA, step and RNG from checkpoints/last.pt."""
    path = trainer.checkpoints / "last.pt"
    if not path.exists():
        return
    ckpt = read_checkpoint(path, trainer.device)
    check_same_config(ckpt["config"], trainer.config, path)
    state = ckpt["train"]
    trainer.policy.load_state_dict(state["model"])
    trainer.ema.module.load_state_dict(ckpt["policy"])
    trainer.optimizer.load_state_dict(state["optimizer"])
    trainer.scheduler.load_state_dict(state["scheduler"])
    trainer.ema.updates, trainer.best_success = state["ema_updates"], state["best_success"]
    trainer.latest = dict(state["metrics"])
    trainer.step = ckpt["step"]
    set_rng_state(state["rng"])


def check_same_config(saved: dict, config: Config, path: Path) -> None:
    """ValueError naming every changed key, unless only RESULT_NEUTRAL_KEYS differ. A key added
    since the checkpoint was written counts as its LATER_KEYS_AT_THEIR_ORIGIN value there (the
    config hash makes the same assumption, so the sweep hands such a trial its old folder)."""
    saved_flat, current = {**LATER_KEYS_AT_THEIR_ORIGIN, **flatten(saved)}, config.flat()
    changed = sorted(k for k in current if saved_flat.get(k) != current[k] and k not in RESULT_NEUTRAL_KEYS)
    if changed:
        diffs = ", ".join(f"{k}: {saved_flat.get(k)!r} -> {current[k]!r}" for k in changed)
        raise ValueError(f"{path}: cannot resume, the config changed ({diffs}); use a new --workdir")


# ---- one step ---------------------------------------------------------------------------
def to_device(batch: dict[str, torch.Tensor], device: torch.device) -> dict[str, torch.Tensor]:
    return {k: v.to(device, non_blocking=True) for k, v in batch.items()}


def check_finite(step: int, total: torch.Tensor, terms: dict[str, torch.Tensor]) -> None:
    if torch.isfinite(total):
        return
    bad = {k: float(v.detach()) for k, v in terms.items() if not torch.isfinite(v)}
    raise NonFiniteLossError(
        f"training step {step}: the loss is {float(total.detach())}; "
        f"non-finite terms: {bad or 'none (the weighted sum overflowed)'}"
    )


def train_step(trainer: Trainer, batch: dict[str, torch.Tensor]) -> dict[str, float]:
    """One optimiser step on `batch` (on the device); returns the step's scalars."""
    policy = trainer.policy
    policy.train()
    total, terms = policy.compute_loss(batch)
    check_finite(trainer.step + 1, total, terms)
    trainer.optimizer.zero_grad(set_to_none=True)
    total.backward()
    grad_norm = torch.nn.utils.clip_grad_norm_(policy.parameters(), trainer.config.train.grad_clip)
    if not torch.isfinite(grad_norm):
        raise NonFiniteLossError(
            f"training step {trainer.step + 1}: the loss is finite but the gradient "
            f"norm is {float(grad_norm)} (terms: {sorted(terms)})"
        )
    trainer.optimizer.step()
    trainer.scheduler.step()
    policy.on_train_step_end()
    trainer.ema.update(policy)
    trainer.step += 1
    scalars = {schema.TRAIN_LOSS: float(total.detach()), schema.GRAD_NORM: float(grad_norm)}
    return scalars | {schema.loss_metric(k): float(terms[k].detach()) for k in policy.loss_names}


@torch.no_grad()
def action_l1(policy: Policy, batch: dict[str, torch.Tensor]) -> float:
    """Mean |predicted chunk - ground truth| over non-padded steps, physical units."""
    with eval_mode(policy, seed=0):
        policy.reset()
        pred = policy.predict_action_chunk({k: batch[k] for k in OBS_KEYS})
    return float(masked_l1(pred, batch["action"], batch["action_is_pad"]))


@torch.no_grad()
def validation_loss(policy: Policy, loader, device: torch.device) -> float:
    """Mean loss of the EMA policy over the first VAL_BATCHES held-out batches."""
    with seeded_rng(device, 0):
        losses = [float(policy.compute_loss(to_device(b, device))[0]) for _, b in zip(range(VAL_BATCHES), loader)]
    return sum(losses) / len(losses)


# ---- logging, eval, checkpoints -----------------------------------------------------------
class MetricWindow:
    """Means of the per-step scalars since the last log, and the step rate (steps per second
    of wall time, data loading included, evaluation and checkpoint writing excluded)."""

    def __init__(self) -> None:
        self.sums: dict[str, float] = {}
        self.count, self.since = 0, time.perf_counter()

    def add(self, scalars: dict[str, float]) -> None:
        for k, v in scalars.items():
            self.sums[k] = self.sums.get(k, 0.0) + v
        self.count += 1

    def exclude(self, seconds: float) -> None:
        """Leave `seconds` of non-training time (evaluation, checkpoints) out of the rate."""
        self.since += seconds

    def flush(self) -> dict[str, float]:
        now = time.perf_counter()
        out = {k: v / self.count for k, v in self.sums.items()}
        out[schema.STEPS_PER_S] = self.count / max(now - self.since, 1e-9)
        self.sums, self.count, self.since = {}, 0, now
        return out


TIME_KEY = "time_ms"  # a metrics.jsonl line's time, ms since the epoch (schema.now_ms); lines before it have none


class MetricsFile(Callback):
    """workdir/metrics.jsonl: one JSON line {"step": s, "time_ms": t, metric: value, ...} per
    emission; on resume from step `start_step`, lines after it are dropped (they are logged
    again), and all of them on a start from scratch (step 0: the step-0 references are logged
    again too)."""

    def __init__(self, path: Path, start_step: int):
        self.path = path
        if path.exists():
            kept = [line for line in path.read_text().splitlines() if line and json.loads(line)["step"] <= start_step]
            path.write_text("".join(f"{line}\n" for line in kept) if start_step > 0 else "")

    def on_metrics(self, step: int, metrics: dict[str, float]) -> None:
        with self.path.open("a") as f:
            f.write(json.dumps({"step": step, TIME_KEY: schema.now_ms(), **metrics}, allow_nan=True) + "\n")


def read_history(path: Path) -> list[schema.MetricPoint]:
    """The points of a metrics.jsonl, oldest first (none if it does not exist); a line written
    before lines had a time gets the time of this read."""
    if not path.exists():
        return []
    points = []
    for line in path.read_text().splitlines():
        if not line:
            continue
        values = json.loads(line)
        step, taken = values.pop("step"), values.pop(TIME_KEY, None)
        values = {k: float(v) for k, v in values.items()}
        points.append(schema.MetricPoint(step, values) if taken is None else schema.MetricPoint(step, values, taken))
    return points


class Both(Callback):
    """Sends every event to two callbacks, in order."""

    def __init__(self, first: Callback, second: Callback):
        self.first, self.second = first, second

    def on_metrics(self, step: int, metrics: dict[str, float]) -> None:
        self.first.on_metrics(step, metrics)
        self.second.on_metrics(step, metrics)

    def on_checkpoint(self, step: int, path: Path, is_best: bool) -> None:
        self.first.on_checkpoint(step, path, is_best)
        self.second.on_checkpoint(step, path, is_best)

    def on_history(self, points: list[schema.MetricPoint]) -> None:
        self.first.on_history(points)
        self.second.on_history(points)


def emit(trainer: Trainer, callback: Callback, metrics: dict[str, float]) -> None:
    trainer.latest.update(metrics)
    callback.on_metrics(trainer.step, metrics)


def log_train_metrics(
    trainer: Trainer, window: MetricWindow, batch: dict[str, torch.Tensor], val_loader, callback: Callback
) -> None:
    """Emit the window's means plus train/lr, train/action_l1 on `batch` and val/loss."""
    metrics, start = window.flush(), time.perf_counter()
    metrics[schema.LR] = trainer.scheduler.get_last_lr()[0]
    metrics[schema.TRAIN_ACTION_L1] = action_l1(trainer.policy, batch)
    if val_loader is not None:
        metrics[schema.VAL_LOSS] = validation_loss(trainer.ema.module, val_loader, trainer.device)
    emit(trainer, callback, metrics)
    window.exclude(time.perf_counter() - start)


def evaluate(trainer: Trainer, evaluator: TrialEvaluator, callback: Callback) -> None:
    """Held-out and closed-loop evaluation of the EMA policy; a new best success writes best.pt."""
    video = None
    if trainer.config.eval.video and evaluator.closed_loop is not None:
        video = trainer.checkpoints.parent / "videos" / f"eval_{trainer.step:06d}.gif"  # write_video makes the folder
    metrics, result = evaluator.evaluate(trainer.ema.module, trainer.step, video)
    if result is None:
        emit(trainer, callback, metrics)
        return
    improved = result.success_rate > trainer.best_success
    trainer.best_success = max(trainer.best_success, result.success_rate)
    emit(trainer, callback, metrics | {schema.SUCCESS_RATE_BEST: trainer.best_success})
    if improved:
        callback.on_checkpoint(trainer.step, save_deployable(trainer, "best.pt"), True)


def after_step(trainer: Trainer, evaluator: TrialEvaluator, callback: Callback) -> float:
    """Periodic evaluation and last.pt (evaluation first, so last.pt records the best so far).

    Returns the seconds it took (kept out of train/steps_per_s)."""
    start, step, config = time.perf_counter(), trainer.step, trainer.config
    if evaluator.active and evaluation_due(config, step):
        evaluate(trainer, evaluator, callback)
    if step % config.train.checkpoint_every == 0 or step == config.train.steps:
        callback.on_checkpoint(step, save_last(trainer), False)
    return time.perf_counter() - start


def finish(trainer: Trainer, callback: Callback, workdir: Path) -> TrialResult:
    """success_rate_best / _final (closed-loop tasks), the deployable checkpoint, result.json;
    last.pt is removed unless train.keep_last."""
    closed_loop = closed_loop_enabled(trainer.config)
    final_sr = trainer.latest.get(schema.SUCCESS_RATE) if closed_loop else None
    best_sr = trainer.best_success if final_sr is not None else None
    if final_sr is not None:
        emit(trainer, callback, {schema.SUCCESS_BEST: trainer.best_success, schema.SUCCESS_FINAL: final_sr})
    best = trainer.checkpoints / "best.pt"
    deployable = best if best.exists() else save_deployable(trainer, "final.pt")
    result = TrialResult(
        trainer.step, best_sr, final_sr, best if best.exists() else None, deployable, dict(trainer.latest)
    )
    (workdir / "result.json").write_text(result.to_json())
    if not trainer.config.train.keep_last:
        (trainer.checkpoints / "last.pt").unlink(missing_ok=True)
    return result


def finished_result(config: Config, workdir: Path) -> TrialResult | None:
    """The stored result of a trial that already finished in `workdir` with this config. A
    result whose deployable checkpoint is gone (a sweep moved it to MLflow, and the driver
    stopped before recording it there) is discarded: the trial trains again."""
    path = workdir / "result.json"
    if not path.exists():
        return None
    saved = read_config_file(workdir / "config.yaml")
    check_same_config(saved, config, workdir / "config.yaml")
    result = TrialResult.from_json(path.read_text())
    if not result.deployable.exists():
        path.unlink()
        return None
    return result


# ---- the trial --------------------------------------------------------------------------
def run_trial(config: Config, workdir: Path, callback: Callback | None = None) -> TrialResult:
    """Train `config` in `workdir` (resuming from workdir/checkpoints/last.pt if present)."""
    workdir, receiver, t = Path(workdir), callback or Callback(), config.train
    workdir.mkdir(parents=True, exist_ok=True)
    done = finished_result(config, workdir)
    if done is not None:
        receiver.on_history(read_history(workdir / "metrics.jsonl"))
        return done
    if t.threads:
        torch.set_num_threads(t.threads)
    seed_everything(t.seed)
    store = open_training_store(config)
    train_eps, val_eps = split_episodes(store.n_episodes, config.data.val_fraction)
    trainer = build_trainer(config, store, train_eps, workdir)
    resume(trainer)
    (workdir / "config.yaml").write_text(yaml.safe_dump(config.to_dict(), sort_keys=False))
    loader, val_loader = build_loaders(trainer, store, train_eps, val_eps)
    window, callback = MetricWindow(), Both(MetricsFile(workdir / "metrics.jsonl", trainer.step), receiver)
    if trainer.step > 0:
        receiver.on_history(read_history(workdir / "metrics.jsonl"))  # the lines up to the resumed step
    with TrialEvaluator(config, store, train_eps, val_eps) as evaluator:
        references = evaluator.references() if trainer.step == 0 else {}
        if references:
            emit(trainer, callback, references)
        for batch in loader:
            window.add(train_step(trainer, to_device(batch, trainer.device)))
            if trainer.step % t.log_every == 0 or trainer.step == t.steps:
                log_train_metrics(trainer, window, to_device(batch, trainer.device), val_loader, callback)
            window.exclude(after_step(trainer, evaluator, callback))
    return finish(trainer, callback, workdir)
