"""wam.lifeline: a zombie or a recycled pid is not alive; exit_with ends its process once the
watched one is gone."""

from __future__ import annotations

import subprocess
import sys
import time

import psutil

from wam.lifeline import POLL_S, is_alive

WAIT_FOR = """
import sys, time
from wam.lifeline import exit_with
exit_with(int(sys.argv[1]))
print("watching", flush=True)
time.sleep(60)
"""


def test_a_killed_process_not_yet_reaped_is_not_alive():
    child = subprocess.Popen(["sleep", "60"])
    process = psutil.Process(child.pid)
    assert is_alive(process)
    child.kill()
    deadline = time.monotonic() + 10
    while process.status() != psutil.STATUS_ZOMBIE and time.monotonic() < deadline:
        time.sleep(0.05)
    assert process.status() == psutil.STATUS_ZOMBIE and not is_alive(process)  # dead, not reaped
    child.wait()
    assert not is_alive(process)


def test_exit_with_ends_its_process_soon_after_the_watched_one():
    watched = subprocess.Popen(["sleep", "60"])
    watcher = subprocess.Popen([sys.executable, "-c", WAIT_FOR, str(watched.pid)], stdout=subprocess.PIPE, text=True)
    try:
        assert watcher.stdout.readline().strip() == "watching"
        time.sleep(2 * POLL_S)
        assert watcher.poll() is None  # it waits while the watched process lives
        watched.kill()
        watched.wait()
        assert watcher.wait(timeout=5 * POLL_S + 5) == 1
    finally:
        watched.kill()
        watcher.kill()


def test_exit_with_a_process_already_gone_ends_at_once():
    gone = subprocess.Popen(["true"])
    gone.wait()
    command = [sys.executable, "-c", WAIT_FOR, str(gone.pid)]
    watcher = subprocess.run(command, capture_output=True, text=True, timeout=30)
    assert watcher.returncode == 1 and "watching" not in watcher.stdout
