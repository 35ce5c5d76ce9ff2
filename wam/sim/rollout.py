"""One closed-loop episode: any act_fn (observation history -> action chunk) in any TaskEnv.

The simulator knows nothing of policies: an expert, a trained policy and a test stub are all
an `act_fn(history) -> chunk`:

    history   the last `n_obs` raw env observations (numpy, env units). n_obs = 1: the
              observation dict itself (image uint8 (3, S, S), tactile_left/right (3, 10, 14) N,
              proprio (P,)). n_obs = T > 1: the same keys with a time axis (T, ...), oldest
              first; at the episode start the first observation is repeated — the padding
              the training sampler uses (wam.data.obs), so `wam.data.obs.env_obs_to_policy`
              turns either form into the policy input.
    chunk     (H, A) float actions, H >= execute; the first `execute` are applied, then the
              act_fn is asked again (receding horizon). An act_fn with a `labels` attribute
              ((H, A), set at each call) has those recorded as the steps' actions instead of
              the executed ones (demonstrations executed with noise, labelled clean).

A chunk that cannot be used — act_fn raised, wrong shape, NaN/inf — ends the episode as a
failure whose `failure` text gives the step and the reason; it never counts as a success.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
from collections import deque
from collections.abc import Callable, Mapping
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from wam.lifeline import exit_with
from wam.shapes import ACTION_DIM
from wam.sim.video import chw_to_hwc

Obs = Mapping[str, np.ndarray]
ActFn = Callable[[Obs], Any]
STEP_KEYS = ("image", "tactile_left", "tactile_right", "proprio")


@dataclass
class EpisodeResult:
    """Outcome of one episode.

    length: control steps executed. failure: None on success, else why it failed.
    final_proprio: (P,) proprio after the last step (a fingerprint for determinism checks).
    frames: (S, S, 3) uint8 images, first observation included, when a video was asked for.
    steps: {image, tactile_left, tactile_right, proprio, action}: (T, ...) arrays of the
    observation before each executed action and that action, when recording was asked for.
    """

    seed: int
    success: bool
    length: int
    failure: str | None = None
    final_proprio: list[float] = field(default_factory=list)
    frames: list[np.ndarray] | None = None
    steps: dict[str, np.ndarray] | None = None


class ChunkError(ValueError):
    """An act_fn output that cannot be executed."""


class History:
    """The last n observations (any dicts of arrays: raw env ones here, policy-unit ones in
    wam.deploy), padded at the episode start by repeating the first; `view()` is the act_fn's
    input: the latest dict for n = 1, else every key stacked (n, ...), oldest first."""

    def __init__(self, first: Obs, n: int):
        self.n = n
        self._frames: deque[Obs] = deque([first] * n, maxlen=n)

    def push(self, obs: Obs) -> None:
        self._frames.append(obs)

    def view(self) -> Obs:
        if self.n == 1:
            return self._frames[-1]
        return {k: np.stack([f[k] for f in self._frames]) for k in self._frames[-1]}


def check_chunk(raw: Any, execute: int, action_dim: int = ACTION_DIM, source: str = "act_fn") -> np.ndarray:
    """`source`'s output -> (H, A) float32 array; ChunkError unless H >= execute, A = action_dim, finite."""
    chunk = np.asarray(raw, dtype=np.float64)
    if chunk.ndim != 2 or chunk.shape[0] < execute or chunk.shape[1] != action_dim:
        raise ChunkError(
            f"{source} returned an array of shape {chunk.shape}, "
            f"expected (H, {action_dim}) with H >= execute = {execute}"
        )
    if not np.isfinite(chunk).all():
        raise ChunkError(f"{source} returned non-finite actions ({int((~np.isfinite(chunk)).sum())} NaN/inf values)")
    return chunk.astype(np.float32)


class _Recorder:
    """Collects per-step observations/actions and/or video frames of one episode."""

    def __init__(self, first: Obs, video: bool, steps: bool):
        self.frames = [chw_to_hwc(first["image"])] if video else None
        self.steps: dict[str, list[np.ndarray]] | None = {k: [] for k in (*STEP_KEYS, "action")} if steps else None

    def record(self, obs_before: Obs, action: np.ndarray, obs_after: Obs) -> None:
        if self.steps is not None:
            for key in STEP_KEYS:
                self.steps[key].append(np.asarray(obs_before[key]))
            self.steps["action"].append(action)
        if self.frames is not None:
            self.frames.append(chw_to_hwc(obs_after["image"]))

    def stacked_steps(self) -> dict[str, np.ndarray] | None:
        if self.steps is None or not self.steps["action"]:
            return None
        return {k: np.stack(v) for k, v in self.steps.items()}


class Episode:
    """One closed-loop episode, advanced a chunk at a time by its caller: `view()` is the act_fn's
    input, `act(chunk, labels)` executes a chunk, `fail(exc)` ends it on an act_fn fault;
    `done` once it succeeded or failed, then `result()`. `rollout` drives one with its act_fn;
    wam.sim.lockstep drives several at once, their act calls batched.
    """

    def __init__(
        self,
        env: Any,
        seed: int,
        execute: int,
        max_steps: int | None = None,
        record_video: bool = False,
        n_obs: int = 1,
        record_steps: bool = False,
        action_dim: int = ACTION_DIM,
    ):
        self.env, self.seed, self.execute, self.action_dim = env, seed, execute, action_dim
        self.max_steps = int(env.time_limit if max_steps is None else max_steps)
        self.obs = env.reset(seed)
        self.history = History(self.obs, n_obs)
        self.recorder = _Recorder(self.obs, record_video, record_steps)
        self.t, self.success = 0, False
        self.failure: str | None = None

    @property
    def done(self) -> bool:
        return self.success or self.failure is not None

    def view(self) -> Obs:
        """The observation history for the next act call (see the module docstring)."""
        return self.history.view()

    def fail(self, exc: Exception) -> None:
        """End the episode: the act_fn raised `exc` (or gave a chunk check_chunk refused)."""
        self.failure = f"act_fn failed at step {self.t}: {type(exc).__name__}: {exc}"

    def act(self, raw: Any, labels: Any = None) -> None:
        """Execute the first `execute` actions of act_fn output `raw` ((H, A)), recording
        `labels` ((H, A), default: the chunk) as the steps' actions; a chunk check_chunk refuses
        fails the episode instead."""
        try:
            chunk = check_chunk(raw, self.execute, self.action_dim)
        except Exception as exc:  # ChunkError, or an output numpy cannot read as an array
            self.fail(exc)
            return
        labels = chunk if labels is None else np.asarray(labels, dtype=np.float32)
        for action, label in zip(chunk[: self.execute], labels):
            next_obs, info = self.env.step(action)
            self.recorder.record(self.obs, label, next_obs)
            self.obs, self.t = next_obs, self.t + 1
            self.history.push(self.obs)
            self.success = bool(info["success"])
            if self.success:
                return
            if info.get("done") or self.t >= self.max_steps:
                self.failure = _end_reason(info, self.t, self.max_steps)
                return

    def step(self, act_fn: ActFn) -> None:
        """Ask `act_fn` once and execute its chunk; any fault of it fails the episode."""
        try:
            raw = act_fn(self.view())
        except Exception as exc:  # any act_fn fault is this episode's failure, never a crash
            self.fail(exc)
            return
        self.act(raw, getattr(act_fn, "labels", None))

    def run(self, act_fn: ActFn) -> EpisodeResult:
        """Step with `act_fn` until the episode is done; its result."""
        while not self.done:
            self.step(act_fn)
        return self.result()

    def result(self) -> EpisodeResult:
        return EpisodeResult(
            seed=self.seed,
            success=self.success,
            length=self.t,
            failure=self.failure,
            final_proprio=[float(x) for x in self.obs["proprio"]],
            frames=self.recorder.frames,
            steps=self.recorder.stacked_steps(),
        )


def rollout(
    env: Any,
    act_fn: ActFn,
    seed: int,
    execute: int,
    max_steps: int | None = None,
    record_video: bool = False,
    n_obs: int = 1,
    record_steps: bool = False,
    action_dim: int = ACTION_DIM,
) -> EpisodeResult:
    """Run one episode from env.reset(seed) until success, env done, or max_steps control steps.

    max_steps defaults to env.time_limit. The episode succeeds iff the env reports
    info["success"]; the first step where it does ends the episode.
    """
    return Episode(env, seed, execute, max_steps, record_video, n_obs, record_steps, action_dim).run(act_fn)


def _end_reason(info: Mapping[str, Any], t: int, max_steps: int) -> str:
    if info.get("failure"):
        return str(info["failure"])
    if t >= max_steps:
        return f"time limit: no success within {max_steps} steps"
    return f"env ended the episode at step {t} without success"


# ---- many episodes: in this process, or a pool with one env per worker process -----------

ActorFactory = Callable[[Any, int], ActFn]  # (env, seed) -> act_fn for that episode


@dataclass(frozen=True)
class EpisodeJob:
    """Everything a worker needs to run episodes; picklable (shipped to the worker processes).

    task: TaskConfig as a dict. factory: called once per episode after nothing else has
    touched the env, so it may build per-episode state (an expert's phase, an RNG); None when
    every submission brings its own (EpisodeRunner.submit(..., factory=...)).
    """

    task: dict[str, Any]
    image_size: int
    factory: ActorFactory | None
    execute: int
    max_steps: int
    n_obs: int = 1
    record_steps: bool = False

    def make_env(self) -> Any:
        from wam.config import TaskConfig
        from wam.sim import make_env

        return make_env(TaskConfig.model_validate(self.task), self.image_size)

    def actor_factory(self, factory: ActorFactory | None) -> ActorFactory:
        """`factory`, else the job's; ValueError when neither is given."""
        factory = factory or self.factory
        if factory is None:
            raise ValueError("EpisodeJob: no actor factory (the job has none and none was given)")
        return factory

    def start(self, env: Any, seed: int, record_video: bool, factory: ActorFactory) -> tuple[ActFn, Episode]:
        """The episode from env.reset(seed) and its act_fn (`factory` called before the reset)."""
        actor = factory(env, seed)
        episode = Episode(env, seed, self.execute, self.max_steps, record_video, self.n_obs, self.record_steps)
        return actor, episode

    def run(
        self, env: Any, seed: int, record_video: bool = False, factory: ActorFactory | None = None
    ) -> EpisodeResult:
        """One episode from env.reset(seed) with `factory`'s actor (default: the job's)."""
        actor, episode = self.start(env, seed, record_video, self.actor_factory(factory))
        return episode.run(actor)


_WORKER: dict[str, Any] = {}  # per worker process: its job and its env
# Workers fork from a forkserver that has imported these once (pybullet, numpy, and what the
# caller adds, e.g. torch and the policy modules): a pool then starts in ~0.2 s instead of
# ~10-15 s of imports per spawned worker on a busy 2-core box. The server starts before any
# torch thread pool exists, so forking from it is safe. It is started once per process, with
# the preload list of the first pool.
SIM_PRELOAD = ("wam.sim", "wam.sim.tasks", "wam.sim.evaluate")


def _mp_context(preload: tuple[str, ...]) -> mp.context.BaseContext:
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(list(dict.fromkeys(SIM_PRELOAD + preload)))
    return ctx


def _worker_init(job: EpisodeJob, caller_pid: int) -> None:
    """A worker's start: it ends with the runner's process (wam.lifeline), runs torch on one
    thread and builds its env."""
    exit_with(caller_pid)
    torch = sys.modules.get("torch")  # preloaded by callers that run torch policies
    if torch is not None:
        torch.set_num_threads(1)  # one intra-op thread per simulator process
    _WORKER.update(job=job, env=job.make_env())


def _worker_run(seed: int, record_video: bool, factory: ActorFactory | None) -> EpisodeResult:
    return _WORKER["job"].run(_WORKER["env"], seed, record_video, factory)


class EpisodeRunner:
    """Runs a job's episodes: in-process for workers = 1, else in `workers` worker processes.

    Use as a context manager; `submit(seed)` returns a Future of an EpisodeResult. Each worker
    builds one env and reuses it (env.reset(seed) fully determines an episode, so results do
    not depend on which worker ran which seed); the pool stays up until the runner closes, so
    one runner can serve many evaluations, each with its own (small, picklable) actor factory.
    A worker that dies raises, never hangs. `preload`: modules the worker processes import
    before they fork (e.g. the policy modules).
    """

    def __init__(self, job: EpisodeJob, workers: int = 1, preload: tuple[str, ...] = ()):
        self.job, self.workers, self.preload = job, max(1, int(workers)), tuple(preload)
        self._pool: ProcessPoolExecutor | None = None
        self._env: Any = None

    def __enter__(self) -> EpisodeRunner:
        if self.workers == 1:
            self._env = self.job.make_env()
        else:
            self._pool = ProcessPoolExecutor(
                self.workers,
                mp_context=_mp_context(self.preload),
                initializer=_worker_init,
                initargs=(self.job, os.getpid()),
            )
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
        if self._env is not None:
            self._env.close()

    def submit(self, seed: int, record_video: bool = False, factory: ActorFactory | None = None) -> Future:
        if self._pool is not None:
            return self._pool.submit(_worker_run, seed, record_video, factory)
        future: Future = Future()
        future.set_result(self.job.run(self._env, seed, record_video, factory))
        return future

    @staticmethod
    def result(future: Future) -> EpisodeResult:
        """future.result(); a dead worker (its traceback is on stderr) becomes a RuntimeError."""
        try:
            return future.result()
        except BrokenProcessPool as exc:
            raise RuntimeError(
                f"an episode worker process died ({exc}); its error is printed "
                "above — rerun with workers=1 to see it in this process"
            ) from None

    def map(self, seeds: list[int], video_first: bool, factory: ActorFactory | None) -> list[EpisodeResult]:
        """EpisodeResults in the order of `seeds`; the first episode recorded as video if asked."""
        futures = [self.submit(s, video_first and i == 0, factory) for i, s in enumerate(seeds)]
        return [self.result(f) for f in futures]
