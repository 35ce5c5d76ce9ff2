"""Training trials on the synthetic task: learning, metrics, checkpoints, resume, errors."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch
import yaml
from click.testing import CliRunner

import wam.train
from wam import schema
from wam.checkpoint import read_checkpoint
from wam.configure import load_config
from wam.data.sampler import EpisodeWindows, split_episodes
from wam.data.stats import compute_stats
from wam.data.store import EpisodeStore
from wam.data.synthetic import ensure_synthetic_store, synthetic_attrs, synthetic_episode
from wam.evaluate.offline import chunk_errors, held_out_windows, predict_chunks, reference_metrics
from wam.nn.ema import Ema
from wam.policies import make_policy
from wam.policies.base import OBS_KEYS, Policy, eval_mode
from wam.train import (
    VAL_BATCHES,
    Both,
    Callback,
    MetricsFile,
    MetricWindow,
    NonFiniteLossError,
    action_l1,
    build_loaders,
    build_optimizer,
    build_trainer,
    finished_result,
    load_policy,
    log_train_metrics,
    open_training_store,
    run_trial,
    save_deployable,
    save_last,
    seed_everything,
    to_device,
    train_step,
    validation_loss,
)
from wam.train_cli import train_command

TINY = {
    "task": {"name": "synthetic"},
    "obs": {"image_size": 32},
    "horizon": {"action": 8, "execute": 4, "vis": 4, "tac": 1},
    "model": {
        "velocity_width": 32,
        "velocity_hidden": 64,
        "action_latent_dim": 16,
        "vis_latent_dim": 8,
        "tac_latent_dim": 8,
        "action_ae_hidden": 32,
        "tactile_encoder": "small_cnn",
    },
    "data": {"synthetic_episodes": 6, "synthetic_steps": 20, "val_fraction": 0.0},
    "train": {
        "steps": 24,
        "batch_size": 8,
        "lr": 1e-3,
        "warmup_steps": 3,
        "log_every": 4,
        "checkpoint_every": 10,
        "threads": 1,
        "device": "cpu",
    },
}


def tiny_overrides(**train) -> list[str]:
    flat = [f"{s}.{k}={v}" for s, section in TINY.items() for k, v in section.items()]
    return flat + [f"train.{k}={v}" for k, v in train.items()]


def tiny_config(*overrides: str, **train):
    return load_config(overrides=[*tiny_overrides(**train), *overrides])


class Recorder(Callback):
    def __init__(self, stop_at: int | None = None):
        self.metrics: list[tuple[int, dict[str, float]]] = []
        self.checkpoints: list[tuple[int, Path, bool]] = []
        self.history: list[list] = []  # each on_history call's points, before the metrics it preceded
        self.stop_at = stop_at

    def on_metrics(self, step, metrics):
        self.metrics.append((step, dict(metrics)))

    def on_history(self, points):
        assert not self.metrics, "the history comes before any new point"
        self.history.append(list(points))

    def on_checkpoint(self, step, path, is_best):
        self.checkpoints.append((step, path, is_best))
        if step == self.stop_at:
            raise KeyboardInterrupt("simulated crash after a checkpoint")


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    torch.set_num_threads(1)
    recorder = Recorder()
    workdir = tmp_path_factory.mktemp("trial") / "sweep" / "trial-0"  # folders made as needed
    result = run_trial(tiny_config(), workdir, recorder)
    return result, recorder, workdir


def test_loss_decreases(trained):
    _, recorder, _ = trained
    losses = [m["train/loss"] for _, m in recorder.metrics if "train/loss" in m]
    assert len(losses) == 6 and all(math.isfinite(x) for x in losses)
    assert losses[-1] < 0.7 * losses[0], losses


def test_metric_names_and_steps(trained):
    result, recorder, _ = trained
    expected = {
        "train/loss",
        "train/lr",
        "train/grad_norm",
        "train/action_l1",
        "train/steps_per_s",
        *(f"train/loss_{n}" for n in ("fm", "ae", "act", "vis", "tac", "consistency")),
    }
    (first_step, data), *logged = recorder.metrics
    assert first_step == 0 and set(data) == {schema.DEMO_CONTACT} and 0 <= data[schema.DEMO_CONTACT] <= 1
    assert [s for s, _ in logged] == [4, 8, 12, 16, 20, 24]
    for _, metrics in logged:
        assert set(metrics) == expected  # synthetic: no eval, so no success metrics at all
    assert result.success_rate_best is None and result.success_rate_final is None
    assert result.steps == 24 and set(result.metrics) == expected | {schema.DEMO_CONTACT}


def test_checkpoints_every_n_and_at_the_end(trained):
    result, recorder, workdir = trained
    assert [(s, p.name, b) for s, p, b in recorder.checkpoints] == [
        (10, "last.pt", False),
        (20, "last.pt", False),
        (24, "last.pt", False),
    ]
    assert result.deployable == workdir / "checkpoints" / "final.pt" and result.best_checkpoint is None
    assert not (workdir / "checkpoints" / "last.pt").exists()  # the resume state goes once the trial is done
    checkpoint = read_checkpoint(result.deployable)
    assert checkpoint["step"] == 24 and checkpoint["config"]["train"]["steps"] == 24 and "train" not in checkpoint
    assert not any(k.startswith("targets.") for k in checkpoint["policy"])  # inference weights only


def test_logged_learning_rate_follows_the_warm_up_and_cosine_schedule(trained):
    _, recorder, _ = trained
    config = tiny_config()
    optimizer, scheduler = build_optimizer(make_policy(config), config)
    expected = {}
    for step in range(1, config.train.steps + 1):
        optimizer.step()
        scheduler.step()
        expected[step] = scheduler.get_last_lr()[0]
    logged = {s: m["train/lr"] for s, m in recorder.metrics if "train/lr" in m}
    assert logged == pytest.approx({s: expected[s] for s in logged})
    assert logged[4] > logged[24] and logged[24] == pytest.approx(0.0, abs=1e-12)


def test_metrics_file_has_one_line_per_logged_step(trained):
    _, recorder, workdir = trained
    lines = [json.loads(line) for line in (workdir / "metrics.jsonl").read_text().splitlines()]
    assert [line["step"] for line in lines] == [s for s, _ in recorder.metrics]
    assert lines[-1]["train/loss"] == recorder.metrics[-1][1]["train/loss"]


def test_schedule_warms_up_then_decays_to_zero():
    config = tiny_config(steps=20, warmup_steps=4, lr=0.1)
    optimizer, scheduler = build_optimizer(make_policy(config), config)
    lrs = []
    for _ in range(20):
        lrs.append(optimizer.param_groups[0]["lr"])
        optimizer.step()
        scheduler.step()
    assert lrs[0] == pytest.approx(0.1 / 5) and lrs[4] == pytest.approx(0.1)
    assert all(a < b for a, b in zip(lrs[:4], lrs[1:5])) and all(a > b for a, b in zip(lrs[4:], lrs[5:]))
    assert optimizer.param_groups[0]["lr"] == pytest.approx(0.0, abs=1e-12)


def test_the_action_autoencoder_trains_at_its_multiple_of_the_learning_rate_through_the_schedule():
    """model.action_ae_lr_scale: the autoencoder's group follows the same warm-up and decay at
    10x; at the default 1 the optimiser keeps its one group of every parameter (resumable
    optimiser state)."""
    config = tiny_config("model.action_ae_lr_scale=10", steps=20, warmup_steps=4, lr=0.1)
    policy = make_policy(config)
    optimizer, scheduler = build_optimizer(policy, config)
    rest, ae = optimizer.param_groups
    assert {id(p) for p in ae["params"]} == {id(p) for p in policy.action_ae.parameters()}
    trainable = [p for p in policy.parameters() if p.requires_grad]  # not the EMA target encoders
    assert len(rest["params"]) + len(ae["params"]) == len(trainable)
    for _ in range(12):
        assert ae["lr"] == pytest.approx(10 * rest["lr"]) and rest["lr"] > 0
        optimizer.step()
        scheduler.step()
    default = tiny_config(steps=20, warmup_steps=4, lr=0.1)
    (only,) = build_optimizer(make_policy(default), default)[0].param_groups
    assert len(only["params"]) == len(trainable)


def test_ema_warms_up_and_tracks():
    live = torch.nn.Linear(1, 1, bias=False)
    ema = Ema(live, decay=0.9)
    with torch.no_grad():
        live.weight.fill_(1.0)
        ema.module.weight.fill_(0.0)
    ema.update(live)  # first update: decay min(0.9, 2/11)
    assert float(ema.module.weight) == pytest.approx(1 - 2 / 11)


def test_ema_copy_is_frozen_and_counts_batch_norm_batches():
    """The deployed EMA copy never tracks gradients, and integer buffers (batch norm's batch
    counter) follow the live model exactly instead of being averaged."""
    live = torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.BatchNorm1d(4))
    ema = Ema(live, decay=0.99)
    for _ in range(3):
        live(torch.randn(8, 3))
        ema.update(live)
    assert int(ema.module[1].num_batches_tracked) == 3
    assert not any(p.requires_grad for p in ema.module.parameters())


def test_val_loss_is_the_mean_over_four_held_out_batches():
    """val/loss averages the first four held-out batches (docs/design.md: fixed windows, noise seed 0)."""

    class CountingPolicy(torch.nn.Module):
        def compute_loss(self, batch):
            return batch["x"].float().mean(), {}

    loader = [{"x": torch.full((2,), float(i))} for i in range(10)]
    assert validation_loss(CountingPolicy(), loader, torch.device("cpu")) == pytest.approx((0 + 1 + 2 + 3) / 4)


class ZeroPolicy(Policy):
    """Predicts a chunk of zeros; its loss is one random draw."""

    def __init__(self, config):
        super().__init__(config)
        self.unused = torch.nn.Parameter(torch.zeros(()))  # a policy has parameters

    def compute_loss(self, batch):
        noise = torch.rand(())
        return noise, {}

    def predict_action_chunk(self, obs):
        return torch.zeros(len(obs["proprio"]), self.config.horizon.action, self.config.action.dim)

    def set_normalizer(self, stats):
        pass


def two_sample_batch(action: torch.Tensor, is_pad: torch.Tensor) -> dict[str, torch.Tensor]:
    """A training-layout batch of 2 samples: blank observations, `action` (2, H, A), `is_pad` (2, H)."""
    batch = {"image": torch.zeros(2, 3, 8, 8), "tactile": torch.zeros(2, 3, 10, 14), "proprio": torch.zeros(2, 10)}
    return batch | {"action": action, "action_is_pad": is_pad}


def test_action_l1_is_the_mean_absolute_error_over_valid_steps():
    config = tiny_config()
    H, A = config.horizon.action, config.action.dim
    action = torch.full((2, H, A), 2.0)
    action[1] = -4.0
    is_pad = torch.zeros(2, H, dtype=torch.bool)
    is_pad[1, H // 2 :] = True
    batch = two_sample_batch(action, is_pad)
    valid_1 = H - H // 2
    assert action_l1(ZeroPolicy(config), batch) == pytest.approx((2.0 * H + 4.0 * valid_1) / (H + valid_1))


class DriftingPolicy(ZeroPolicy):
    """A policy with per-episode state: each chunk since `reset` is one further off."""

    def reset(self):
        self.chunks = 0

    def predict_action_chunk(self, obs):
        self.chunks = getattr(self, "chunks", 0) + 1
        return super().predict_action_chunk(obs) + (self.chunks - 1)


def test_action_l1_scores_a_stateful_policy_from_the_start_of_an_episode():
    """Policy.reset marks an episode's start; train/action_l1 is measured from there, not from
    wherever the last chunk left a policy with per-episode state."""
    config = tiny_config()
    H, A = config.horizon.action, config.action.dim
    batch = two_sample_batch(torch.zeros(2, H, A), torch.zeros(2, H, dtype=torch.bool))
    policy = DriftingPolicy(config)
    policy.chunks = 5  # mid-episode
    assert [action_l1(policy, batch) for _ in range(2)] == [0.0, 0.0]


def test_val_loss_is_seeded_and_leaves_the_callers_random_stream_alone():
    loader = [{"x": torch.zeros(1)} for _ in range(4)]
    torch.manual_seed(3)
    expected_next = torch.rand(1)
    torch.manual_seed(3)
    first = validation_loss(ZeroPolicy(tiny_config()), loader, torch.device("cpu"))
    torch.testing.assert_close(torch.rand(1), expected_next)
    assert validation_loss(ZeroPolicy(tiny_config()), loader, torch.device("cpu")) == first
    torch.manual_seed(0)  # the seed: a re-run of a committed study repeats its val/loss to the last digit
    assert first == pytest.approx(sum(float(torch.rand(())) for _ in range(4)) / 4, rel=1e-6)


class NoisyPolicy(ZeroPolicy):
    """Predicts a chunk of uniform draws, as a sampling policy draws its noise."""

    def predict_action_chunk(self, obs):
        return torch.rand(len(obs["proprio"]), self.config.horizon.action, self.config.action.dim)


def test_action_l1_is_scored_on_noise_seeded_zero_and_leaves_the_callers_random_stream_alone():
    config = tiny_config()
    H, A = config.horizon.action, config.action.dim
    batch = two_sample_batch(torch.zeros(2, H, A), torch.zeros(2, H, dtype=torch.bool))
    torch.manual_seed(3)
    expected_next = torch.rand(1)
    torch.manual_seed(3)
    first = action_l1(NoisyPolicy(config), batch)
    torch.testing.assert_close(torch.rand(1), expected_next)
    torch.manual_seed(0)
    assert first == pytest.approx(float(torch.rand(2, H, A).mean()), rel=1e-6)


def test_the_metric_window_averages_since_the_last_log_and_leaves_excluded_time_out(monkeypatch):
    clock = iter([100.0, 110.0, 130.0])  # created, first flush, second flush
    monkeypatch.setattr(wam.train, "time", SimpleNamespace(perf_counter=lambda: next(clock)))  # this module's clock
    window = MetricWindow()
    window.add({"train/loss": 1.0})
    window.add({"train/loss": 3.0})
    window.exclude(6.0)  # e.g. an evaluation
    first = window.flush()
    assert first == {"train/loss": 2.0, "train/steps_per_s": pytest.approx(2 / 4.0)}
    window.add({"train/loss": 5.0})
    assert window.flush() == {"train/loss": 5.0, "train/steps_per_s": pytest.approx(1 / 20.0)}


@pytest.fixture
def clock(monkeypatch) -> list[float]:
    """wam.train's perf_counter reads (and tests move) clock[0]."""
    now = [0.0]
    monkeypatch.setattr(wam.train, "time", SimpleNamespace(perf_counter=lambda: now[0]))
    return now


def test_the_step_rate_leaves_out_the_time_spent_logging(tmp_path, monkeypatch, clock):
    """train/steps_per_s counts training time only: the held-out loss a log computes (here 30 s
    of a scripted clock) is left out of the next window's rate."""
    trainer, batch = small_trainer(tmp_path)

    def slow_validation(policy, loader, device):
        clock[0] += 30.0
        return 1.0

    monkeypatch.setattr(wam.train, "validation_loss", slow_validation)
    window, recorder = MetricWindow(), Recorder()
    for _ in range(2):
        window.add({"train/loss": 1.0})
    clock[0] = 2.0  # two steps in 2 s
    log_train_metrics(trainer, window, batch, val_loader=[], callback=recorder)
    window.add({"train/loss": 1.0})
    clock[0] += 1.0  # one step in 1 s, after the 30 s of validation
    log_train_metrics(trainer, window, batch, val_loader=[], callback=recorder)
    assert [m[schema.STEPS_PER_S] for _, m in recorder.metrics] == [pytest.approx(1.0), pytest.approx(1.0)]


def test_after_step_returns_the_seconds_it_spent(tmp_path, clock):
    """What run_trial leaves out of train/steps_per_s: here 5 s of a scripted clock spent
    writing last.pt."""
    trainer, _ = small_trainer(tmp_path, checkpoint_every=1)

    class SlowSink(Callback):
        def on_checkpoint(self, step, path, is_best):
            clock[0] += 5.0

    clock[0], trainer.step = 100.0, 1
    assert wam.train.after_step(trainer, SimpleNamespace(active=False), SlowSink()) == 5.0


CHECKPOINT_S = 2.0  # wall time the step-2 checkpoint takes (an upload, say)


class SlowCheckpoint(Recorder):
    """Records, and spends CHECKPOINT_S of real time on the checkpoint of step 2."""

    def on_checkpoint(self, step, path, is_best):
        super().on_checkpoint(step, path, is_best)
        if step == 2:
            time.sleep(CHECKPOINT_S)


def test_a_trials_step_rate_leaves_out_the_time_its_checkpoints_take(tmp_path):
    """train/steps_per_s counts training time only: after a checkpoint that took 2 s, the rate
    logged two steps later is still above 1 step/s (two tiny steps take ~0.3 s here)."""
    recorder = SlowCheckpoint()
    run_trial(tiny_config(steps=4, batch_size=2, log_every=2, checkpoint_every=2), tmp_path, recorder)
    rates = {step: m[schema.STEPS_PER_S] for step, m in recorder.metrics if schema.STEPS_PER_S in m}
    assert list(rates) == [2, 4] and rates[4] > 2 / CHECKPOINT_S, rates


def test_train_threads_sets_torchs_thread_count(tmp_path):
    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        run_trial(tiny_config(steps=1, threads=1), tmp_path)
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(threads)


def test_metrics_file_keeps_lines_up_to_the_resumed_step_and_writes_nan(tmp_path):
    path = tmp_path / "metrics.jsonl"
    path.write_text("".join(json.dumps({"step": s, "train/loss": 1.0}) + "\n" for s in (0, 2, 4, 6)) + "\n")
    metrics = MetricsFile(path, start_step=4)
    assert [json.loads(line)["step"] for line in path.read_text().splitlines()] == [0, 2, 4]
    before = schema.now_ms()
    metrics.on_metrics(6, {"val/loss": math.nan})
    last = json.loads(path.read_text().splitlines()[-1])
    assert last["step"] == 6 and math.isnan(last["val/loss"]) and before <= last["time_ms"] <= schema.now_ms()
    assert path.read_text().splitlines()[-1].endswith('"val/loss": NaN}')
    MetricsFile(path, start_step=0)  # a start from scratch (no checkpoint) logs step 0 again: nothing is kept
    assert path.read_text() == ""


def test_both_forwards_metrics_checkpoints_and_history_to_each_callback_in_order(tmp_path):
    first, second = Recorder(), Recorder()
    both = Both(first, second)
    history = [schema.MetricPoint(1, {"a": 0.5}, 1000)]
    both.on_history(history)
    both.on_metrics(3, {"a": 1.0})
    both.on_checkpoint(3, tmp_path / "best.pt", True)
    for r in (first, second):
        assert r.metrics == [(3, {"a": 1.0})] and r.checkpoints == [(3, tmp_path / "best.pt", True)]
        assert r.history == [history]


def small_trainer(tmp_path, **train):
    config = tiny_config(steps=3, **train)
    store = ensure_synthetic_store(config, tmp_path / "data")
    trainer = build_trainer(config, store, list(range(store.n_episodes)), tmp_path)
    batch = torch.utils.data.default_collate([EpisodeWindows(store, config)[i] for i in range(0, 40, 10)])
    return trainer, to_device(batch, trainer.device)


def test_the_trainer_moves_the_policy_and_its_ema_to_the_trainers_device(tmp_path, monkeypatch):
    """On `meta` (a device a CPU-only machine has, standing in for CUDA): every parameter and
    buffer of the policy and of its EMA copy lives on the trainer's device."""
    monkeypatch.setattr(wam.train, "resolve_device", lambda name, source: torch.device("meta"))
    config = tiny_config(steps=3)
    store = ensure_synthetic_store(config, tmp_path / "data")
    trainer = build_trainer(config, store, list(range(store.n_episodes)), tmp_path)
    assert trainer.device == torch.device("meta")
    for module in (trainer.policy, trainer.ema.module):
        assert {t.device.type for t in [*module.parameters(), *module.buffers()]} == {"meta"}


def test_training_batches_for_a_cuda_device_are_pinned_and_the_held_out_ones_never_seeded(tmp_path):
    """The loaders' choices for a CUDA trainer, made without a GPU: pinned host memory for the
    training batches only on CUDA; held-out batches the same whatever the trial's seed, spread
    evenly over the held-out windows (the first and the last included)."""
    held_out = {}
    for seed in (0, 7):
        config = tiny_config("data.val_fraction=0.34", seed=seed)
        store = ensure_synthetic_store(config, tmp_path / "data")
        train_eps, val_eps = split_episodes(store.n_episodes, config.data.val_fraction)
        trainer = build_trainer(config, store, train_eps, tmp_path / f"seed{seed}")
        cpu_loader, held_out[seed] = build_loaders(trainer, store, train_eps, val_eps)
        cuda_loader, _ = build_loaders(dataclasses.replace(trainer, device=torch.device("cuda")), store, train_eps, [])
        assert cuda_loader.pin_memory and not cpu_loader.pin_memory
    batches = list(held_out[0].batch_sampler)
    assert batches == list(held_out[7].batch_sampler)
    picks = [i for batch in batches for i in batch]
    n_windows = len(EpisodeWindows(store, config, val_eps))
    assert len(batches) == VAL_BATCHES and all(len(b) == config.train.batch_size for b in batches)
    assert n_windows > len(picks) and picks[0] == 0 and picks[-1] == n_windows - 1
    assert set(np.diff(picks)) <= {1, 2}, picks  # 32 of 40 windows: gaps of one or two


def store_steps(store: EpisodeStore, episodes) -> set[int]:
    """The store's step indices of `episodes`."""
    return {int(step) for i in episodes for step in range(*store.episode_bounds(i))}


def test_training_windows_lie_only_in_training_episodes_and_the_two_episode_sets_partition_the_store(tmp_path):
    """No held-out step trains: the training loader's windows start at the steps of the training
    episodes (every one of them), the held-out loader's in the held-out ones, and the split's
    two episode sets are disjoint and together the whole store."""
    config = tiny_config("data.val_fraction=0.34")
    store = ensure_synthetic_store(config, tmp_path / "data")
    train_eps, val_eps = split_episodes(store.n_episodes, config.data.val_fraction)
    assert train_eps and val_eps and not set(train_eps) & set(val_eps)
    assert sorted(train_eps + val_eps) == list(range(store.n_episodes))
    loader, held_out = build_loaders(build_trainer(config, store, train_eps, tmp_path), store, train_eps, val_eps)
    assert set(loader.dataset.start_steps.tolist()) == store_steps(store, train_eps)
    assert set(held_out.dataset.start_steps.tolist()) <= store_steps(store, val_eps)


def test_best_pt_is_the_first_evaluation_that_reached_the_highest_success_rate(tmp_path):
    """Evaluations scoring 0.0, 0.6, 0.6, 0.4: eval/success_rate_best reads the highest so far,
    and best.pt is written at the first evaluation of each new best only (a later tie keeps the
    earlier weights)."""
    trainer, _ = small_trainer(tmp_path)
    rates = iter([0.0, 0.6, 0.6, 0.4])

    def scripted(policy, step, video):
        rate = next(rates)
        return {schema.SUCCESS_RATE: rate}, SimpleNamespace(success_rate=rate)

    evaluator, recorder = SimpleNamespace(closed_loop=None, evaluate=scripted), Recorder()
    for step in (1, 2, 3, 4):
        trainer.step = step
        wam.train.evaluate(trainer, evaluator, recorder)
    assert [m[schema.SUCCESS_RATE_BEST] for _, m in recorder.metrics] == [0.0, 0.6, 0.6, 0.6]
    assert [(step, path.name, best) for step, path, best in recorder.checkpoints] == [
        (1, "best.pt", True),
        (2, "best.pt", True),
    ]
    assert read_checkpoint(tmp_path / "checkpoints" / "best.pt")["step"] == 2


def test_a_training_step_moves_the_ema_copy_and_the_policys_target_encoders(tmp_path):
    trainer, batch = small_trainer(tmp_path)
    ema_before = {k: v.clone() for k, v in trainer.ema.module.state_dict().items()}
    targets_before = [p.clone() for p in trainer.policy.targets.parameters()]
    train_step(trainer, batch)
    assert trainer.ema.updates == 1
    assert any(not torch.equal(v, ema_before[k]) for k, v in trainer.ema.module.state_dict().items())
    assert any(not torch.equal(p, q) for p, q in zip(trainer.policy.targets.parameters(), targets_before))


def test_a_training_step_runs_in_training_mode_whatever_mode_it_finds(tmp_path):
    """An evaluation or a callback may leave the policy in eval mode; the next step's forward
    still runs every module as a plain step does (dropout and batch norm in training mode)."""
    trainer, batch = small_trainer(tmp_path)
    seen: list[bool] = []
    hooks = [m.register_forward_pre_hook(lambda m, args: seen.append(m.training)) for m in trainer.policy.modules()]
    modes = []
    for leave_in in (torch.nn.Module.train, torch.nn.Module.eval):
        leave_in(trainer.policy)
        seen.clear()
        train_step(trainer, batch)
        modes.append(list(seen))
    for hook in hooks:
        hook.remove()
    assert any(modes[0]) and modes[1] == modes[0]


def test_a_checkpoint_from_before_a_later_key_resumes_while_the_key_holds_its_origin(tmp_path):
    """A trial killed before `task.ground_pin` existed (its checkpoint's config lacks the key) has
    the same config hash today, so its sweep hands it the old folder: resuming must accept the
    missing key at its origin value (False), and still refuse it at any other."""
    config = load_config("cpu_small")
    saved = config.to_dict()
    del saved["task"]["ground_pin"]
    wam.train.check_same_config(saved, config, tmp_path / "last.pt")
    grounded = config.model_copy(update={"task": config.task.model_copy(update={"ground_pin": True})})
    with pytest.raises(ValueError, match=r"cannot resume, the config changed \(task.ground_pin: False -> True\)"):
        wam.train.check_same_config(saved, grounded, tmp_path / "last.pt")


def test_resuming_from_another_configs_checkpoint_is_refused(tmp_path):
    """An interrupted run's last.pt copied into a fresh workdir (no config.yaml there): the
    checkpoint's own config is compared too."""
    config = tiny_config("train.keep_last=true", steps=4, batch_size=2, log_every=2, checkpoint_every=2)
    with pytest.raises(KeyboardInterrupt):
        run_trial(config, tmp_path / "a", Recorder(stop_at=2))
    (tmp_path / "b" / "checkpoints").mkdir(parents=True)
    shutil.copy2(tmp_path / "a" / "checkpoints" / "last.pt", tmp_path / "b" / "checkpoints" / "last.pt")
    changed = tiny_config("train.keep_last=true", steps=4, batch_size=2, log_every=2, checkpoint_every=2, lr=0.002)
    with pytest.raises(ValueError, match=r"last.pt: cannot resume, the config changed \(train.lr: 0.001 -> 0.002\)"):
        run_trial(changed, tmp_path / "b")


@pytest.mark.parametrize("steps, warmup", [(3, 10), (5, 0), (5, 1)])
def test_schedules_without_room_for_the_warm_up_still_end_at_zero(steps, warmup):
    """Warm-up is cut to steps - 1 (the last step still decays); no warm-up starts at the peak."""
    config = tiny_config(steps=steps, warmup_steps=warmup, lr=0.1)
    optimizer, scheduler = build_optimizer(make_policy(config), config)
    lrs = []
    for _ in range(steps):
        lrs.append(optimizer.param_groups[0]["lr"])
        optimizer.step()
        scheduler.step()
    peak = min(warmup, steps - 1)
    assert lrs[peak] == pytest.approx(0.1) and lrs[0] == pytest.approx(0.1 / (peak + 1))
    assert optimizer.param_groups[0]["lr"] == pytest.approx(0.0, abs=1e-12)


def test_checkpoint_round_trip_gives_identical_predictions(tmp_path):
    torch.set_num_threads(1)
    trainer, batch = small_trainer(tmp_path)
    for _ in range(2):
        train_step(trainer, batch)
    path = save_last(trainer)
    loaded = load_policy(path)
    obs = {k: batch[k] for k in ("image", "tactile", "proprio")}
    assert bool(loaded.normalizer.fitted) and not loaded.training
    assert torch.equal(loaded.predict_action_chunk(obs), trainer.ema.module.predict_action_chunk(obs))


def predicted_chunk(policy: Policy, obs: dict[str, torch.Tensor]) -> torch.Tensor:
    """The chunk `policy` predicts for `obs` from an episode's start, in eval mode, noise seed 0."""
    with eval_mode(policy, seed=0):
        policy.reset()
        return policy.predict_action_chunk(obs)


def test_the_deployable_checkpoint_loads_to_the_ema_modules_predictions_not_the_raw_policys(tmp_path):
    """What best.pt / final.pt deploy (both written by save_deployable) is the EMA policy the trial
    evaluated: after three steps the raw weights predict other chunks, the loaded checkpoint the EMA's."""
    trainer, batch = small_trainer(tmp_path)
    for _ in range(3):
        train_step(trainer, batch)
    obs = {k: batch[k] for k in OBS_KEYS}
    loaded = predicted_chunk(load_policy(save_deployable(trainer, "final.pt")), obs)
    ema, raw = predicted_chunk(trainer.ema.module, obs), predicted_chunk(trainer.policy, obs)
    assert not torch.allclose(raw, ema, atol=1e-4)  # the two weight sets are told apart
    torch.testing.assert_close(loaded, ema, rtol=0, atol=0)


def test_non_finite_loss_names_step_and_terms(tmp_path):
    trainer, batch = small_trainer(tmp_path)
    batch["tactile"] = torch.full_like(batch["tactile"], float("inf"))
    with pytest.raises(NonFiniteLossError, match=r"training step 1: .*non-finite terms: \{'fm'"):
        train_step(trainer, batch)


def test_resume_continues_and_matches_uninterrupted_run(tmp_path):
    torch.set_num_threads(1)
    config = tiny_config("train.keep_last=true", steps=8, batch_size=4, log_every=2, checkpoint_every=4)
    run_trial(config, tmp_path / "a")
    first = Recorder(stop_at=4)
    with pytest.raises(KeyboardInterrupt):
        run_trial(config, tmp_path / "b", first)
    assert first.history == [] and [s for s, _ in first.metrics] == [0, 2, 4]
    resumed = Recorder()
    run_trial(config, tmp_path / "b", resumed)
    assert [s for s, _ in resumed.metrics] == [6, 8]
    # what the first attempt emitted comes back once, as emitted, with the times it was taken
    (history,) = resumed.history
    assert [(p.step, p.values) for p in history] == [(s, pytest.approx(m, nan_ok=True)) for s, m in first.metrics]
    lines = [json.loads(line) for line in (tmp_path / "b" / "metrics.jsonl").read_text().splitlines()]
    assert [p.timestamp_ms for p in history] == [line["time_ms"] for line in lines[:3]]
    assert history[-1].timestamp_ms <= schema.now_ms() and history[0].timestamp_ms > schema.now_ms() - 600_000
    assert [line["step"] for line in lines] == [0, 2, 4, 6, 8]  # the data record once, then each logged step once
    a, b = (read_checkpoint(tmp_path / d / "checkpoints" / "last.pt") for d in ("a", "b"))
    for name, tensor in a["train"]["model"].items():
        assert torch.equal(tensor, b["train"]["model"][name]), name
    for name, tensor in a["policy"].items():
        assert torch.equal(tensor, b["policy"][name]), name
    finished = Recorder()
    again = run_trial(config, tmp_path / "a", finished)  # nothing left to do
    assert (
        again.steps == 8
        and finished.metrics == []
        and again.metrics["train/loss"] == resumed.metrics[-1][1]["train/loss"]
    )
    assert [[p.step for p in points] for points in finished.history] == [[0, 2, 4, 6, 8]]  # all it emitted


def test_resume_refuses_a_changed_config(tmp_path):
    config = tiny_config(steps=1, batch_size=2)
    run_trial(config, tmp_path)
    saved, expected = yaml.safe_load((tmp_path / "config.yaml").read_text()), config.to_dict()
    assert saved == expected
    # sections and keys in the schema's order, as a reader of the trial's folder finds them documented
    assert list(saved) == list(expected) and all(list(saved[k]) == list(expected[k]) for k in expected)
    with pytest.raises(ValueError, match=r"cannot resume, the config changed \(train.lr: 0.001 -> 0.002\)"):
        run_trial(tiny_config(steps=1, batch_size=2, lr=0.002), tmp_path)


def test_cli_trains_a_config_file(tmp_path):
    config_file = tmp_path / "tiny.yaml"
    config_file.write_text(yaml.safe_dump(TINY))
    result = CliRunner().invoke(
        train_command, [str(config_file), "train.steps=2", "train.batch_size=2", "--workdir", str(tmp_path / "run")]
    )
    assert result.exit_code == 0, result.output
    assert (tmp_path / "run" / "checkpoints" / "final.pt").exists() and (tmp_path / "run" / "config.yaml").exists()
    assert "trained 2 steps" in result.output and "train/loss = " in result.output


def test_cli_bad_config_exits_2_with_a_clear_message(tmp_path):
    config_file = tmp_path / "bad.yaml"
    config_file.write_text(yaml.safe_dump({**TINY, "train": {"stepz": 3}}))
    result = CliRunner().invoke(train_command, [str(config_file), "--workdir", str(tmp_path / "run")])
    assert result.exit_code == 2
    assert "unknown key 'train.stepz'" in result.output and str(config_file) in result.output
    assert "Traceback" not in result.output


def test_held_out_episodes_give_val_loss_offline_metrics_and_references(tmp_path):
    recorder = Recorder()
    run_trial(tiny_config("data.val_fraction=0.34", steps=2, batch_size=2, log_every=2), tmp_path, recorder)
    (ref_step, refs), (step, train), (eval_step, held_out) = recorder.metrics
    assert ref_step == 0 and {schema.ref_metric(p, "pos_mm_h") for p in ("const", "nn")} <= set(refs)
    assert step == 2 and math.isfinite(train["val/loss"]) and train["val/loss"] > 0
    assert eval_step == 2 and held_out[schema.val_metric("pos_mm_h")] > 0
    assert {schema.val_metric(n) for n in ("latent_vis_mse", "latent_vis_mse_persist", "latent_tac_mse")} <= set(
        held_out
    )


def peg_config_on_relabelled_store(tmp_path, *overrides: str):
    """A tiny peg-insertion config (1 evaluation episode of 3 steps) whose training data are
    synthetic episodes relabelled as peg insertion."""
    store_path = tmp_path / "store.zarr"
    config = tiny_config(
        "task.name=peg_insertion",
        "eval.episodes=1",
        "task.max_steps=3",
        f"data.path={store_path}",
        *overrides,
        steps=2,
        batch_size=2,
        log_every=1,
    )
    store = EpisodeStore.create(store_path, {**synthetic_attrs(config), "task": "peg_insertion"})
    for seed in range(2):
        store.append_episode(synthetic_episode(np.random.default_rng(seed), 10, 32), seed=seed)
    return config


def test_closed_loop_eval_reports_success_and_writes_best(tmp_path):
    """Real pybullet evaluation (1 short episode) of a policy trained on a relabelled store."""
    torch.set_num_threads(1)
    config = peg_config_on_relabelled_store(tmp_path, "eval.every=2")
    recorder = Recorder()
    result = run_trial(config, tmp_path / "run", recorder)
    assert [(s, p.name, b) for s, p, b in recorder.checkpoints] == [(2, "best.pt", True), (2, "last.pt", False)]
    evals = [m for _, m in recorder.metrics if "eval/success_rate" in m]
    assert len(evals) == 1 and set(evals[0]) == {
        "eval/success_rate",
        "eval/episode_length",
        "eval/episodes",
        "eval/success_rate_best",
    }
    assert recorder.metrics[-1] == (
        2,
        {"success_rate_best": result.success_rate_best, "success_rate_final": result.success_rate_final},
    )
    assert (
        0.0 <= result.success_rate_final <= 1.0
        and result.best_checkpoint == tmp_path / "run" / "checkpoints" / "best.pt"
    )
    assert load_policy(result.best_checkpoint).config.task.name == "peg_insertion"
    assert not (tmp_path / "run" / "videos").exists()  # eval.video is off by default


def test_every_evaluation_records_its_own_video(tmp_path):
    torch.set_num_threads(1)
    config = peg_config_on_relabelled_store(tmp_path, "eval.every=1", "eval.video=true")
    run_trial(config, tmp_path / "run", Recorder())
    assert sorted(p.name for p in (tmp_path / "run" / "videos").iterdir()) == ["eval_000001.gif", "eval_000002.gif"]


def test_cli_prints_evaluation_lines_and_logs_to_mlflow(tmp_path):
    """Stand-alone `wam train`: evaluation lines on stderr (not a terminal here), metrics.jsonl,
    and with --tracking-uri a FINISHED trial run holding the metrics and the deployable checkpoint."""
    from mlflow.tracking import MlflowClient

    config_file = tmp_path / "tiny.yaml"
    config_file.write_text(yaml.safe_dump(TINY))
    store = f"sqlite:///{tmp_path / 'mlflow.db'}"
    result = CliRunner().invoke(
        train_command,
        [
            str(config_file),
            "train.steps=4",
            "train.batch_size=2",
            "data.val_fraction=0.34",
            "eval.every=2",
            "--workdir",
            str(tmp_path / "run"),
            "--tracking-uri",
            store,
            "--experiment",
            "solo",
        ],
    )
    assert result.exit_code == 0, result.output
    lines = [line for line in result.output.splitlines() if line.startswith("step ")]
    assert [line.split(":")[0] for line in lines] == ["step 0", "step 2", "step 4"]  # references, then evaluations
    assert "ref/const/pos_mm_h=" in lines[0] and "val/pos_mm_h=" in lines[1]
    logged = [json.loads(line)["step"] for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert logged == [0, 2, 4, 4]  # references, evaluation, training metrics, evaluation
    client = MlflowClient(store)
    (run,) = client.search_runs([client.get_experiment_by_name("solo").experiment_id])
    assert run.info.status == "FINISHED" and run.data.tags[schema.ROLE] == schema.ROLE_TRIAL
    assert [m.step for m in client.get_metric_history(run.info.run_id, schema.val_metric("pos_mm_h"))] == [2, 4]
    assert [a.path for a in client.list_artifacts(run.info.run_id, "checkpoints")] == ["checkpoints/final.pt"]


def test_cli_rerun_into_a_new_mlflow_run_logs_what_the_workdir_trained_before_with_its_times(tmp_path):
    """A trial trained without tracking (or by a `wam train` killed after a checkpoint), run
    again with --tracking-uri: the new run holds every point of metrics.jsonl, taken when the
    first run took it, not only what the second run trains."""
    from mlflow.tracking import MlflowClient

    config_file = tmp_path / "tiny.yaml"
    config_file.write_text(yaml.safe_dump(TINY))
    args = [str(config_file), "train.steps=4", "train.batch_size=2", "eval.every=2", "--workdir", str(tmp_path / "run")]
    assert CliRunner().invoke(train_command, args).exit_code == 0
    store = f"sqlite:///{tmp_path / 'mlflow.db'}"
    again = CliRunner().invoke(train_command, [*args, "--tracking-uri", store, "--experiment", "later"])
    assert again.exit_code == 0, again.output
    client = MlflowClient(store)
    (run,) = client.search_runs([client.get_experiment_by_name("later").experiment_id])
    lines = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    for key in (schema.ref_metric("const", "pos_mm_h"), schema.val_metric("pos_mm_h"), schema.TRAIN_LOSS):
        logged = [(m.step, m.timestamp, m.value) for m in client.get_metric_history(run.info.run_id, key)]
        assert sorted(logged) == [(line["step"], line["time_ms"], line[key]) for line in lines if key in line], key
    assert lines[-1]["time_ms"] < run.info.start_time  # taken by the first run, before this one began


def test_grad_clip_bounds_the_step_the_weights_take(tmp_path):
    """One step on the same batch with train.grad_clip=1e-9 and with the default 1.0.
    AdamW divides by the gradient's own scale, so a clipped gradient still steps ~lr unless
    it is clipped below Adam's eps (1e-8): then the step is only a small fraction of lr.
    Checks: clipped to 1e-9 no trainable weight moves by lr/10, at 1.0 some move by about
    lr, and train/grad_norm reports the norm before clipping (far above 1e-9)."""
    torch.set_num_threads(1)
    largest, grad_norm = {}, {}
    for clip in (1e-9, 1.0):
        torch.manual_seed(0)  # the same initial weights
        trainer, batch = small_trainer(tmp_path / f"clip{clip}", grad_clip=clip)
        lr = trainer.optimizer.param_groups[0]["lr"]
        weights = [p for p in trainer.policy.parameters() if p.requires_grad]
        before = [w.detach().clone() for w in weights]
        grad_norm[clip] = train_step(trainer, batch)[schema.GRAD_NORM]
        largest[clip] = max(float((w - b).abs().max()) for w, b in zip(weights, before))
    assert largest[1e-9] < 0.1 * lr < 0.5 * lr < largest[1.0], (largest, lr)
    assert grad_norm[1e-9] == pytest.approx(grad_norm[1.0]) and grad_norm[1e-9] > 1e-3


def test_a_finished_trial_is_not_trained_again_unless_its_deployable_checkpoint_is_gone(tmp_path):
    """A rerun in the same folder returns the stored result; once the deployable checkpoint is
    gone (a sweep moved it to MLflow but stopped before recording it) the trial trains again."""
    torch.set_num_threads(1)
    config = tiny_config(steps=4, batch_size=4, log_every=2, checkpoint_every=4)
    first = run_trial(config, tmp_path / "w")
    again = Recorder()
    assert run_trial(config, tmp_path / "w", again) == first and again.metrics == []
    first.deployable.unlink()
    assert finished_result(config, tmp_path / "w") is None
    assert not (tmp_path / "w" / "result.json").exists()  # discarded: a retrain stopped early cannot return it
    retrained = Recorder()
    result = run_trial(config, tmp_path / "w", retrained)
    assert [s for s, _ in retrained.metrics][-1] == 4 and result.deployable.exists()


def test_seed_everything_seeds_pythons_numpys_and_torchs_global_generators():
    """Libraries that draw from the global generators (ours use their own) repeat too."""
    import random

    def draws() -> tuple[float, float, float]:
        return random.random(), float(np.random.rand()), float(torch.rand(()))

    seed_everything(5)
    first = draws()
    seed_everything(5)
    assert draws() == first
    seed_everything(6)
    assert all(a != b for a, b in zip(draws(), first))


# ---- invariants of a trial with held-out episodes ----------------------------------------
HELD_OUT_STEPS, LOG_EVERY, EVAL_EVERY = 7, 3, 2  # cadences that divide neither each other nor the length


@pytest.fixture(scope="module")
def held_out_trial(tmp_path_factory):
    """(config, result, recorder) of a 7-step trial with two held-out episodes, its training
    metrics every 3 steps and its evaluation every 2."""
    torch.set_num_threads(1)
    config = tiny_config(
        "data.val_fraction=0.34", f"eval.every={EVAL_EVERY}", steps=HELD_OUT_STEPS, log_every=LOG_EVERY, batch_size=4
    )
    recorder = Recorder()
    result = run_trial(config, tmp_path_factory.mktemp("held_out") / "run", recorder)
    return config, result, recorder


def split_of(config) -> tuple[EpisodeStore, list[int], list[int]]:
    """The trial's store and its (training, held-out) episodes."""
    store = open_training_store(config)
    return store, *split_episodes(store.n_episodes, config.data.val_fraction)


def every_and_last(every: int) -> list[int]:
    """Every `every` steps of the held-out trial, and its last step."""
    return sorted({*range(every, HELD_OUT_STEPS + 1, every), HELD_OUT_STEPS})


def documented_steps(key: str) -> list[int]:
    """The steps of the held-out trial at which metric `key` is to be logged."""
    if key.startswith(("ref/", "data/")):
        return [0]  # once, before training
    if key.startswith("val/") and key != schema.VAL_LOSS:
        return every_and_last(EVAL_EVERY)  # the held-out evaluation
    return every_and_last(LOG_EVERY)  # train/* and val/loss


def test_each_metric_is_logged_at_the_steps_its_cadence_names(held_out_trial):
    """train/* and val/loss every train.log_every steps and at the last (3, 6, 7); the held-out
    chunk errors every eval.every steps and at the last (2, 4, 6, 7); the data record and the
    references once, at step 0."""
    _, _, recorder = held_out_trial
    steps: dict[str, list[int]] = {}
    for step, metrics in recorder.metrics:
        for key in metrics:
            steps.setdefault(key, []).append(step)
    assert {schema.TRAIN_LOSS, schema.VAL_LOSS, schema.val_metric("pos_mm_h"), schema.DEMO_CONTACT} <= set(steps)
    assert steps == {key: documented_steps(key) for key in steps}


def test_the_held_out_errors_of_the_last_evaluation_are_the_deployable_checkpoints(held_out_trial):
    """The numbers a trial reports are the model it ships: the chunk errors logged at the last
    step equal those of final.pt, loaded on its own, on the held-out windows."""
    config, result, recorder = held_out_trial
    store, _, val_eps = split_of(config)
    held = held_out_windows(store, config, val_eps)
    shipped = chunk_errors(predict_chunks(load_policy(result.deployable), held), held, config.horizon.execute)
    last = {k: v for step, m in recorder.metrics if step == HELD_OUT_STEPS for k, v in m.items()}
    logged = {k: last[schema.val_metric(k)] for k in shipped}
    assert set(shipped) == set(schema.OFFLINE_METRICS) and logged == pytest.approx(shipped, rel=1e-6)


def fitted_normaliser(config, store: EpisodeStore, episodes) -> dict[str, torch.Tensor]:
    """The normaliser state a fresh policy of `config` gets from the stats of `episodes`."""
    policy = make_policy(config)
    policy.set_normalizer(compute_stats(store, config, episodes))
    return policy.normalizer.state_dict()


def test_a_trials_normaliser_is_fitted_on_its_training_episodes_only(held_out_trial):
    """Statistics come from the training episodes only: the deployed normaliser is the one the
    training split gives, and the held-out episodes would have changed it."""
    config, result, _ = held_out_trial
    store, train_eps, _ = split_of(config)
    deployed = load_policy(result.deployable).normalizer.state_dict()
    train_only, everything = fitted_normaliser(config, store, train_eps), fitted_normaliser(config, store, None)
    assert any(not torch.equal(train_only[k], everything[k]) for k in train_only)
    assert all(torch.equal(deployed[k], train_only[k]) for k in train_only)


def test_the_reference_predictors_know_only_the_training_episodes(held_out_trial):
    """ref/<predictor>/<metric>, logged at step 0, are the references built from the training
    episodes alone (a nearest neighbour among the held-out windows would find each exactly)."""
    config, _, recorder = held_out_trial
    store, train_eps, val_eps = split_of(config)
    refs = reference_metrics(store, config, train_eps, held_out_windows(store, config, val_eps))
    expected = {schema.ref_metric(name, k): v for name, metrics in refs.items() for k, v in metrics.items()}
    (step, logged), *_ = recorder.metrics
    assert step == 0 and expected[schema.ref_metric("nn", "pos_mm_h")] > 0
    assert {k: logged[k] for k in expected} == pytest.approx(expected, rel=1e-6)
