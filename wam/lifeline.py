"""Helper processes that end with the process they serve, however it ends (SIGKILL included).

- `is_alive(process)`: the process still runs (a zombie, dead but not yet reaped, does not;
  a recycled pid is told apart by psutil's creation time).
- `exit_with(pid)`: a daemon thread that ends this process (`os._exit`) within about POLL_S
  of process `pid` ending. An episode worker calls it with its EpisodeRunner's process: a
  ProcessPoolExecutor worker would otherwise wait for work for ever once its caller is
  killed (every worker holds a write end of the pool's call queue, so its read never sees
  end-of-file), and it keeps the pool's forkserver alive with it.
"""

from __future__ import annotations

import os
import threading
import time

import psutil

POLL_S = 0.5


def is_alive(process: psutil.Process) -> bool:
    try:
        return process.is_running() and process.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def exit_with(pid: int) -> None:
    """End this process soon after process `pid` ends (at once if it is already gone)."""
    try:
        process = psutil.Process(pid)
    except psutil.NoSuchProcess:
        os._exit(1)

    def watch() -> None:
        while is_alive(process):
            time.sleep(POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="wam-lifeline", daemon=True).start()
