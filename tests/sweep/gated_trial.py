"""A trial function for driver tests (`--trial-fn tests.sweep.gated_trial:run`): it announces
that it started (a file `started-<trial id>` in $WAM_TEST_GATE), waits until the file
`release` appears there (at most 5 minutes), then trains the real tiny trial."""

from __future__ import annotations

import os
import time
from pathlib import Path

from wam.train import run_trial


def run(config, workdir: Path, callback):
    gate = Path(os.environ["WAM_TEST_GATE"])
    (gate / f"started-{Path(workdir).name}-{os.getpid()}").write_text(str(os.getpid()))
    deadline = time.monotonic() + 300
    while not (gate / "release").exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    return run_trial(config, workdir, callback)
