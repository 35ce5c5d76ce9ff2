"""MLflow for a stand-alone `wam train --tracking-uri URI --experiment E`: one trial run in the
schema of wam.schema (ROLE=trial, no parent), its metrics as they are logged, the deployable
checkpoint at the end, FINISHED / FAILED / KILLED with the reason."""

from __future__ import annotations

from pathlib import Path

from wam import schema
from wam.config import Config, config_hash
from wam.tracking.runs import Runs, trial_tags
from wam.train import Callback, TrialResult


class MlflowTrialLogger(Callback):
    """A wam.train Callback that records one trial run; `close(result, error)` ends it."""

    def __init__(self, tracking_uri: str, experiment: str, config: Config, name: str):
        self.runs = Runs(tracking_uri, experiment)
        tags = {schema.RUN_NAME: name, **trial_tags(config, name, config.policy.name, "", "", config_hash(config))}
        self.run_id = self.runs.start_run(tags, config)

    def on_metrics(self, step: int, metrics: dict[str, float]) -> None:
        if metrics:
            self.runs.log_metrics(self.run_id, step, metrics)

    def on_history(self, points: list[schema.MetricPoint]) -> None:
        """A resumed `wam train` opens a new run: it gets the points from before the resume too."""
        self.runs.log_points(self.run_id, points)

    def close(self, result: TrialResult | None, error: BaseException | None = None) -> None:
        if result is not None:
            self.runs.upload(self.run_id, [Path(result.deployable)], "checkpoints")
            self.runs.end(self.run_id, "FINISHED")
        elif isinstance(error, KeyboardInterrupt):
            self.runs.end(self.run_id, "KILLED", "interrupted: wam train was stopped; re-run to resume")
        else:
            self.runs.end(self.run_id, "FAILED", f"exception: {type(error).__name__}: {error}"[:2000])
