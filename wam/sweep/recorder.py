"""Driver-side Tune callback: the single MLflow writer of a sweep, and its progress line.

on_trial_start creates the child run (a retry of the same trial reuses it), on_trial_result
queues the result's metric points (wam.sweep.trainable batches them) with their training step
and time (steps already logged before a retry are skipped; a resumed trial's first result
carries its points from before the resume, so the run a new driver opens for it holds the
trial's whole history),
on_trial_complete uploads the best checkpoint and ends the run FINISHED, on_trial_error
ends it FAILED with a `wam.failure` reason.

Metrics are written to MLflow at most every FLUSH_S (5) seconds per run (PendingMetrics), and at
once before a checkpoint is registered, a trial ends or the driver stops: every write costs
the driver ~20 ms of CPU on a sqlite store whatever its size, CPU the trials need on a
laptop, so one write per result made the driver a measurable share of a 2-core sweep.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path
from typing import Any

from ray import cloudpickle, tune
from ray.tune.result import AUTO_RESULT_KEYS

from wam import schema
from wam.sweep.expand import Trial
from wam.sweep.tracking import Tracker
from wam.sweep.trainable import FINAL_KEY, OBJECTIVE_KEY, POINTS_KEY, STEP_KEY, Resolver

SKIP_KEYS = set(AUTO_RESULT_KEYS) | {
    STEP_KEY,
    POINTS_KEY,
    FINAL_KEY,
    OBJECTIVE_KEY,
    "done",
    "trial_id",
    "experiment_id",
    "experiment_tag",
    "should_checkpoint",
    "timesteps_this_iter",
    "episodes_this_iter",
}
FLUSH_S = 5.0


def result_metrics(result: dict[str, Any]) -> dict[str, float]:
    """The wam metrics of a Tune result (Tune's own bookkeeping keys left out)."""
    out = {}
    for key, value in result.items():
        if key in SKIP_KEYS or isinstance(value, bool) or not isinstance(value, (int, float)):
            continue
        out[key] = float(value)
    return out


def failure_reason(error: BaseException | None) -> str:
    """'non_finite_loss: ...', 'worker_died: ...' or 'exception: Type: ...' (one line)."""
    if error is None:
        return "exception: unknown error (no error recorded by Ray Tune)"
    cause = getattr(error, "cause", None) or error
    names = {cls.__name__ for cls in type(cause).__mro__} | {cls.__name__ for cls in type(error).__mro__}
    text = str(cause).strip().splitlines()
    message = text[-1] if text else ""
    if "NonFiniteLossError" in names:
        kind = "non_finite_loss"
    elif names & {
        "RayActorError",
        "ActorDiedError",
        "NodeDiedError",
        "WorkerCrashedError",
        "ActorUnavailableError",
        "OutOfMemoryError",
    }:
        kind = "worker_died"
    else:
        kind = "exception"
    return f"{kind}: {type(cause).__name__}: {message}"[:2000]


def trial_error(trial) -> BaseException | None:
    """The latest exception of a Tune trial.

    Read from the driver's staging folder first: `Trial.get_pickled_error` reads the storage
    path, which Tune syncs later, so it is still empty when on_trial_recover runs.
    """
    name = trial.run_metadata.pickled_error_filename
    if name and trial.local_path and (Path(trial.local_path) / name).is_file():
        with open(Path(trial.local_path) / name, "rb") as f:
            return cloudpickle.load(f)
    return trial.get_pickled_error()


def drop_checkpoint(checkpoint: tune.Checkpoint) -> None:
    """Delete a Tune checkpoint from its storage (local folder or S3), ignoring one already gone."""
    try:
        checkpoint.filesystem.delete_dir(checkpoint.path)
    except (FileNotFoundError, OSError):
        pass


class Progress:
    """done / running / failed and a step-rate ETA, printed at most every `every_s` (15) seconds."""

    def __init__(self, total: int, steps_per_trial: int, every_s: float = 15.0):
        self.total, self.steps_per_trial, self.every_s = total, steps_per_trial, every_s
        self.start = time.monotonic()
        self.last_print = -math.inf  # the first show() prints
        self.steps: dict[str, int] = {}
        self.done = self.failed = 0
        self.running: set[str] = set()

    def eta_s(self) -> float:
        done_steps = sum(self.steps.values())
        elapsed = time.monotonic() - self.start
        if done_steps == 0:
            return math.nan
        remaining = self.total * self.steps_per_trial - done_steps
        return max(remaining, 0) * elapsed / done_steps

    def show(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self.last_print < self.every_s:
            return
        self.last_print = now
        eta = self.eta_s()
        eta_text = "?" if math.isnan(eta) else f"{eta / 60:.1f} min"
        print(
            f"[wam sweep] {self.done}/{self.total} done, {len(self.running)} running, {self.failed} failed, "
            f"elapsed {(now - self.start) / 60:.1f} min, ETA {eta_text}",
            file=sys.stderr,
        )


class PendingMetrics:
    """Metric points waiting for their MLflow write, per run: written together once the oldest
    has waited `every_s` seconds (flush_due), or at once (flush, flush_all)."""

    def __init__(self, tracker: Tracker, every_s: float = FLUSH_S):
        self.tracker, self.every_s = tracker, every_s
        self.points: dict[str, list[schema.MetricPoint]] = {}
        self.oldest: dict[str, float] = {}  # run id -> monotonic time of its oldest waiting point

    def add(self, run_id: str, step: int, metrics: dict[str, float], timestamp_ms: int | None = None) -> None:
        """Queue `metrics` of `step`, taken at timestamp_ms (ms since the epoch; default now)."""
        taken = schema.now_ms() if timestamp_ms is None else timestamp_ms
        point = schema.MetricPoint(step, metrics, taken)
        self.points.setdefault(run_id, []).append(point)
        self.oldest.setdefault(run_id, time.monotonic())

    def flush_due(self) -> None:
        now = time.monotonic()
        for run_id in [r for r, since in self.oldest.items() if now - since >= self.every_s]:
            self.flush(run_id)

    def flush(self, run_id: str) -> None:
        self.oldest.pop(run_id, None)
        points = self.points.pop(run_id, [])
        if points:
            self.tracker.log_points(run_id, points)

    def flush_all(self) -> None:
        for run_id in list(self.points):
            self.flush(run_id)


class MlflowRecorder(tune.Callback):
    """Records every Tune trial of one sweep run as an MLflow child run of `parent_id`."""

    def __init__(self, tracker: Tracker, parent_id: str, resolver: Resolver, progress: Progress):
        self.tracker, self.parent_id, self.resolver, self.progress = tracker, parent_id, resolver, progress
        self.runs: dict[str, str] = {}  # Tune trial id -> MLflow run id
        self.logged_step: dict[str, dict[str, int]] = {}  # trial -> metric -> last logged step
        self.trials: dict[str, Trial] = {}
        self.retries: dict[str, int] = {}
        self.ended: set[str] = set()
        self.final: set[str] = set()  # trials whose last result (FINAL_KEY) arrived
        self.pending = PendingMetrics(tracker)

    def _trial(self, tune_trial) -> Trial:
        if tune_trial.trial_id not in self.trials:
            self.trials[tune_trial.trial_id] = self.resolver(tune_trial.config)
        return self.trials[tune_trial.trial_id]

    def on_trial_start(self, iteration, trials, trial, **info):
        if trial.trial_id not in self.runs:
            self.runs[trial.trial_id] = self.tracker.start_trial(self.parent_id, self._trial(trial))
        self.progress.running.add(trial.trial_id)
        self.progress.show(force=True)

    def on_trial_result(self, iteration, trials, trial, result, **info):
        step = int(result[STEP_KEY])  # every result of the trainable has one
        points = [(int(p["step"]), result_metrics(p["metrics"]), p["time_ms"]) for p in result.get(POINTS_KEY, [])]
        if not result.get(FINAL_KEY):  # the final result repeats the last value of every metric
            points.append((step, result_metrics(result), None))
        # A retry repeats the steps after its checkpoint: log a metric only at a step later
        # than the last one logged for it. (Several points may share a step: the final eval
        # and success_rate_best do.)
        logged = self.logged_step.setdefault(trial.trial_id, {})
        for point_step, metrics, time_ms in points:
            fresh = {k: v for k, v in metrics.items() if point_step > logged.get(k, -1)}
            if fresh:
                self.pending.add(self.runs[trial.trial_id], point_step, fresh, time_ms)
                logged.update(dict.fromkeys(fresh, point_step))
        if result.get(FINAL_KEY):
            self.final.add(trial.trial_id)
        self.progress.steps[trial.trial_id] = max(step, self.progress.steps.get(trial.trial_id, 0))
        self.progress.show()

    def on_step_end(self, iteration, trials, **info):
        """After every loop of Tune's controller (results included): write what is due, and
        replay what an outage of the tracking server held back once it answers again."""
        self.pending.flush_due()
        self.tracker.drain()

    def on_checkpoint(self, iteration, trials, trial, checkpoint, **info):
        """A retry resumes after this checkpoint and never repeats its steps: store them now."""
        self.pending.flush(self.runs[trial.trial_id])

    def on_experiment_end(self, trials, **info):
        self.pending.flush_all()

    def on_trial_recover(self, iteration, trials, trial, **info):
        self.pending.flush(self.runs[trial.trial_id])
        self.retries[trial.trial_id] = self.retries.get(trial.trial_id, 0) + 1
        self.tracker.set_tags(
            self.runs[trial.trial_id],
            {schema.RETRIES: str(self.retries[trial.trial_id]), schema.LAST_ERROR: failure_reason(trial_error(trial))},
        )

    def on_trial_complete(self, iteration, trials, trial, **info):
        run_id = self.runs[trial.trial_id]
        self.pending.flush(run_id)
        if trial.trial_id not in self.final:  # Tune stopped it (Ctrl-C) before its last step
            return
        if trial.checkpoint is not None:
            with trial.checkpoint.as_directory() as folder:
                self._upload(run_id, Path(folder))
            drop_checkpoint(trial.checkpoint)  # MLflow holds the deployable now: one copy per trial
        self.tracker.end(run_id, "FINISHED")
        self._settle(trial, failed=False)

    def on_trial_error(self, iteration, trials, trial, **info):
        run_id = self.runs.get(trial.trial_id) or self.tracker.start_trial(self.parent_id, self._trial(trial))
        self.pending.flush(run_id)
        self.tracker.end(run_id, "FAILED", failure_reason(trial_error(trial)))
        self._settle(trial, failed=True)

    def _upload(self, run_id: str, folder: Path) -> None:
        """The final Tune checkpoint holds best.pt (or final.pt without evaluation) and videos."""
        self.tracker.upload(run_id, sorted(folder.glob("*.pt")), "checkpoints")
        self.tracker.upload(run_id, sorted((folder / "videos").glob("*")), "videos")

    def kill_open(self, reason: str) -> None:
        """End every child run still open (the driver stopped early) as KILLED, its metrics stored."""
        self.pending.flush_all()
        for tune_id, run_id in self.runs.items():
            if tune_id not in self.ended:
                self.tracker.end(run_id, "KILLED", reason)
                self.ended.add(tune_id)

    def _settle(self, trial, failed: bool) -> None:
        self.ended.add(trial.trial_id)
        self.progress.running.discard(trial.trial_id)
        self.progress.failed += failed
        self.progress.done += not failed
        self.progress.steps[trial.trial_id] = self.progress.steps_per_trial
        self.progress.show(force=True)
