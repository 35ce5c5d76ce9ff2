"""What a training trial measures at each evaluation step, for every policy family.

- closed loop (tasks with a simulator, eval.every > 0 and eval.episodes > 0): success rate,
  mean episode length and the number of rollouts, from the same seeds every time, with one
  worker pool for the whole trial (wam.evaluate.closed_loop.PolicyEvaluator);
- held out (whenever the store has held-out episodes, data.val_fraction > 0): the offline
  chunk errors of wam.evaluate.offline, plus the family's own (future-latent errors for
  Agile-WAM); the reference predictors' values once per trial, at step 0.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from wam import schema
from wam.config import NO_SIMULATOR_TASKS, Config
from wam.data.store import EpisodeStore
from wam.evaluate import offline
from wam.evaluate.closed_loop import PolicyEvaluator
from wam.sim.evaluate import EvalResult


def closed_loop_enabled(config: Config) -> bool:
    return config.eval.every > 0 and config.eval.episodes > 0 and config.task.name not in NO_SIMULATOR_TASKS


def evaluation_due(config: Config, step: int) -> bool:
    """Evaluate at every eval.every steps and at the last step (eval.every = 0: never)."""
    every = config.eval.every
    return every > 0 and (step % every == 0 or step == config.train.steps)


class TrialEvaluator:
    """Context manager over a trial: `references()` once, `evaluate(policy, step)` at each
    evaluation step -> (metrics, EvalResult or None)."""

    def __init__(self, config: Config, store: EpisodeStore, train_episodes: Sequence[int], val_episodes: Sequence[int]):
        self.config, self.store, self.train_episodes = config, store, list(train_episodes)
        self.held_out = offline.held_out_windows(store, config, val_episodes)
        self.closed_loop = PolicyEvaluator(config) if closed_loop_enabled(config) else None

    @property
    def active(self) -> bool:
        """Whether an evaluation step measures anything (held-out episodes or a simulator)."""
        return self.held_out is not None or self.closed_loop is not None

    def __enter__(self) -> TrialEvaluator:
        if self.closed_loop is not None:
            self.closed_loop.__enter__()
        return self

    def __exit__(self, *exc: Any) -> None:
        if self.closed_loop is not None:
            self.closed_loop.__exit__(*exc)

    def references(self) -> dict[str, float]:
        """Logged once: the demonstrations' contact share (schema.DEMO_CONTACT) and
        ref/<predictor>/<metric> of the reference predictors on the held-out windows."""
        out = {schema.DEMO_CONTACT: offline.contact_fraction(self.store)}
        if self.held_out is not None:
            refs = offline.reference_metrics(self.store, self.config, self.train_episodes, self.held_out)
            out.update({schema.ref_metric(name, k): v for name, metrics in refs.items() for k, v in metrics.items()})
        return out

    def evaluate(
        self, policy: Any, step: int, video_path: Path | None = None
    ) -> tuple[dict[str, float], EvalResult | None]:
        """Held-out and closed-loop metrics of `policy` at training step `step`."""
        metrics: dict[str, float] = {}
        if self.held_out is not None:
            scores = offline.policy_metrics(policy, self.held_out, self.config)
            metrics.update({schema.val_metric(k): v for k, v in scores.items()})
        result = None
        if self.closed_loop is not None:
            result = self.closed_loop.evaluate(policy, step, video_path)
            metrics.update(
                {
                    schema.SUCCESS_RATE: result.success_rate,
                    schema.EPISODE_LENGTH: result.mean_length,
                    schema.EPISODES: float(len(result.episodes)),
                }
            )
        return metrics, result
