"""The one advisory file lock for every process that must not race another: demo collection into
a shared cache, the first migration of an embedded MLflow store, and one driver per sweep
(wam.sweep.driver). flock on local filesystems, not across NFS clients.

A flock belongs to the open file, so it goes with the process: a killed holder never leaves a
stale lock. The lock file itself stays (unlinking it while another process waits on it would
let a third lock a new file: two holders).
"""

from __future__ import annotations

import contextlib
import fcntl
from collections.abc import Iterator
from pathlib import Path


class LockHeld(Exception):
    """exclusive(wait=False) found the lock taken; `holder` is what its holder wrote in the file."""

    def __init__(self, path: Path, holder: str):
        super().__init__(f"{path} is held by {holder or 'another process'}")
        self.path, self.holder = path, holder


@contextlib.contextmanager
def exclusive(lock_path: Path, wait: bool = True, holder: str = "") -> Iterator[None]:
    """Hold an exclusive flock on `lock_path` (created with its folder). wait=True waits for the
    current holder; wait=False raises LockHeld at once instead. `holder` (e.g. "host:pid") is
    written into the file while it is held, for whoever is refused."""
    lock_path.parent.mkdir(parents=True, exist_ok=True)
    with open(lock_path, "a+") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            handle.seek(0)
            raise LockHeld(lock_path, handle.read().strip()) from None
        if holder:
            handle.seek(0)
            handle.truncate()
            handle.write(f"{holder}\n")
            handle.flush()
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
