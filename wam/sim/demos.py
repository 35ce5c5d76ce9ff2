"""Scripted-expert demonstrations into an EpisodeStore: parallel, resumable, successes only.

Attempt k runs the expert from env.reset(k) (k = 0, 1, 2, ...; evaluation starts at
eval.seed = 100000, so demonstration and evaluation starts never meet). Only successful
attempts are stored; failed ones are discarded and counted. Workers run attempts, the parent
is the single writer and appends in seed order, so the stored seeds are always "the first n
successful attempts": a re-run resumes after the last stored seed and collects only what is
missing, and an interrupted-then-resumed store equals an uninterrupted one.
"""

from __future__ import annotations

import hashlib
import json
import sys
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from wam.config import LATER_KEYS_AT_THEIR_ORIGIN, Config
from wam.data.cache import demo_cache_dir
from wam.data.store import EpisodeStore, StoreError
from wam.locks import exclusive
from wam.sim.evaluate import ExpertPolicy
from wam.sim.rollout import EpisodeJob, EpisodeResult, EpisodeRunner

DEMO_FORMAT = 5  # bump when what a demonstration contains changes; it invalidates the cache
# 2: noisy demonstrations record the expert's clean action (DART)
# 3: TacFF shear split equally between the pads, pressure spread by the indentation alone
# 4: the pads also carry the moment of the held part's contacts (tactile.moment_fields); task.correction
# 5: on `contact` the touch expert shifts by the setting's expected miss at its first rim contact
FIRST_SEED = 0


@dataclass
class CollectResult:
    """episodes: in the store now; new: appended by this call; attempts / discarded: expert
    episodes run by this call / failed ones not stored."""

    path: Path
    episodes: int
    new: int
    attempts: int
    discarded: int

    def summary(self) -> str:
        return (
            f"{self.path}: {self.episodes} episodes ({self.new} new); this run made "
            f"{self.attempts} attempts and discarded {self.discarded} failed ones"
        )


def store_attrs(config: Config, noise: float) -> dict[str, Any]:
    """Group attrs of a demonstration store for `config` (EpisodeStore's required ones + noise)."""
    return {
        "task": config.task.name,
        "image_size": config.obs.image_size,
        "control_hz": config.task.control_hz,
        "proprio_dim": config.obs.proprio_dim,
        "action_dim": config.action.dim,
        "expert_noise": float(noise),
    }


def open_or_create(path: Path, config: Config, noise: float) -> EpisodeStore:
    """The store at `path`, checked against config (StoreError naming the mismatch), or a new one."""
    if not path.exists():
        return EpisodeStore.create(path, store_attrs(config, noise))
    store = EpisodeStore.open(path)
    if store.n_episodes:
        store.validate_for(config)
    wanted = store_attrs(config, noise)
    wrong = {k: (store.attrs.get(k), v) for k, v in wanted.items() if store.attrs.get(k) != v}
    if wrong:
        details = "; ".join(f"attrs.{k} is {got!r}, expected {want!r}" for k, (got, want) in wrong.items())
        raise StoreError(f"episode store {path} cannot be extended with these demonstrations: {details}")
    return store


def _attempts(runner: EpisodeRunner, first_seed: int, budget: int, in_flight: int) -> Iterator[EpisodeResult]:
    """Results of attempts first_seed, first_seed + 1, ... in seed order, `in_flight` ahead."""
    pending: deque = deque()
    next_seed, last_seed = first_seed, first_seed + budget
    while pending or next_seed < last_seed:
        while len(pending) < in_flight and next_seed < last_seed:
            pending.append(runner.submit(next_seed))
            next_seed += 1
        yield runner.result(pending.popleft())


def collect_demos(
    config: Config,
    out_path: str | Path,
    n: int,
    workers: int = 1,
    noise: float = 0.0,
    progress: bool = True,
    max_attempts: int | None = None,
    first_seed: int = FIRST_SEED,
) -> CollectResult:
    """Make the store at out_path hold n successful expert episodes of config's task.

    Episodes already there are kept; only the missing ones are collected. A new store's
    attempts start at first_seed (0: training demonstrations; a benchmark measuring the experts
    starts where they were not tuned). An flock on
    "<out_path>.lock" makes a concurrent collector (a parallel trial's ensure_demos, a second
    `wam demos collect`) wait and then find the store complete, instead of double-writing.
    max_attempts (default 3 * missing + 10) bounds this call's attempts; falling short is a
    RuntimeError that says how many succeeded (the store keeps them, a re-run continues).
    """
    path = Path(out_path)
    with exclusive(path.with_name(path.name + ".lock")):
        return _collect(config, path, n, workers, noise, progress, max_attempts, first_seed)


def _collect(
    config: Config,
    path: Path,
    n: int,
    workers: int,
    noise: float,
    progress: bool,
    max_attempts: int | None,
    first_seed: int,
) -> CollectResult:
    store = open_or_create(path, config, noise)
    missing = n - store.n_episodes
    result = CollectResult(path, store.n_episodes, 0, 0, 0)
    if missing <= 0:
        return result
    first = int(store.seeds.max()) + 1 if store.n_episodes else first_seed
    budget = max_attempts or 3 * missing + 10
    job = EpisodeJob(
        task=config.task.model_dump(),
        image_size=config.obs.image_size,
        factory=ExpertPolicy(noise),
        execute=1,
        max_steps=config.task.max_steps,
        record_steps=True,
    )
    with (
        EpisodeRunner(job, workers) as runner,
        tqdm(total=missing, disable=not progress, desc=f"demos {config.task.name}") as bar,
    ):
        for episode in _attempts(runner, first, budget, 1 if workers <= 1 else 2 * workers):
            result.attempts += 1
            if not episode.success:
                result.discarded += 1
                bar.set_postfix(discarded=result.discarded)
                continue
            assert episode.steps is not None  # the collection's job records every step
            store.append_episode(episode.steps, episode.seed)
            result.new, result.episodes = result.new + 1, result.episodes + 1
            bar.update(1)
            if result.new == missing:
                break
    if result.new < missing:
        raise RuntimeError(
            f"{path}: the {config.task.name} expert succeeded in only {result.new} "
            f"of {result.attempts} attempts, {missing} were needed; the store keeps "
            f"{result.episodes} episodes and a re-run continues after them"
        )
    return result


def demo_cache_key(config: Config) -> str:
    """File name of the cached store: task, image size, demo count, control rate, format version,
    and a hash of every task setting (max_steps, task parameters; a key added later leaves the
    hash alone while it holds its original value, LATER_KEYS_AT_THEIR_ORIGIN) and the shape keys."""
    task = {
        key: value
        for key, value in config.task.model_dump(mode="json").items()
        if LATER_KEYS_AT_THEIR_ORIGIN.get(f"task.{key}", object()) != value
    }
    blob = json.dumps(
        {
            "task": task,
            "proprio_dim": config.obs.proprio_dim,
            "action_dim": config.action.dim,
            "noise_mm": config.data.expert_noise_mm,
            "format": DEMO_FORMAT,
        },
        sort_keys=True,
    )
    digest = hashlib.sha256(blob.encode()).hexdigest()[:10]
    return (
        f"{config.task.name}_{config.obs.image_size}px_{config.data.demos}demos_"
        f"{config.task.control_hz:g}hz_v{DEMO_FORMAT}_{digest}"
    )


def ensure_demos(config: Config, cache_dir: str | Path | None = None) -> Path:
    """Path of a store with data.demos expert demonstrations for config's task, collecting
    (with eval.workers processes) only what the cache lacks."""
    path = demo_cache_dir(cache_dir) / f"{demo_cache_key(config)}.zarr"
    collect_demos(
        config,
        path,
        config.data.demos,
        workers=config.eval.workers,
        noise=config.data.expert_noise_mm / 1000.0,
        progress=sys.stderr.isatty(),
    )
    return path
