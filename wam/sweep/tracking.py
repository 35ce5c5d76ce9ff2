"""MLflow records of a sweep (contracts.md, "MLflow schema"). Only the driver writes.

One process writing is what keeps an embedded `sqlite:///mlflow.db` store safe with many
parallel trials; the same code writes to an `mlflow server` on a cluster.
"""

from __future__ import annotations

import json
import math
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import yaml
from mlflow.entities import Metric, Param, RunTag
from mlflow.tracking import MlflowClient

import wam
from wam.sweep.expand import Trial
from wam.sweep.spec import Sweep

DEFAULT_TRACKING_URI = "sqlite:///mlflow.db"
BATCH = 100  # MLflow accepts at most 100 params / tags per batch (1000 metrics)


def git_commit(where: Path) -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=where, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"
    return out.stdout.strip() if out.returncode == 0 else "unknown"


def store_dir(tracking_uri: str) -> Path:
    """Folder of a sqlite tracking store (optuna.db, wam_sweeps/, mlartifacts/ go there); else the cwd."""
    if tracking_uri.startswith("sqlite:///"):
        return Path(tracking_uri[len("sqlite:///"):]).resolve().parent
    return Path.cwd()


def artifact_location(tracking_uri: str) -> str | None:
    """Artifacts of an embedded sqlite store go beside the database (MLflow's default is
    ./mlruns in whatever the cwd is); a tracking server decides for itself (None)."""
    if not tracking_uri.startswith("sqlite:///"):
        return None
    return (store_dir(tracking_uri) / "mlartifacts").as_uri()


@dataclass(frozen=True)
class RunInfo:
    run_id: str
    status: str
    config_hash: str
    trial_id: str
    failure: str
    start_time: int


class Tracker:
    """The MLflow side of one sweep: experiment, parent run, one child run per trial."""

    def __init__(self, tracking_uri: str, sweep: Sweep):
        self.uri = tracking_uri
        self._client: MlflowClient | None = None
        self.sweep = sweep
        self.commit = git_commit(Path(wam.__file__).resolve().parent)  # the code that trains
        self._experiment_id: str | None = None

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_client": None}  # Tune pickles its callbacks; the client reopens

    @property
    def client(self) -> MlflowClient:
        """Opened on first use, so a sweep that fails validation never creates a store."""
        if self._client is None:
            self._client = MlflowClient(tracking_uri=self.uri)
        return self._client

    @property
    def experiment_id(self) -> str:
        if self._experiment_id is None:
            exp = self.client.get_experiment_by_name(self.sweep.experiment)
            self._experiment_id = exp.experiment_id if exp else self.client.create_experiment(
                self.sweep.experiment, artifact_location=artifact_location(self.uri))
        return self._experiment_id

    def trial_runs(self) -> list[RunInfo]:
        """Every trial run in the experiment (any sweep run), newest first."""
        if self.uri.startswith("sqlite:///") and not Path(self.uri[len("sqlite:///"):]).exists():
            return []  # reading must not create an empty store
        if self.client.get_experiment_by_name(self.sweep.experiment) is None:
            return []
        runs = self.client.search_runs(
            [self.experiment_id], "tags.`wam.role` = 'trial'", max_results=50_000, order_by=["attributes.start_time DESC"]
        )
        return [RunInfo(r.info.run_id, r.info.status, r.data.tags.get("wam.config_hash", ""),
                        r.data.tags.get("wam.trial_id", ""), r.data.tags.get("wam.failure", ""),
                        r.info.start_time or 0) for r in runs]

    def finished_hashes(self) -> set[str]:
        return {r.config_hash for r in self.trial_runs() if r.status == "FINISHED"}

    def _common_tags(self) -> dict[str, str]:
        return {"wam.sweep": self.sweep.spec.name, "wam.version": wam.__version__,
                "wam.git_commit": self.commit, "wam.preset": self.sweep.spec.base}

    def start_sweep(self, trials: list[Trial], extra_tags: dict[str, str] | None = None) -> str:
        """The parent run with plan.json (every planned trial, done or not)."""
        tags = {**self._common_tags(), "wam.role": "sweep", "wam.sweep_file": str(self.sweep.path),
                "mlflow.runName": f"sweep:{self.sweep.spec.name}", **(extra_tags or {})}
        run = self.client.create_run(self.experiment_id, tags=tags)
        self._artifact_json(run.info.run_id, "plan.json", [t.plan_entry() for t in trials])
        return run.info.run_id

    def start_trial(self, parent_id: str, trial: Trial) -> str:
        """A RUNNING child run with tags, params (config.flat()) and config.yaml."""
        preset = trial.config.meta.preset
        tags = {**self._common_tags(), "mlflow.parentRunId": parent_id, "mlflow.runName": trial.trial_id,
                "wam.role": "trial", "wam.trial_id": trial.trial_id, "wam.variant": trial.variant,
                "wam.study": trial.study, "wam.hypothesis": trial.hypothesis, "wam.task": trial.task,
                "wam.seed": str(trial.seed), "wam.config_hash": trial.config_hash,
                "wam.policy": trial.config.policy.name, "wam.grid": json.dumps(trial.grid, sort_keys=True),
                "wam.preset": preset}
        run_id = self.client.create_run(self.experiment_id, tags=tags).info.run_id
        params = [Param(k, str(v)[:6000]) for k, v in sorted(trial.config.flat().items())]
        for i in range(0, len(params), BATCH):
            self.client.log_batch(run_id, params=params[i: i + BATCH])
        text = yaml.safe_dump(trial.config.to_dict(), sort_keys=False)
        self._artifact_text(run_id, "config.yaml", text)
        return run_id

    def log_metrics(self, run_id: str, step: int, metrics: dict[str, float]) -> None:
        now = int(time.time() * 1000)
        batch = [Metric(k, float(v), now, int(step)) for k, v in metrics.items()]
        for i in range(0, len(batch), 1000):
            self.client.log_batch(run_id, metrics=batch[i: i + 1000])

    def set_tags(self, run_id: str, tags: dict[str, str]) -> None:
        self.client.log_batch(run_id, tags=[RunTag(k, str(v)[:8000]) for k, v in tags.items()])

    def end(self, run_id: str, status: str, failure: str | None = None) -> None:
        if failure is not None:
            self.set_tags(run_id, {"wam.failure": failure})
        self.client.set_terminated(run_id, status)

    def upload(self, run_id: str, files: Iterable[Path], artifact_path: str) -> None:
        for file in files:
            self.client.log_artifact(run_id, str(file), artifact_path)

    def _artifact_text(self, run_id: str, name: str, text: str) -> None:
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / name
            path.write_text(text)
            self.client.log_artifact(run_id, str(path))

    def _artifact_json(self, run_id: str, name: str, data: Any) -> None:
        self._artifact_text(run_id, name, json.dumps(data, indent=2, sort_keys=True, default=_json_default))


def _json_default(value: Any) -> Any:
    if isinstance(value, float) and math.isnan(value):
        return None
    return str(value)


def latest_by_hash(runs: list[RunInfo]) -> dict[str, RunInfo]:
    """The run that decides a config's state: a FINISHED one if any, else the newest."""
    best: dict[str, RunInfo] = {}
    for run in runs:  # newest first
        current = best.get(run.config_hash)
        if current is None or (run.status == "FINISHED" and current.status != "FINISHED"):
            best[run.config_hash] = run
    return best
