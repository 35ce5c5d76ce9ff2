"""The MLflow side of one sweep (in the schema of wam.schema; only the driver writes): its
experiment's runs (wam.tracking.runs.Runs) plus a parent run with the plan and one child run
per trial; runs a dead driver left RUNNING are closed by the next one.
"""

from __future__ import annotations

import json
from pathlib import Path

from wam import schema
from wam.sweep.expand import Trial
from wam.sweep.spec import Sweep
from wam.tracking.runs import RunInfo, Runs, driver_id, driver_state, run_info, trial_tags
from wam.tracking.store import exists, store_dir


def sweep_folder(uri: str, name: str) -> Path:
    """Where a sweep keeps its driver lock, trial folders, tracking journal and (by default)
    Tune's storage: wam_sweeps/<name> beside the store (the cwd for a tracking server)."""
    return store_dir(uri) / "wam_sweeps" / name


class Tracker(Runs):
    """The MLflow side of one sweep: its experiment, a parent run, one child run per trial.
    Writes to a tracking server wait in the sweep's journal while the server is away
    (wam.tracking.journal)."""

    def __init__(self, tracking_uri: str, sweep: Sweep):
        super().__init__(tracking_uri, sweep.experiment, sweep_folder(tracking_uri, sweep.spec.name) / "journal")
        self.sweep = sweep

    def common_tags(self) -> dict[str, str]:
        return {**super().common_tags(), schema.SWEEP: self.sweep.spec.name, schema.PRESET: self.sweep.spec.base}

    def start_sweep(self, trials: list[Trial], extra_tags: dict[str, str] | None = None) -> str:
        """The parent run with plan.json (every planned trial, done or not)."""
        tags = {
            **self.common_tags(),
            schema.ROLE: schema.ROLE_SWEEP,
            schema.SWEEP_FILE: str(self.sweep.path),
            schema.RUN_NAME: f"sweep:{self.sweep.spec.name}",
            **(extra_tags or {}),
        }
        run = self.client.create_run(self.experiment_id, tags=tags)
        self._artifact_json(run.info.run_id, schema.PLAN_ARTIFACT, [t.plan_entry() for t in trials])
        return run.info.run_id

    def close_stale(self) -> list[RunInfo]:
        """End as KILLED every RUNNING run of this sweep whose driver was a process of this host
        (the caller holds the sweep's driver lock, so no live local driver owns them). Runs of
        drivers on other hosts are left alone (returned by `foreign_running`)."""
        if not exists(self.uri) or self.client.get_experiment_by_name(self.experiment) is None:
            return []
        stale = [r for r in self._running() if driver_state(r.driver) == "dead"]
        for run in stale:
            self.end(
                run.run_id,
                "KILLED",
                f"interrupted: its driver {run.driver} stopped without ending it "
                f"(killed?); closed by the next driver {driver_id()}",
            )
        return stale

    def foreign_running(self) -> list[RunInfo]:
        """RUNNING runs of this sweep driven from other hosts (their drivers cannot be checked)."""
        if not exists(self.uri) or self.client.get_experiment_by_name(self.experiment) is None:
            return []
        return [r for r in self._running() if driver_state(r.driver) == "unknown"]

    def _running(self) -> list[RunInfo]:
        found = self.client.search_runs(
            [self.experiment_id],
            f"tags.`{schema.SWEEP}` = '{self.sweep.spec.name}' and attributes.status = 'RUNNING'",
            max_results=50_000,
        )
        return [run_info(r) for r in found]

    def start_trial(self, parent_id: str, trial: Trial) -> str:
        """A RUNNING child run with tags, params (config.flat()) and config.yaml."""
        tags = {
            schema.PARENT_RUN: parent_id,
            schema.RUN_NAME: trial.trial_id,
            **trial_tags(
                trial.config,
                trial.trial_id,
                trial.variant,
                trial.study,
                trial.hypothesis,
                trial.config_hash,
                json.dumps(trial.grid, sort_keys=True),
            ),
        }
        return self.start_run(tags, trial.config)
