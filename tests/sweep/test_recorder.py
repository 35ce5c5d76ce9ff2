"""The recorder's pure parts: which result keys become MLflow metrics, how a failure is named,
and the progress line (the Tune callbacks themselves run in the slow end-to-end tests)."""

from __future__ import annotations

import math
import time

import pytest
from ray.exceptions import RayTaskError

from wam.sweep.recorder import Progress, failure_reason, result_metrics
from wam.sweep.trainable import FINAL_KEY, OBJECTIVE_KEY, STEP_KEY
from wam.train import NonFiniteLossError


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
    progress = Progress(total=4, steps_per_trial=100, every_s=15.0)
    assert math.isnan(progress.eta_s())  # nothing done yet
    progress.start = time.monotonic() - 30.0  # 30 s into the sweep
    progress.steps = {"a": 100, "b": 50}
    assert progress.eta_s() == pytest.approx((400 - 150) * 30.0 / 150, rel=0.01)
    progress.done, progress.running = 1, {"b"}
    progress.show()  # never printed before: printed
    progress.show()  # 0 s since the last line: not printed
    progress.show(force=True)
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 2 and lines[0] == lines[1]
    assert lines[0] == "[wam sweep] 1/4 done, 1 running, 0 failed, elapsed 0.5 min, ETA 0.8 min"
