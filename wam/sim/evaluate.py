"""Closed-loop evaluation of any actor (observation history -> action chunk) on a task.

Episode i starts from env.reset(eval.seed + i), the same starts for every policy. This module
knows nothing of policies: an actor factory ((env, seed) -> act_fn) is all it runs, e.g. the
scripted expert, the zero policy, or a trained policy wrapped by wam.evaluate. With
eval.workers > 1 the episodes run in worker processes (forkserver, wam.sim.rollout); with
eval.batch > 1, that many at a time in lockstep in this process, a policy's calls batched
(wam.sim.lockstep).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wam.config import Config
from wam.shapes import ACTION_DIM
from wam.sim.lockstep import LockstepRunner
from wam.sim.rollout import ActFn, ActorFactory, EpisodeJob, EpisodeResult, EpisodeRunner
from wam.sim.video import check_video_path, write_video


@dataclass
class EvalResult:
    """success_rate in 0..1 (NaN for zero episodes); mean_length in control steps."""

    success_rate: float
    mean_length: float
    episodes: list[EpisodeResult]
    step: int | None = None
    video_path: Path | None = None

    @classmethod
    def from_episodes(cls, episodes: list[EpisodeResult], step: int | None = None) -> EvalResult:
        n = len(episodes)
        rate = sum(e.success for e in episodes) / n if n else math.nan
        length = sum(e.length for e in episodes) / n if n else math.nan
        return cls(success_rate=rate, mean_length=length, episodes=episodes, step=step)

    def summary(self) -> str:
        """One line, e.g. 'success 9/10 = 0.90, mean length 63.2 steps; failures: ...'."""
        n_ok = sum(e.success for e in self.episodes)
        text = (
            f"success {n_ok}/{len(self.episodes)} = {self.success_rate:.2f}, mean length {self.mean_length:.1f} steps"
        )
        reasons = sorted({e.failure for e in self.episodes if e.failure})
        return text + (f"; failures: {' | '.join(reasons)}" if reasons else "")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: everything but video frames and recorded steps."""
        episodes = [{k: v for k, v in asdict(e).items() if k not in ("frames", "steps")} for e in self.episodes]
        return {
            "success_rate": self.success_rate,
            "mean_length": self.mean_length,
            "step": self.step,
            "video_path": str(self.video_path) if self.video_path else None,
            "episodes": episodes,
        }


# ---- actors: (env, seed) -> act_fn factories, picklable -------------------------------------


@dataclass(frozen=True)
class ZeroPolicy:
    """A chunk of all-zero actions: no motion, gripper target 0 m (closed). A sanity floor."""

    horizon: int
    action_dim: int = ACTION_DIM

    def __call__(self, env: Any, seed: int) -> ActFn:
        chunk: np.ndarray = np.zeros((self.horizon, self.action_dim), dtype=np.float32)
        return lambda history: chunk


@dataclass(frozen=True)
class ExpertPolicy:
    """The task's scripted expert (privileged state), one action per call; run with execute=1.

    Its exploration noise draws from np.random.default_rng([seed, 1]) (the episode seed; the
    scene draws from default_rng(seed), a stream of its own), so episodes repeat, and noisy
    demonstrations stored under a cache name stay what a new collection would make.
    """

    noise: float = 0.0

    def __call__(self, env: Any, seed: int) -> ActFn:
        return _ExpertActor(env, self.noise, np.random.default_rng([seed, 1]))


class _ExpertActor:
    """One expert action per call; `labels` holds it without the exploration noise (recorded
    in demonstrations in place of the executed, noisy one)."""

    def __init__(self, env: Any, noise: float, rng: np.random.Generator):
        self.env, self.noise, self.rng = env, noise, rng
        self._expert: Any = None
        self.labels: np.ndarray | None = None

    def __call__(self, history: Mapping[str, np.ndarray]) -> np.ndarray:
        if self._expert is None:  # built at the first call, after env.reset
            from wam.sim import make_expert

            self._expert = make_expert(self.env, noise=self.noise, rng=self.rng)
        executed = np.asarray(self._expert.act(history), dtype=np.float32)[None]
        self.labels = self._expert.clean_action[None]
        return executed


# ---- evaluation entry points ------------------------------------------------------------------


def eval_seeds(config: Config) -> list[int]:
    """eval.seed + i for i < eval.episodes."""
    return [config.eval.seed + i for i in range(config.eval.episodes)]


class ClosedLoopEvaluator:
    """eval.episodes episodes per `evaluate` call, from the seeds `eval_seeds(config)`.

    A context manager: with eval.workers > 1 its worker pool (one env per worker), with
    eval.batch > 1 its lockstep envs, stay up for every call, so a training trial that
    evaluates every eval.every steps starts them once; each call brings its own actor factory
    (e.g. new policy weights). `preload`: modules the worker processes import before forking
    (the policy modules).
    """

    def __init__(self, config: Config, execute: int, n_obs: int, preload: tuple[str, ...] = ()):
        self.config, self.seeds = config, eval_seeds(config)
        job = EpisodeJob(
            task=config.task.model_dump(),
            image_size=config.obs.image_size,
            factory=None,
            execute=execute,
            max_steps=config.task.max_steps,
            n_obs=n_obs,
        )
        self.batch = min(config.eval.batch, max(1, len(self.seeds)))
        self.runner: EpisodeRunner | LockstepRunner = (
            LockstepRunner(job, self.batch)
            if self.batch > 1
            else EpisodeRunner(job, min(config.eval.workers, max(1, len(self.seeds))), preload)
        )

    @property
    def parallel(self) -> bool:
        return self.runner.workers > 1

    def __enter__(self) -> ClosedLoopEvaluator:
        self.runner.__enter__()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.runner.__exit__(*exc)

    def evaluate(
        self, factory: ActorFactory, step: int | None = None, video_path: str | Path | None = None
    ) -> EvalResult:
        """EvalResult of `factory`'s actors; video of the first episode if eval.video or a path."""
        video_path = check_video_path(video_path) if video_path is not None else None
        record = self.config.eval.video or video_path is not None
        result = EvalResult.from_episodes(self.runner.map(self.seeds, record, factory), step)
        if video_path is not None and result.episodes:
            frames = result.episodes[0].frames
            assert frames is not None  # recorded: a video path was given
            result.video_path = write_video(frames, video_path, self.config.task.control_hz)
        return result


def run_eval(
    factory: ActorFactory,
    config: Config,
    execute: int,
    n_obs: int,
    step: int | None = None,
    video_path: str | Path | None = None,
) -> EvalResult:
    """One evaluation of `factory`'s actors (a ClosedLoopEvaluator used once)."""
    with ClosedLoopEvaluator(config, execute, n_obs) as evaluator:
        return evaluator.evaluate(factory, step, video_path)


def evaluate_callable(
    factory: ActorFactory,
    config: Config,
    execute: int | None = None,
    n_obs: int | None = None,
    video_path: str | Path | None = None,
) -> EvalResult:
    """Evaluate any picklable actor factory (ExpertPolicy, ZeroPolicy, ...) like a policy.

    execute / n_obs default to horizon.execute / horizon.obs.
    """
    return run_eval(factory, config, execute or config.horizon.execute, n_obs or config.horizon.obs, None, video_path)


def evaluate_named(actor: str, config: Config, video_path: str | Path | None = None, noise: float = 0.0) -> EvalResult:
    """`wam eval --expert` (actor "expert") or `--policy zero` (actor "zero") on config's task."""
    if actor == "expert":
        return evaluate_callable(ExpertPolicy(noise), config, execute=1, n_obs=1, video_path=video_path)
    if actor == "zero":
        return evaluate_callable(ZeroPolicy(config.horizon.action, config.action.dim), config, video_path=video_path)
    raise ValueError(f"unknown actor '{actor}': expected 'expert' or 'zero'")
