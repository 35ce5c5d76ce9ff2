"""The driver's lock, its local-Ray environment and its watchdog, in this process (the
end-to-end checks with real drivers and a real Ray are in test_driver.py, marked slow)."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import threading
import time

import psutil
import pytest

from wam.lifeline import POLL_S
from wam.sweep.driver import driver_lock, local_ray_environment, start_watchdog, watch, with_descendants
from wam.sweep.yamlfile import SweepError

from .test_driver import wait_for


def test_a_second_driver_of_the_same_sweep_is_refused_naming_the_first_until_it_ends(tmp_path):
    with driver_lock(tmp_path / "s", "s", "hostA:11"):
        with pytest.raises(SweepError, match=r"sweep 's' is already being run by driver hostA:11 since "):
            with driver_lock(tmp_path / "s", "s", "hostB:22"):
                pass
        with driver_lock(tmp_path / "other", "other", "hostB:22"):  # another sweep is free
            pass
    with driver_lock(tmp_path / "s", "s", "hostB:22"):
        holder = (tmp_path / "s" / "driver.lock").read_text()
        assert holder.startswith("hostB:22 since ") and holder.count("\n") == 1 and "hostA" not in holder


def _handles_on(path) -> int:
    return sum(f.path == str(path) for f in psutil.Process().open_files())


def test_the_lock_leaves_no_open_handle_behind_whether_refused_or_ended_by_an_error(tmp_path):
    """What a driver that retries, or a long-lived process that runs many sweeps, would leak: the
    exception kept by the caller must not keep the lock file open."""
    lock = tmp_path / "s" / "driver.lock"
    with driver_lock(tmp_path / "s", "s", "hostA:11"):
        with pytest.raises(SweepError) as refused:
            with driver_lock(tmp_path / "s", "s", "hostB:22"):
                pass
        assert _handles_on(lock) == 1  # the holder's only
    with pytest.raises(KeyError) as failed:
        with driver_lock(tmp_path / "s", "s", "hostA:11"):
            raise KeyError("the sweep failed")
    assert _handles_on(lock) == 0 and refused.value and failed.value


def test_local_ray_gets_loopback_and_a_fresh_random_token(local_ray_env):
    local_ray_environment()
    token = os.environ["RAY_AUTH_TOKEN"]
    assert os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] == "0" and os.environ["RAY_AUTH_MODE"] == "token"
    assert len(token) == 64 and int(token, 16) >= 0
    local_ray_env.delenv("RAY_AUTH_TOKEN")
    local_ray_environment()
    assert os.environ["RAY_AUTH_TOKEN"] != token


def test_a_users_token_token_path_or_auth_mode_is_kept(local_ray_env):
    local_ray_env.setenv("RAY_AUTH_TOKEN", "mine")
    local_ray_environment()
    assert os.environ["RAY_AUTH_TOKEN"] == "mine"
    local_ray_env.delenv("RAY_AUTH_TOKEN")
    local_ray_env.setenv("RAY_AUTH_TOKEN_PATH", "/somewhere/token")
    local_ray_environment()
    assert "RAY_AUTH_TOKEN" not in os.environ
    local_ray_env.delenv("RAY_AUTH_TOKEN_PATH")
    local_ray_env.setenv("RAY_AUTH_MODE", "disabled")
    local_ray_environment()
    assert "RAY_AUTH_TOKEN" not in os.environ and os.environ["RAY_AUTH_MODE"] == "disabled"


# A stand-in driver: it starts a shell with two sleeping children, and a shell that leaves its
# sleeping child orphaned after a second (as a dying raylet leaves its workers), says so, waits.
DRIVER = (
    "import subprocess, sys, time\n"
    "subprocess.Popen(['sh', '-c', 'sleep 120 & sleep 120'])\n"
    "subprocess.Popen(['sh', '-c', 'sleep 121 & sleep 1'])\n"
    "time.sleep(0.5)\n"
    "print('ready', flush=True)\n"
    "time.sleep(120)\n"
)


def _thread_cpu_s(thread: threading.Thread) -> float:
    """CPU seconds one thread of this process has used (other threads left out)."""
    return next(t.user_time + t.system_time for t in psutil.Process().threads() if t.id == thread.native_id)


def test_the_watchdog_kills_what_the_driver_started_once_the_driver_is_killed():
    driver = subprocess.Popen([sys.executable, "-c", DRIVER], stdout=subprocess.PIPE, text=True)
    descendants = []
    try:
        assert driver.stdout.readline().strip() == "ready"
        descendants = psutil.Process(driver.pid).children(recursive=True)
        assert sorted(p.name() for p in descendants) == ["sh", "sh", "sleep", "sleep", "sleep", "sleep"]
        (orphan,) = [p for p in descendants if p.cmdline() == ["sleep", "121"]]
        watchdog = threading.Thread(target=watch, args=(driver.pid,), daemon=True)
        watchdog.start()
        cpu, wall = _thread_cpu_s(watchdog), time.monotonic()
        time.sleep(3 * POLL_S)  # it has seen them
        assert watchdog.is_alive()  # watching while the driver lives
        assert _thread_cpu_s(watchdog) - cpu < 0.3 * (time.monotonic() - wall)  # polling, not spinning
        deadline = time.monotonic() + 10
        while orphan.ppid() in {p.pid for p in descendants} and time.monotonic() < deadline:
            time.sleep(0.1)
        assert orphan.is_running() and orphan not in psutil.Process(driver.pid).children(recursive=True)
        driver.kill()  # SIGKILL: the driver cleans up nothing; it stays a zombie (not waited for)
        watchdog.join(timeout=10)
        assert not watchdog.is_alive()
        _, alive = psutil.wait_procs(descendants, timeout=5)
        assert alive == []
    finally:
        for process in [psutil.Process(driver.pid), *descendants]:
            with contextlib.suppress(psutil.Error):
                process.kill()
        driver.wait()


def test_a_watchdog_for_a_driver_already_gone_returns_at_once():
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    started = time.monotonic()
    watch(gone.pid)
    assert time.monotonic() - started < 1.0


def test_the_watchdog_lives_in_its_own_session_so_a_ctrl_c_to_the_driver_spares_it():
    watchdog = start_watchdog()
    try:
        process = psutil.Process(watchdog.pid)
        assert os.getsid(watchdog.pid) == watchdog.pid != os.getsid(0)
        # Popen returns once the exec has closed the child's descriptors; /proc/PID/cmdline
        # reads empty until the new image's arguments are in place a moment later
        command = wait_for(process.cmdline, timeout=10, what="the watchdog's command line")
        assert command[-3:] == ["-m", "wam.sweep.driver", str(os.getpid())]
    finally:
        watchdog.kill()
        watchdog.wait()


def test_what_a_remembered_process_started_since_is_a_victim_however_deep():
    """A process the watchdog saw starts a child that starts a grandchild after its last look
    (their driver already gone, so they are no longer its descendants): both are killed too."""
    seen = subprocess.Popen(["sh", "-c", "sh -c 'sleep 31 & wait' & wait"])
    try:
        process = psutil.Process(seen.pid)
        deadline = time.monotonic() + 10
        while len(process.children(recursive=True)) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        victims = with_descendants([process])
        assert sorted(p.name() for p in victims) == ["sh", "sh", "sleep"]
        assert victims[0] == process
    finally:
        for child in psutil.Process(seen.pid).children(recursive=True):
            child.kill()
        seen.kill()
        seen.wait()
