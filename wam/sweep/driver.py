"""The sweep driver's own safety: one driver per sweep, a local Ray that only loopback can
reach, and no Ray process left behind when the driver dies.

- `driver_lock(folder)`: the one file lock (wam.locks), not waited for, on
  `<folder>/driver.lock` (the sweep's folder beside its store), holding the driver's host:pid.
  A second `wam sweep run` of the same sweep refuses at once, naming the running driver; the
  lock goes with the process, so a killed driver never leaves it stale.
- `local_ray_environment()`: set before `ray` is imported (Ray reads it at import time):
  RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 binds the GCS, raylet, workers and agents of a local Ray
  to 127.0.0.1, and a random per-driver token (RAY_AUTH_MODE=token, RAY_AUTH_TOKEN) makes
  Ray refuse any client that does not have it. A token the user exported is kept.
- `start_watchdog()`: a small process that watches the driver; when the driver is gone (even
  after SIGKILL) it kills every process the driver had started (the local Ray's GCS, raylet,
  workers, agents), within about a second.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import psutil

from wam.lifeline import POLL_S, is_alive
from wam.locks import LockHeld, exclusive
from wam.sweep.yamlfile import SweepError


@contextlib.contextmanager
def driver_lock(folder: Path, name: str, driver: str) -> Iterator[None]:
    """Hold `<folder>/driver.lock` for the sweep `name`; SweepError if another driver holds it."""
    path = folder / "driver.lock"
    try:
        with exclusive(path, wait=False, holder=f"{driver} since {time.strftime('%Y-%m-%d %H:%M:%S')}"):
            yield
    except LockHeld as held:
        if held.path != path:
            raise  # another lock, taken inside the sweep
        raise SweepError(
            f"sweep '{name}' is already being run by driver {held.holder or 'another process'} (lock {path}); "
            "wait for it to end, or stop it (Ctrl-C) and run again: finished trials are kept."
        ) from None


def local_ray_environment() -> None:
    """Environment of a loopback-only, token-protected local Ray (see the module docstring)."""
    os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
    os.environ.setdefault("RAY_AUTH_MODE", "token")
    if os.environ["RAY_AUTH_MODE"] == "token" and not os.environ.get("RAY_AUTH_TOKEN_PATH"):
        os.environ.setdefault("RAY_AUTH_TOKEN", secrets.token_hex(32))


def start_watchdog() -> subprocess.Popen:
    """Start the watchdog of this (driver) process; it exits by itself after the driver."""
    return subprocess.Popen(
        [sys.executable, "-m", "wam.sweep.driver", str(os.getpid())],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )


def watch(driver_pid: int) -> None:
    """Remember the driver's descendants while it lives; kill them once it is gone."""
    try:
        driver = psutil.Process(driver_pid)
    except psutil.NoSuchProcess:
        return
    me, seen = os.getpid(), {}
    while is_alive(driver):
        with contextlib.suppress(psutil.Error):
            seen.update({p.pid: p for p in driver.children(recursive=True) if p.pid != me})
        time.sleep(POLL_S)
    for process in with_descendants(list(seen.values())):
        with contextlib.suppress(psutil.Error):
            process.kill()


def with_descendants(remembered: list[psutil.Process]) -> list[psutil.Process]:
    """The remembered processes and every descendant they have now, however deep: what they
    started after the watchdog last looked (orphans of the driver, no longer its descendants)."""
    found = list(remembered)
    for process in remembered:
        with contextlib.suppress(psutil.Error):
            found += process.children(recursive=True)
    return found


if __name__ == "__main__":
    watch(int(sys.argv[1]))
