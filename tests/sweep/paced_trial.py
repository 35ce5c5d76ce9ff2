"""A trial function for the tracking-outage tests (`--trial-fn tests.sweep.paced_trial:run`): no
training; one metric point every $WAM_TEST_PAUSE_S seconds (default 0.5) for $WAM_TEST_STEPS
steps (default 60), announced in $WAM_TEST_GATE/progress-<trial> (its latest step), a
checkpoint after the last step whose bytes name the trial, then the end."""

from __future__ import annotations

import os
import time
from pathlib import Path

from wam.train import TrialResult


def checkpoint_bytes(trial: str) -> bytes:
    return f"best.pt of {trial}".encode()


def run(config, workdir: Path, callback) -> TrialResult:
    steps, pause = int(os.environ.get("WAM_TEST_STEPS", "60")), float(os.environ.get("WAM_TEST_PAUSE_S", "0.5"))
    gate, trial = Path(os.environ["WAM_TEST_GATE"]), Path(workdir).name
    for step in range(1, steps + 1):
        callback.on_metrics(step, {"train/loss": 1.0 / step})
        (gate / f"progress-{trial}").write_text(str(step))
        time.sleep(pause)
    best = Path(workdir) / "checkpoints" / "best.pt"
    best.parent.mkdir(parents=True, exist_ok=True)
    best.write_bytes(checkpoint_bytes(trial))
    callback.on_checkpoint(steps, best, is_best=True)
    return TrialResult(
        steps=steps,
        success_rate_best=None,
        success_rate_final=None,
        best_checkpoint=best,
        deployable=best,
        metrics={"train/loss": 1.0 / steps},
    )
