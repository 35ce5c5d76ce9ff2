"""One MLflow experiment's runs, in the schema of wam.schema: create runs, log to them, read
trial runs back. A sweep's driver (wam.sweep.tracking.Tracker adds its parent and child runs),
a stand-alone `wam train --tracking-uri` run and `wam latency --experiment` all write through
`Runs`; in a sweep only the driver writes, which keeps an embedded `sqlite:///mlflow.db` store
safe with many parallel trials, and the same code writes to an `mlflow server` on a cluster.
"""

from __future__ import annotations

import contextlib
import gc
import json
import os
import socket
import subprocess
import tempfile
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mlflow.entities import Metric, Param, Run, RunTag, ViewType
from mlflow.tracking import MlflowClient

import wam
from wam import schema
from wam.config import NO_SIMULATOR_TASKS, Config, task_label
from wam.tracking.journal import BufferedClient, Journal
from wam.tracking.server_search import ServerSearch
from wam.tracking.store import (
    TrackingError,
    connect,
    database_store,
    exists,
    is_server,
    probe,
    sqlite_path,
    store_dir,
)

__all__ = [
    "RunInfo",
    "Runs",
    "driver_id",
    "driver_state",
    "latest_by_hash",
    "run_info",
    "search_all",
    "trial_tags",
]

# Runs per search request. A search returns every run whole (all its params, tags and latest
# metrics: ~150 values a trial run); a tracking server builds one page of 500 trial runs in ~3 s
# on a loaded 2-core VM, well inside the client's 10 s read timeout (wam.tracking.store.HTTP_ENV),
# where one request for every run of a 5,000-run experiment would exceed it
# (benchmarks/tracking_scale.py).
SEARCH_PAGE = 500
# What the sweep commands read of a trial run (RunInfo): these tags and the latest values of these metrics.
SUMMARY_TAGS = (schema.CONFIG_HASH, schema.TRIAL_ID, schema.FAILURE, schema.DRIVER)
SUMMARY_METRICS = (schema.STEPS_PER_S,)


def git_commit(where: Path) -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=where, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"
    return out.stdout.strip() if out.returncode == 0 else "unknown"


def artifact_location(tracking_uri: str) -> str | None:
    """Artifacts of an embedded sqlite store go beside the database (MLflow's default is
    ./mlruns in whatever the cwd is); a tracking server decides for itself (None)."""
    if sqlite_path(tracking_uri) is None:
        return None
    return (store_dir(tracking_uri) / "mlartifacts").as_uri()


def driver_id() -> str:
    """host:pid of this process, recorded on the runs it writes (who is driving a sweep)."""
    return f"{socket.gethostname()}:{os.getpid()}"


def driver_state(driver: str) -> str:
    """'alive', 'dead' (a process of this host that is gone) or 'unknown' (another host / untagged)."""
    host, _, pid = driver.rpartition(":")
    if host != socket.gethostname() or not pid.isdigit():
        return "unknown"
    import psutil

    return "alive" if psutil.pid_exists(int(pid)) else "dead"


@dataclass(frozen=True)
class RunInfo:
    """What the sweep commands read of a run; `metrics`: the latest value of those of
    SUMMARY_METRICS it has."""

    run_id: str
    status: str
    config_hash: str
    trial_id: str
    failure: str
    start_time: int
    driver: str = ""
    metrics: Mapping[str, float] = field(default_factory=dict, compare=False)


def run_info(run: Run) -> RunInfo:
    return summary_info(
        {"run_id": run.info.run_id, "status": run.info.status, "start_time": run.info.start_time},
        run.data.tags,
        run.data.metrics,
    )


def summary_info(run: Mapping[str, Any], tags: Mapping[str, str], metrics: Mapping[str, float]) -> RunInfo:
    """RunInfo of a run's run_id, status and start_time (ms) in `run`, its `tags` and latest `metrics`."""
    return RunInfo(
        run["run_id"],
        run["status"],
        tags.get(schema.CONFIG_HASH, ""),
        tags.get(schema.TRIAL_ID, ""),
        tags.get(schema.FAILURE, ""),
        run["start_time"] or 0,
        tags.get(schema.DRIVER, ""),
        {key: float(metrics[key]) for key in SUMMARY_METRICS if key in metrics},
    )


@contextlib.contextmanager
def _paused_gc() -> Iterator[None]:
    """Python's cyclic garbage collector off inside the block (as it was, after it). A search
    loads ~150 rows a trial run (its params, tags and latest metrics: MLflow's ORM objects, then
    its entities), all alive until the search ends, and every pass of the collector walks them
    all again: with it on, reading 1,000 trial runs of a sqlite store took 3.7 s of CPU, with it
    off 1.3 s, in the same memory (they hold no reference cycles to speak of)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def search_all(client: MlflowClient | BufferedClient, experiment_id: str, filter_string: str) -> list[Run]:
    """The active runs of an experiment that match `filter_string` (evaluated by the store),
    SEARCH_PAGE per request, following MLflow's page tokens, in no set order. On a tracking
    server they are read in parallel parts (wam.tracking.server_search)."""
    with _paused_gc():
        if is_server(client.tracking_uri):
            return ServerSearch(client.tracking_uri, experiment_id, SEARCH_PAGE).all(filter_string)
        runs: list[Run] = []
        token = None
        while True:
            page = client.search_runs(
                [experiment_id], filter_string, ViewType.ACTIVE_ONLY, max_results=SEARCH_PAGE, page_token=token
            )
            runs.extend(page)
            token = page.token
            if not token:
                return runs


class Runs:
    """The runs of one MLflow experiment: create runs, log to them, read trial runs back."""

    def __init__(self, tracking_uri: str, experiment: str, journal: Path | None = None):
        """`journal`: the folder where writes wait while a tracking server is away
        (wam.tracking.journal); None writes straight to the store, as sqlite stores always do."""
        self.uri, self.experiment = tracking_uri, experiment
        self._client: MlflowClient | BufferedClient | None = None
        self.commit = git_commit(Path(wam.__file__).resolve().parent)  # the code that trains
        self._experiment_id: str | None = None
        self.journal = Journal(journal) if journal is not None and is_server(tracking_uri) else None

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_client": None}  # Tune pickles its callbacks; the client reopens

    @property
    def client(self) -> MlflowClient | BufferedClient:
        """Opened on first use, so a sweep that fails validation never creates a store."""
        if self._client is None:
            client = connect(self.uri)
            self._client = client if self.journal is None else BufferedClient(client, self.journal, self.reachable)
        return self._client

    def reachable(self) -> bool:
        """Whether the tracking server answers its health probe now."""
        try:
            probe(self.uri)
        except TrackingError:
            return False
        return True

    def pending_writes(self) -> int:
        """Writes waiting in the journal for the server (0 without a journal)."""
        return len(self.journal) if self.journal is not None else 0

    def journal_folder(self) -> Path | None:
        return self.journal.folder if self.journal is not None else None

    def drain(self, force: bool = False) -> bool:
        """Replay buffered writes if the server is back (wam.tracking.journal); True when none wait."""
        if not self.pending_writes():
            return True
        client = self.client
        return client.drain(force) if isinstance(client, BufferedClient) else True

    @property
    def experiment_id(self) -> str:
        if self._experiment_id is None:
            exp = self.client.get_experiment_by_name(self.experiment)
            self._experiment_id = (
                exp.experiment_id
                if exp
                else self.client.create_experiment(self.experiment, artifact_location=artifact_location(self.uri))
            )
        return self._experiment_id

    def trial_runs(self, status: str | None = None) -> list[RunInfo]:
        """The trial runs in the experiment (any sweep's), newest first: every one, or those
        whose status is `status` (filtered by the store). From `wam server` or a database store
        their summaries (wam.tracking.summaries); from another server, a search for the runs whole."""
        if not exists(self.uri):
            return []  # reading must not create an empty store
        if self.client.get_experiment_by_name(self.experiment) is None:
            return []
        found = self._trial_summaries(status)
        if found is None:
            query = f"tags.`{schema.ROLE}` = '{schema.ROLE_TRIAL}'"
            if status is not None:
                query += f" and attributes.status = '{status}'"
            runs = {r.info.run_id: r for r in search_all(self.client, self.experiment_id, query)}
            found = [run_info(run) for run in runs.values()]  # a run created while paging moves the pages by one
        return sorted(found, key=lambda r: r.start_time, reverse=True)

    def _trial_summaries(self, status: str | None) -> list[RunInfo] | None:
        """The trial runs' summaries; None where the store does not serve them (a plain `mlflow server`)."""
        query = ({schema.ROLE: schema.ROLE_TRIAL}, status, list(SUMMARY_TAGS), list(SUMMARY_METRICS))
        if is_server(self.uri):
            found = ServerSearch(self.uri, self.experiment_id, SEARCH_PAGE).summaries(*query)
        else:
            store = database_store(self.client)
            if store is None:
                return None
            from wam.tracking.summaries import read_summaries  # MLflow's SQLAlchemy models: only for a database

            found = read_summaries(store, int(self.experiment_id), *query)
        return None if found is None else [summary_info(run, run["tags"], run["metrics"]) for run in found]

    def finished_hashes(self) -> set[str]:
        """Config hashes with a FINISHED trial run in the experiment (what a sweep does not run again)."""
        return {r.config_hash for r in self.trial_runs(status="FINISHED")}

    def common_tags(self) -> dict[str, str]:
        return {schema.VERSION: wam.__version__, schema.GIT_COMMIT: self.commit, schema.DRIVER: driver_id()}

    def start_run(self, tags: dict[str, str], config: Config) -> str:
        """A RUNNING run in the experiment with `tags`, params = config.flat() and config.yaml."""
        run_id = self.client.create_run(self.experiment_id, tags={**self.common_tags(), **tags}).info.run_id
        # 6000 / 8000 characters: MLflow's limits, which it would enforce with a warning per value
        params = [Param(k, str(v)[:6000]) for k, v in sorted(config.flat().items())]
        self.client.log_batch(run_id, params=params)  # MLflow splits it into batches it accepts
        self._artifact_text(run_id, schema.CONFIG_ARTIFACT, yaml.safe_dump(config.to_dict(), sort_keys=False))
        return run_id

    def log_metrics(self, run_id: str, step: int, metrics: dict[str, float]) -> None:
        """One step's metrics, stamped now."""
        self.log_points(run_id, [schema.MetricPoint(step, metrics)])

    def log_points(self, run_id: str, points: Iterable[schema.MetricPoint]) -> None:
        """Many steps' metrics in as few writes as MLflow allows (its client splits the batch:
        1000 metrics a write), each point with the time it was taken."""
        batch = [Metric(k, float(v), p.timestamp_ms, int(p.step)) for p in points for k, v in p.values.items()]
        self.client.log_batch(run_id, metrics=batch)

    def set_tags(self, run_id: str, tags: dict[str, str]) -> None:
        self.client.log_batch(run_id, tags=[RunTag(k, str(v)[:8000]) for k, v in tags.items()])

    def end(self, run_id: str, status: str, failure: str | None = None) -> None:
        if failure is not None:
            self.set_tags(run_id, {schema.FAILURE: failure})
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
        self._artifact_text(run_id, name, json.dumps(data, indent=2, sort_keys=True, default=str))


def trial_tags(
    config: Config, trial_id: str, variant: str, study: str, hypothesis: str, config_hash: str, grid: str = "{}"
) -> dict[str, str]:
    """The tags of a trial run (wam.schema), from its resolved config and its identity."""
    return {
        schema.ROLE: schema.ROLE_TRIAL,
        schema.TRIAL_ID: trial_id,
        schema.VARIANT: variant,
        schema.STUDY: study,
        schema.HYPOTHESIS: hypothesis,
        schema.TASK: task_label(config),
        schema.SIMULATED: str(config.task.name not in NO_SIMULATOR_TASKS).lower(),
        schema.TASK_SETTING: config.task.setting,
        schema.SEED: str(config.train.seed),
        schema.CONFIG_HASH: config_hash,
        schema.POLICY: config.policy.name,
        schema.GRID: grid,
        schema.PRESET: config.meta.preset,
    }


def latest_by_hash(runs: list[RunInfo]) -> dict[str, RunInfo]:
    """The run that decides a config's state: a FINISHED one if any, else the newest."""
    best: dict[str, RunInfo] = {}
    for run in runs:  # newest first
        current = best.get(run.config_hash)
        if current is None or (run.status == "FINISHED" and current.status != "FINISHED"):
            best[run.config_hash] = run
    return best
