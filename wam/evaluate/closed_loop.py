"""Closed-loop success of trained policies: checkpoint or live policy -> actor -> sim rollouts.

Observation history is handled as in training (horizon.obs frames, the first repeated at the
episode start; wam.data.obs.env_obs_to_policy converts them). With eval.workers > 1 the
policy travels to the worker processes as a ShippedPolicy (config + weights file); with
eval.batch > 1 it answers that many episodes in one forward pass (wam.sim.lockstep).
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from wam.config import Config, ConfigError, TaskConfig
from wam.configure import with_values
from wam.evaluate.actors import HeldTouch, LivePolicy, ShippedPolicy
from wam.policies import model_modules
from wam.policies.base import Policy, eval_mode
from wam.shapes import ACTION_DIM
from wam.sim.evaluate import ClosedLoopEvaluator, EvalResult

# Keys `evaluate_checkpoint` may override: where and how long to evaluate, never the policy.
EVAL_OVERRIDABLE = ("task.", "eval.")
WORKER_PRELOAD = ("torch", "wam.data.obs", "wam.evaluate.actors", *model_modules())


class PolicyEvaluator:
    """Evaluates a policy again and again (a training trial's evaluations) with one worker
    pool: each `evaluate(policy)` ships the current weights under a new version. hold_touch:
    its actors see the force fields held at each episode's first reading (actors.HeldTouch)."""

    def __init__(self, config: Config, hold_touch: bool = False):
        self.config, self.hold_touch = config, hold_touch
        self.closed_loop = ClosedLoopEvaluator(config, config.horizon.execute, config.horizon.obs, WORKER_PRELOAD)
        self._tmp: tempfile.TemporaryDirectory | None = None
        self._version = 0

    def __enter__(self) -> PolicyEvaluator:
        self.closed_loop.__enter__()
        self._tmp = tempfile.TemporaryDirectory(prefix="wam-eval-")
        return self

    def __exit__(self, *exc: Any) -> None:
        self.closed_loop.__exit__(*exc)
        if self._tmp is not None:
            self._tmp.cleanup()

    def evaluate(self, policy: Any, step: int | None = None, video_path: str | Path | None = None) -> EvalResult:
        """Success rate of `policy` (put in eval mode for the call) over eval.episodes episodes.

        A sampling policy's noise comes from torch's generators forked and seeded with eval.seed,
        so every evaluation of the same weights draws the same noise, and the caller's stream
        (a training trial's) goes on as if no evaluation had run, whatever eval.batch or
        eval.workers (the keys outside a trial's identity, wam.config.RESULT_NEUTRAL_KEYS)."""
        if self.closed_loop.batch > 1:
            check_lockstep(policy, self.closed_loop.batch)
        with eval_mode(policy, seed=self.config.eval.seed):
            factory: ShippedPolicy | LivePolicy
            if self.closed_loop.parallel:
                assert self._tmp is not None  # made by __enter__ for the worker pool
                self._version += 1
                path = Path(self._tmp.name) / "policy_state.pt"
                factory = ShippedPolicy.save(policy, self.config, path, self._version)
            else:
                factory = LivePolicy(policy, self.config)
            return self.closed_loop.evaluate(HeldTouch(factory) if self.hold_touch else factory, step, video_path)


def check_lockstep(policy: Any, batch: int) -> None:
    """ValueError for a policy that keeps per-episode state (it overrides Policy.reset): in
    lockstep (`batch` > 1 episodes at a time, wam.sim.lockstep) its episodes would interleave."""
    if type(policy).reset is not Policy.reset:
        raise ValueError(
            f"eval.batch = {batch} runs episodes interleaved, but {type(policy).__name__} "
            "keeps per-episode state (it overrides Policy.reset): evaluate it with eval.batch = 1"
        )


def evaluate_policy(
    policy: Any,
    config: Config,
    step: int | None = None,
    video_path: str | Path | None = None,
    hold_touch: bool = False,
) -> EvalResult:
    """Success rate of `policy` over eval.episodes episodes (one evaluation)."""
    with PolicyEvaluator(config, hold_touch) as evaluator:
        return evaluator.evaluate(policy, step, video_path)


def with_eval_overrides(config: Config, overrides: dict[str, Any], source: str) -> Config:
    """`config` with task.* / eval.* keys replaced; any other key is a ConfigError."""
    bad = [k for k in overrides if not k.startswith(EVAL_OVERRIDABLE)]
    if bad:
        raise ConfigError(
            f"{source}: cannot override {bad} at evaluation; only task.* and eval.* "
            "keys describe the evaluation (the rest is the trained policy)"
        )
    return with_values(config, overrides, source)


def check_policy_fits(config: Config, task: TaskConfig, image_size: int, source: str) -> None:
    """Raise ValueError naming both sides unless the task's observations/actions fit `config`."""
    from wam.sim import make_env

    env = make_env(task, image_size)
    try:
        obs = env.reset(0)
        action_dim = int(getattr(env, "action_dim", ACTION_DIM))
    finally:
        env.close()
    wants = {
        "image": (3, config.obs.image_size, config.obs.image_size),
        "proprio": (config.obs.proprio_dim,),
        "action": (config.action.dim,),
    }
    gives = {"image": tuple(obs["image"].shape), "proprio": tuple(obs["proprio"].shape), "action": (action_dim,)}
    if wants != gives:
        raise ValueError(
            f"{source} does not fit task '{task.name}': the policy expects "
            f"{_shapes(wants)}, the task at image size {image_size} gives {_shapes(gives)}"
        )


def _shapes(shapes: dict[str, tuple[int, ...]]) -> str:
    return ", ".join(f"{k} {v}" for k, v in shapes.items())


def evaluate_checkpoint(
    path: str | Path,
    overrides: dict[str, Any] | None = None,
    image_size: int | None = None,
    video_path: str | Path | None = None,
    hold_touch: bool = False,
) -> EvalResult:
    """`wam eval`: load a checkpoint, apply task.* / eval.* overrides, check shapes, evaluate.

    image_size: the env's image side (default: the checkpoint's obs.image_size). hold_touch:
    the policy sees the force fields held at each episode's first reading.
    """
    from wam.checkpoint import load_policy

    policy = load_policy(Path(path))
    config = with_eval_overrides(policy.config, overrides or {}, f"checkpoint {path}")
    check_policy_fits(config, config.task, image_size or config.obs.image_size, f"checkpoint {path}")
    return evaluate_policy(policy, config, video_path=video_path, hold_touch=hold_touch)
