"""A trial function for storage tests (`--trial-fn tests.sweep.crashing_trial:run`): its first
attempt loses its node right after the first resume checkpoint reached Tune's storage (the
local trial folder is wiped, then it raises); the retry must resume from that storage."""

from __future__ import annotations

import shutil
from pathlib import Path

from wam.train import Callback, run_trial


class NodeLost(RuntimeError):
    """The simulated loss of a worker node (and of its disk)."""


class CrashAfterFirstCheckpoint(Callback):
    def __init__(self, inner: Callback, workdir: Path, marker: Path):
        self.inner, self.workdir, self.marker = inner, workdir, marker

    def on_metrics(self, step, metrics):
        self.inner.on_metrics(step, metrics)

    def on_checkpoint(self, step, path, is_best):
        self.inner.on_checkpoint(step, path, is_best)  # Tune persists it to storage first
        if not is_best:
            self.marker.write_text(str(step))
            shutil.rmtree(self.workdir, ignore_errors=True)
            raise NodeLost(f"simulated node loss after the checkpoint of step {step}")


def run(config, workdir: Path, callback):
    marker = Path(workdir).parent / f"crashed-{Path(workdir).name}"
    if not marker.exists():
        return run_trial(config, workdir, CrashAfterFirstCheckpoint(callback, Path(workdir), marker))
    return run_trial(config, workdir, callback)
