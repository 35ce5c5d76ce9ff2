"""Trial functions for driver tests (`--trial-fn tests.sweep.gated_trial:run`): each announces
that it started (a file `started-<trial folder>-<pid>` in $WAM_TEST_GATE), waits until the file
`release` appears there (at most 5 minutes), then trains the real tiny trial (`run`) or plays
the scripted one (`scripted`, tests.sweep.scripted_trial:run). `halting` trains the real trial
without a gate, and its first attempt hangs after its first resume checkpoint (announced as
`halted-<trial folder>`) until its driver is killed."""

from __future__ import annotations

import os
import time
from pathlib import Path

from tests.sweep import scripted_trial
from wam.train import Callback, run_trial


def wait_at_gate(workdir: Path) -> None:
    """Announce this trial in $WAM_TEST_GATE, then wait for its `release` file (at most 5 minutes)."""
    gate = Path(os.environ["WAM_TEST_GATE"])
    (gate / f"started-{Path(workdir).name}-{os.getpid()}").write_text(str(os.getpid()))
    deadline = time.monotonic() + 300
    while not (gate / "release").exists() and time.monotonic() < deadline:
        time.sleep(0.2)


def run(config, workdir: Path, callback):
    wait_at_gate(workdir)
    return run_trial(config, workdir, callback)


def scripted(config, workdir: Path, callback):
    wait_at_gate(workdir)
    return scripted_trial.run(config, workdir, callback)


class HangAfterFirstCheckpoint(Callback):
    """Forwards every event; after the first resume checkpoint (last.pt) has gone on, writes
    `marker` and hangs (at most 5 minutes, then raises)."""

    def __init__(self, inner: Callback, marker: Path):
        self.inner, self.marker = inner, marker

    def on_metrics(self, step, metrics):
        self.inner.on_metrics(step, metrics)

    def on_history(self, points):
        self.inner.on_history(points)

    def on_checkpoint(self, step, path, is_best):
        self.inner.on_checkpoint(step, path, is_best)
        if not is_best:
            self.marker.write_text(str(step))
            time.sleep(300)
            raise TimeoutError("nobody killed the driver of a halted trial")


def halting(config, workdir: Path, callback):
    marker = Path(os.environ["WAM_TEST_GATE"]) / f"halted-{Path(workdir).name}"
    if marker.exists():
        return run_trial(config, workdir, callback)
    return run_trial(config, workdir, HangAfterFirstCheckpoint(callback, marker))
