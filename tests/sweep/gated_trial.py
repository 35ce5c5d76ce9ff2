"""Trial functions for driver tests (`--trial-fn tests.sweep.gated_trial:run`): each announces
that it started (a file `started-<trial folder>-<pid>` in $WAM_TEST_GATE), waits until the file
`release` appears there (at most 5 minutes), then trains the real tiny trial (`run`) or plays
the scripted one (`scripted`, tests.sweep.scripted_trial:run)."""

from __future__ import annotations

import os
import time
from pathlib import Path

from tests.sweep import scripted_trial
from wam.train import run_trial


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
