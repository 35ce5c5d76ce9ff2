"""The recorder: which result keys become MLflow metrics, how a failure is named, the progress
line, and when queued metrics reach a real sqlite store (the callbacks called as Tune calls
them; the whole of Tune runs them in the slow end-to-end tests)."""

from __future__ import annotations

import math
import time
from types import SimpleNamespace

import pytest
from mlflow.tracking import MlflowClient
from ray import cloudpickle, tune
from ray.exceptions import RayTaskError

from wam import schema
from wam.sweep import expand, load_sweep
from wam.sweep.recorder import (
    MlflowRecorder,
    PendingMetrics,
    Progress,
    drop_checkpoint,
    failure_reason,
    result_metrics,
    trial_error,
)
from wam.sweep.tracking import Tracker
from wam.sweep.trainable import FINAL_KEY, OBJECTIVE_KEY, POINTS_KEY, STEP_KEY
from wam.train import NonFiniteLossError

from .conftest import write_sweep


def test_only_wam_numbers_become_metrics():
    result = {
        "train/loss": 0.5,
        "eval/success_rate": 1,
        STEP_KEY: 40,
        FINAL_KEY: 1,
        OBJECTIVE_KEY: 0.2,
        "training_iteration": 3,
        "time_total_s": 9.0,
        "done": False,
        "trial_id": "abc",
        "flag": True,
        "note": "text",
        "config": {"a": 1},
    }
    assert result_metrics(result) == {"train/loss": 0.5, "eval/success_rate": 1.0}
    assert all(isinstance(v, float) for v in result_metrics(result).values())


def test_failures_are_named_by_kind_with_the_last_line_of_the_cause():
    assert failure_reason(None) == "exception: unknown error (no error recorded by Ray Tune)"
    assert failure_reason(ValueError("first line\nthe actual reason")) == "exception: ValueError: the actual reason"
    assert failure_reason(NonFiniteLossError("loss is nan at step 3")).startswith(
        "non_finite_loss: NonFiniteLossError: loss is nan at step 3"
    )
    wrapped = RayTaskError("run_one", "traceback", NonFiniteLossError("nan"))
    assert failure_reason(wrapped).startswith("non_finite_loss: ")
    assert failure_reason(MemoryError("x" * 5000)).startswith("exception: MemoryError: ")
    assert len(failure_reason(MemoryError("x" * 5000))) == 2000


class WorkerCrashedError(RuntimeError):
    """Named like Ray's: the kind is read from the class names, not from a Ray import."""


def test_a_dead_worker_is_worker_died():
    assert failure_reason(WorkerCrashedError("the worker died")) == "worker_died: WorkerCrashedError: the worker died"


def test_progress_eta_from_the_step_rate_and_a_line_at_most_every_interval(capsys):
    progress = Progress(total=4, steps_per_trial=100)  # a line at most every 15 s by default
    assert math.isnan(progress.eta_s())  # nothing done yet
    progress.start = time.monotonic() - 30.0  # 30 s into the sweep
    progress.steps = {"a": 100, "b": 50}
    assert progress.eta_s() == pytest.approx((400 - 150) * 30.0 / 150, rel=0.01)
    progress.done, progress.running = 1, {"b"}

    def printed(**how) -> list[str]:
        progress.show(**how)
        return capsys.readouterr().err.strip().splitlines()

    line = "[wam sweep] 1/4 done, 1 running, 0 failed, elapsed 0.5 min, ETA 0.8 min"
    assert printed() == [line]  # never printed before: printed
    assert printed() == []  # 0 s since the last line: not printed
    assert printed(force=True) == [line]  # forced: printed whenever
    progress.last_print -= 14.0
    assert printed() == []
    progress.last_print -= 1.0  # the interval has passed
    assert printed() == [line]
    progress.steps = {"a": 100, "b": 100, "c": 100, "d": 100}
    assert progress.eta_s() == 0.0  # every step done
    progress.start, progress.steps = time.monotonic() - 0.5, {"a": 4}  # early: 4 steps in 0.5 s
    assert progress.eta_s() == pytest.approx(396 * 0.5 / 4, rel=0.05)


def _recorder(tmp_path, store, every_s: float | None):
    """A recorder on a real sqlite store with one started trial, driven as Tune would drive it
    (every_s None: the default flush interval)."""
    sweep = load_sweep(write_sweep(tmp_path, name="rec"))
    trial = expand(sweep)[0]
    tracker = Tracker(store, sweep)
    recorder = MlflowRecorder(tracker, tracker.start_sweep([trial]), lambda params: trial, Progress(1, 20))
    recorder.pending = PendingMetrics(tracker) if every_s is None else PendingMetrics(tracker, every_s=every_s)
    tune_trial = SimpleNamespace(trial_id="t0", config={"trial_id": trial.trial_id}, checkpoint=None)
    recorder.on_trial_start(0, [], tune_trial)
    return recorder, tune_trial, MlflowClient(store)


def _history(client, run_id: str, key: str = "train/loss") -> list[tuple[int, float]]:
    return [(m.step, m.value) for m in client.get_metric_history(run_id, key)]


def test_metrics_wait_at_most_the_flush_interval_and_keep_the_time_they_were_taken(tmp_path, store):
    recorder, trial, client = _recorder(tmp_path, store, every_s=0.3)
    run_id = recorder.runs["t0"]
    before = int(time.time() * 1000)
    for step in (5, 10):
        recorder.on_trial_result(0, [], trial, {STEP_KEY: step, "train/loss": 1.0 / step})
    recorder.on_step_end(1, [])
    assert _history(client, run_id) == []  # queued, not yet written
    time.sleep(0.35)
    recorder.on_step_end(1, [])
    assert _history(client, run_id) == [(5, 0.2), (10, 0.1)]
    recorder.on_trial_result(0, [], trial, {STEP_KEY: 15, "train/loss": 0.05})
    recorder.on_step_end(1, [])
    assert len(_history(client, run_id)) == 2  # the interval starts again with the next point
    stamps = [m.timestamp for m in client.get_metric_history(run_id, "train/loss")]
    assert all(before <= t <= before + 300 for t in stamps), (before, stamps)  # taken, not written, times


def test_by_default_metrics_wait_5_s_for_their_write(tmp_path, store):
    recorder, trial, client = _recorder(tmp_path, store, every_s=None)
    run_id = recorder.runs["t0"]
    recorder.on_trial_result(0, [], trial, {STEP_KEY: 5, "train/loss": 0.2})
    recorder.pending.oldest[run_id] -= 4.9  # queued 4.9 s ago
    recorder.on_step_end(1, [])
    assert _history(client, run_id) == []
    recorder.pending.oldest[run_id] -= 0.2  # 5.1 s ago
    recorder.on_step_end(1, [])
    assert _history(client, run_id) == [(5, 0.2)]


def test_a_checkpoint_an_end_and_an_interrupt_each_store_the_queued_metrics_first(tmp_path, store):
    recorder, trial, client = _recorder(tmp_path, store, every_s=3600)
    run_id = recorder.runs["t0"]
    recorder.on_trial_result(0, [], trial, {STEP_KEY: 5, "train/loss": 0.5})
    recorder.on_checkpoint(0, [], trial, checkpoint=None)
    assert _history(client, run_id) == [(5, 0.5)]
    recorder.on_trial_result(0, [], trial, {STEP_KEY: 10, "train/loss": 0.25})
    recorder.kill_open("interrupted")
    assert _history(client, run_id) == [(5, 0.5), (10, 0.25)]
    assert client.get_run(run_id).info.status == "KILLED"
    recorder.kill_open("a second interrupt")  # the run keeps the reason it was killed for
    assert client.get_run(run_id).data.tags[schema.FAILURE] == "interrupted"
    recorder.on_trial_result(0, [], trial, {STEP_KEY: 15, "train/loss": 0.2})
    recorder.on_experiment_end([])  # Tune's last call
    assert _history(client, run_id)[-1] == (15, 0.2)


def test_a_failed_trial_keeps_the_metrics_it_reported(tmp_path, store):
    recorder, trial, client = _recorder(tmp_path, store, every_s=3600)
    trial.run_metadata = SimpleNamespace(pickled_error_filename=None)
    trial.local_path = None
    trial.get_pickled_error = lambda: ValueError("boom")
    recorder.on_trial_result(0, [], trial, {STEP_KEY: 5, "train/loss": 0.5})
    recorder.on_trial_error(0, [], trial)
    run = client.get_run(recorder.runs["t0"])
    assert run.info.status == "FAILED" and _history(client, run.info.run_id) == [(5, 0.5)]


def test_a_result_brings_the_points_since_the_previous_one_each_at_its_step_and_time(tmp_path, store):
    """The worker batches its metric points (wam.sweep.trainable.POINTS_KEY); the final result's
    points are logged, its top-level repeat of the last values is not, nor are the steps a
    retry repeats."""
    recorder, trial, client = _recorder(tmp_path, store, every_s=3600)
    run_id = recorder.runs["t0"]

    def point(step, loss, time_ms):
        return {"step": step, "time_ms": time_ms, "metrics": {"train/loss": loss}}

    recorder.on_trial_result(0, [], trial, {STEP_KEY: 10, POINTS_KEY: [point(5, 0.5, 1000), point(10, 0.25, 2000)]})
    recorder.on_trial_result(0, [], trial, {STEP_KEY: 15, POINTS_KEY: [point(10, 9.0, 3000), point(15, 0.2, 4000)]})
    final = {STEP_KEY: 20, FINAL_KEY: 1, "train/loss": 0.1, POINTS_KEY: [point(20, 0.1, 5000)]}
    recorder.on_trial_result(0, [], trial, final)
    recorder.pending.flush_all()
    history = client.get_metric_history(run_id, "train/loss")
    assert [(m.step, m.value, m.timestamp) for m in history] == [
        (5, 0.5, 1000),
        (10, 0.25, 2000),
        (15, 0.2, 4000),
        (20, 0.1, 5000),
    ]


def test_a_trials_error_is_read_from_the_drivers_staging_folder_before_tunes_storage(tmp_path):
    """on_trial_recover runs before Tune syncs the error to storage: the local copy must win."""
    (tmp_path / "error.pkl").write_bytes(cloudpickle.dumps(NonFiniteLossError("loss is nan at step 7")))
    stored = ValueError("what the storage path holds")

    def trial(local_path, filename="error.pkl"):
        return SimpleNamespace(
            run_metadata=SimpleNamespace(pickled_error_filename=filename),
            local_path=local_path,
            get_pickled_error=lambda: stored,
        )

    staged = trial_error(trial(str(tmp_path)))
    assert isinstance(staged, NonFiniteLossError) and str(staged) == "loss is nan at step 7"
    assert trial_error(trial(str(tmp_path / "elsewhere"))) is stored  # not staged here: from storage
    assert trial_error(trial(None)) is stored
    assert trial_error(trial(str(tmp_path), filename=None)) is stored


def test_a_finished_trials_deployable_and_videos_move_to_mlflow_and_leave_tunes_storage(tmp_path, store):
    recorder, trial, client = _recorder(tmp_path, store, every_s=3600)
    run_id = recorder.runs["t0"]
    folder = tmp_path / "tune_checkpoint"
    (folder / "videos").mkdir(parents=True)
    (folder / "best.pt").write_bytes(b"weights")
    (folder / "videos" / "episode0.mp4").write_bytes(b"mp4")
    trial.checkpoint = tune.Checkpoint.from_directory(str(folder))
    recorder.on_trial_result(0, [], trial, {STEP_KEY: 20, FINAL_KEY: 1, "train/loss": 0.1})
    recorder.on_trial_complete(0, [], trial)
    assert client.get_run(run_id).info.status == "FINISHED"
    stored = {a.path for sub in ("checkpoints", "videos") for a in client.list_artifacts(run_id, sub)}
    assert stored == {"checkpoints/best.pt", "videos/episode0.mp4"}
    assert not folder.exists()  # one copy of the weights per trial: MLflow's
    assert recorder.progress.done == 1 and recorder.progress.running == set()
    drop_checkpoint(trial.checkpoint)  # already gone: nothing to do, no error


def test_a_trial_tune_stopped_before_its_last_result_is_left_open_for_the_interrupt(tmp_path, store):
    recorder, trial, client = _recorder(tmp_path, store, every_s=3600)
    recorder.on_trial_result(0, [], trial, {STEP_KEY: 5, "train/loss": 0.5})
    recorder.on_trial_complete(0, [], trial)  # what Tune calls on Ctrl-C
    run = client.get_run(recorder.runs["t0"])
    assert run.info.status == "RUNNING" and _history(client, run.info.run_id) == [(5, 0.5)]
    recorder.kill_open("interrupted")
    assert client.get_run(run.info.run_id).info.status == "KILLED"


def _last_line(capsys) -> tuple[str, str]:
    """(counts, the ETA's unit or '?') of the last progress line printed; times vary with the machine."""
    line = capsys.readouterr().err.strip().splitlines()[-1]
    counts = line.removeprefix("[wam sweep] ").split(", elapsed ")[0]
    return counts, line.split("ETA ")[-1].split()[-1]


def test_a_trials_life_shows_in_the_progress_line_and_a_retry_in_its_tags(tmp_path, store, capsys):
    recorder, trial, client = _recorder(tmp_path, store, every_s=3600)  # started: running
    run_id = recorder.runs["t0"]
    assert _last_line(capsys) == ("0/1 done, 1 running, 0 failed", "?")
    recorder.on_trial_result(0, [], trial, {STEP_KEY: 0, "val/loss": 2.0})  # a step-0 metric is a point too
    assert recorder.progress.steps == {"t0": 0}
    recorder.progress.last_print -= recorder.progress.every_s
    recorder.on_trial_result(0, [], trial, {STEP_KEY: 5, "train/loss": 0.5})
    assert recorder.progress.steps == {"t0": 5}
    assert "0/1 done, 1 running" in capsys.readouterr().err  # results print the line too, at its interval
    trial.run_metadata = SimpleNamespace(pickled_error_filename=None)
    trial.local_path = None
    trial.get_pickled_error = lambda: NonFiniteLossError("loss is nan at step 6")
    recorder.on_trial_recover(0, [], trial)  # Tune retries it from its last checkpoint
    tags = client.get_run(run_id).data.tags
    assert tags[schema.RETRIES] == "1" and tags[schema.LAST_ERROR].startswith("non_finite_loss: ")
    assert _history(client, run_id) == [(5, 0.5)] and _history(client, run_id, "val/loss") == [(0, 2.0)]
    recorder.on_trial_start(0, [], trial)  # the retry: the same run, still one running
    assert recorder.runs == {"t0": run_id}
    assert _last_line(capsys) == ("0/1 done, 1 running, 0 failed", "min")  # 15 steps left at 5 steps' rate
    recorder.on_trial_recover(0, [], trial)
    assert client.get_run(run_id).data.tags[schema.RETRIES] == "2"
    recorder.on_trial_error(0, [], trial)
    assert _last_line(capsys) == ("0/1 done, 0 running, 1 failed", "min")
    assert recorder.progress.steps == {"t0": 20}  # an ended trial counts as all its steps
    recorder.kill_open("interrupted")  # an ended trial is not ended again
    assert client.get_run(run_id).info.status == "FAILED"
