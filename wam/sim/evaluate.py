"""Closed-loop evaluation: the success rate of a policy, a checkpoint or any actor on a task.

Episode i starts from env.reset(eval.seed + i), the same starts for every policy. With
eval.workers > 1 the episodes run in worker processes (forkserver); a policy travels to them as
(config dict, state_dict bytes) and is rebuilt there with wam.make_policy, one torch thread
per worker. Observation history is handled as in training (horizon.obs frames, the first
repeated at the episode start; wam.data.obs.env_obs_to_policy converts them).
"""

from __future__ import annotations

import contextlib
import math
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from wam.config import Config, ConfigError, TaskConfig, apply_delta, build_config
from wam.sim.rollout import ACTION_DIM, ActFn, ActorFactory, EpisodeJob, EpisodeResult, EpisodeRunner
from wam.sim.video import check_video_path, write_video

# Keys `evaluate_checkpoint` may override: where and how long to evaluate, never the policy.
EVAL_OVERRIDABLE = ("task.", "eval.")


@dataclass
class EvalResult:
    """success_rate in 0..1 (NaN for zero episodes); mean_length in control steps."""

    success_rate: float
    mean_length: float
    episodes: list[EpisodeResult]
    step: int | None = None
    video_path: Path | None = None

    @classmethod
    def from_episodes(cls, episodes: list[EpisodeResult], step: int | None = None) -> "EvalResult":
        n = len(episodes)
        rate = sum(e.success for e in episodes) / n if n else math.nan
        length = sum(e.length for e in episodes) / n if n else math.nan
        return cls(success_rate=rate, mean_length=length, episodes=episodes, step=step)

    def summary(self) -> str:
        """One line, e.g. 'success 9/10 = 0.90, mean length 63.2 steps; failures: ...'."""
        n_ok = sum(e.success for e in self.episodes)
        text = (f"success {n_ok}/{len(self.episodes)} = {self.success_rate:.2f}, "
                f"mean length {self.mean_length:.1f} steps")
        reasons = sorted({e.failure for e in self.episodes if e.failure})
        return text + (f"; failures: {' | '.join(reasons)}" if reasons else "")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: everything but video frames and recorded steps."""
        episodes = [{k: v for k, v in asdict(e).items() if k not in ("frames", "steps")}
                    for e in self.episodes]
        return {"success_rate": self.success_rate, "mean_length": self.mean_length,
                "step": self.step, "video_path": str(self.video_path) if self.video_path else None,
                "episodes": episodes}


# ---- actors: (env, seed) -> act_fn factories, picklable -------------------------------------

@dataclass(frozen=True)
class ZeroPolicy:
    """A chunk of all-zero actions: no motion, gripper target 0 m (closed). A sanity floor."""

    horizon: int
    action_dim: int = ACTION_DIM

    def __call__(self, env: Any, seed: int) -> ActFn:
        chunk = np.zeros((self.horizon, self.action_dim), dtype=np.float32)
        return lambda history: chunk


@dataclass(frozen=True)
class ExpertPolicy:
    """The task's scripted expert (privileged state), one action per call; run with execute=1.

    Its exploration noise draws from an RNG seeded by the episode seed, so episodes repeat.
    """

    noise: float = 0.0

    def __call__(self, env: Any, seed: int) -> ActFn:
        return _ExpertActor(env, self.noise, np.random.default_rng([seed, 1]))


class _ExpertActor:
    def __init__(self, env: Any, noise: float, rng: np.random.Generator):
        self.env, self.noise, self.rng = env, noise, rng
        self._expert: Any = None

    def __call__(self, history: dict[str, np.ndarray]) -> np.ndarray:
        if self._expert is None:  # built at the first call, after env.reset
            from wam.sim import make_expert

            self._expert = make_expert(self.env, noise=self.noise, rng=self.rng)
        return np.asarray(self._expert.act(history), dtype=np.float32)[None]


class _LivePolicy:
    """Runs a policy object in this process, on its own device."""

    def __init__(self, policy: Any, config: Config):
        self.policy, self.config = policy, config

    def __call__(self, env: Any, seed: int) -> ActFn:
        return self.act

    def act(self, history: dict[str, np.ndarray]) -> np.ndarray:
        import torch

        from wam.data.obs import env_obs_to_policy

        device = next(self.policy.parameters()).device
        obs = {k: v.to(device) for k, v in env_obs_to_policy(history, self.config).items()}
        with torch.inference_mode():
            chunk = self.policy.predict_action_chunk(obs)  # (1, H, A)
        return chunk[0].float().cpu().numpy()


class _ShippedPolicy:
    """A policy as (config dict, state_dict file), rebuilt once in each worker process.

    The weights go through a file (workers memory-map it) rather than each worker's pipe:
    a cpu_small Agile-WAM state is ~200 MB.
    """

    def __init__(self, config: dict[str, Any], state_path: Path):
        self.config, self.state_path = config, state_path
        self._live: _LivePolicy | None = None

    @classmethod
    def of(cls, policy: Any, config: Config, directory: Path) -> "_ShippedPolicy":
        import torch

        path = directory / "policy_state.pt"
        torch.save({k: v.detach().cpu() for k, v in policy.state_dict().items()}, path)
        return cls(config.to_dict(), path)

    def __getstate__(self) -> dict[str, Any]:
        return {"config": self.config, "state_path": self.state_path, "_live": None}

    def __call__(self, env: Any, seed: int) -> ActFn:
        if self._live is None:
            import torch

            from wam.policies import make_policy

            config = build_config(self.config, "<shipped policy config>")
            policy = make_policy(config)
            policy.load_state_dict(torch.load(self.state_path, weights_only=True, mmap=True))
            self._live = _LivePolicy(policy.eval(), config)
        return self._live.act


# ---- evaluation entry points ------------------------------------------------------------------

def eval_seeds(config: Config) -> list[int]:
    """eval.seed + i for i < eval.episodes."""
    return [config.eval.seed + i for i in range(config.eval.episodes)]


def run_eval(factory: ActorFactory, config: Config, execute: int, n_obs: int,
             step: int | None = None, video_path: str | Path | None = None) -> EvalResult:
    """eval.episodes episodes of `factory`'s actors; video of the first if eval.video or a path."""
    video_path = check_video_path(video_path) if video_path is not None else None
    seeds = eval_seeds(config)
    job = EpisodeJob(task=config.task.model_dump(), image_size=config.obs.image_size,
                     factory=factory, execute=execute, max_steps=config.task.max_steps, n_obs=n_obs)
    record = config.eval.video or video_path is not None
    with EpisodeRunner(job, min(config.eval.workers, max(1, len(seeds)))) as runner:
        result = EvalResult.from_episodes(runner.map(seeds, video_first=record), step)
    if video_path is not None and result.episodes:
        result.video_path = write_video(result.episodes[0].frames, video_path, config.task.control_hz)
    return result


@contextlib.contextmanager
def _eval_mode(policy: Any) -> Iterator[None]:
    was_training = policy.training
    policy.eval()
    try:
        yield
    finally:
        policy.train(was_training)


def evaluate_policy(policy: Any, config: Config, step: int | None = None,
                    video_path: str | Path | None = None) -> EvalResult:
    """Success rate of `policy` over eval.episodes episodes (training calls this every eval.every).

    With eval.video the first episode's frames are kept in result.episodes[0].frames and, if
    `video_path` (.gif, or .mp4 with imageio-ffmpeg) is given, written there.
    """
    with _eval_mode(policy), tempfile.TemporaryDirectory(prefix="wam-eval-") as tmp:
        parallel = min(config.eval.workers, config.eval.episodes) > 1
        factory = (_ShippedPolicy.of(policy, config, Path(tmp)) if parallel
                   else _LivePolicy(policy, config))
        return run_eval(factory, config, config.horizon.execute, config.horizon.obs, step, video_path)


def evaluate_callable(factory: ActorFactory, config: Config, execute: int | None = None,
                      n_obs: int | None = None, video_path: str | Path | None = None) -> EvalResult:
    """Evaluate any picklable actor factory (ExpertPolicy, ZeroPolicy, ...) like a policy.

    execute / n_obs default to horizon.execute / horizon.obs.
    """
    return run_eval(factory, config, execute or config.horizon.execute,
                    n_obs or config.horizon.obs, None, video_path)


def with_eval_overrides(config: Config, overrides: dict[str, Any], source: str) -> Config:
    """`config` with task.* / eval.* keys replaced; any other key is a ConfigError."""
    bad = [k for k in overrides if not k.startswith(EVAL_OVERRIDABLE)]
    if bad:
        raise ConfigError(f"{source}: cannot override {bad} at evaluation; only task.* and eval.* "
                          "keys describe the evaluation (the rest is the trained policy)")
    tree = config.to_dict()
    apply_delta(tree, overrides, source)
    return build_config(tree, source)


def check_policy_fits(config: Config, task: TaskConfig, image_size: int, source: str) -> None:
    """Raise ValueError naming both sides unless the task's observations/actions fit `config`."""
    from wam.sim import make_env

    env = make_env(task, image_size)
    try:
        obs = env.reset(0)
        action_dim = int(getattr(env, "action_dim", ACTION_DIM))
    finally:
        env.close()
    wants = {"image": (3, config.obs.image_size, config.obs.image_size),
             "proprio": (config.obs.proprio_dim,), "action": (config.action.dim,)}
    gives = {"image": tuple(obs["image"].shape), "proprio": tuple(obs["proprio"].shape),
             "action": (action_dim,)}
    if wants != gives:
        raise ValueError(f"{source} does not fit task '{task.name}': the policy expects "
                         f"{_shapes(wants)}, the task at image size {image_size} gives {_shapes(gives)}")


def _shapes(shapes: dict[str, tuple[int, ...]]) -> str:
    return ", ".join(f"{k} {v}" for k, v in shapes.items())


def evaluate_checkpoint(path: str | Path, overrides: dict[str, Any] | None = None,
                        image_size: int | None = None,
                        video_path: str | Path | None = None) -> EvalResult:
    """`wam eval`: load a checkpoint, apply task.* / eval.* overrides, check shapes, evaluate.

    image_size: the env's image side (default: the checkpoint's obs.image_size).
    """
    from wam.checkpoint import load_policy

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"checkpoint {path}: no such file")
    policy = load_policy(path)
    config = with_eval_overrides(policy.config, overrides or {}, f"checkpoint {path}")
    check_policy_fits(config, config.task, image_size or config.obs.image_size, f"checkpoint {path}")
    return evaluate_policy(policy, config, video_path=video_path)


def evaluate_named(actor: str, config: Config, video_path: str | Path | None = None,
                   noise: float = 0.0) -> EvalResult:
    """`wam eval --expert` (actor "expert") or `--policy zero` (actor "zero") on config's task."""
    if actor == "expert":
        return evaluate_callable(ExpertPolicy(noise), config, execute=1, n_obs=1, video_path=video_path)
    if actor == "zero":
        return evaluate_callable(ZeroPolicy(config.horizon.action, config.action.dim), config,
                                 video_path=video_path)
    raise ValueError(f"unknown actor '{actor}': expected 'expert' or 'zero'")
