"""EpisodeRunner: one worker runs the episodes in this process with one env it closes at the
end; a pool leaves the episodes still queued unrun when the caller leaves on an error, and
its processes end soon after a caller that is killed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import psutil
import pybullet as p
import pytest

from wam.config import TaskConfig
from wam.sim.rollout import _WORKER, EpisodeJob, EpisodeRunner, _worker_init, rollout

from .simtools import IMAGE

TASK = TaskConfig(name="peg_insertion").model_dump()


def slow(env, seed):
    """A picklable actor factory: zero actions, 0.2 s per chunk (later submissions queue up)."""

    def act(history):
        time.sleep(0.2)
        return np.zeros((1, 7))

    return act


def test_one_worker_runs_in_this_process_on_one_env_and_closes_it():
    """With workers=1 (the error message's advice for debugging) nothing is pickled: an actor
    factory that is a closure works, every episode gets the same env, and it is disconnected
    from pybullet when the runner closes."""
    envs = []

    def closure(env, seed):  # a local function: it could not be sent to a worker process
        envs.append(env)
        return lambda history: np.zeros((1, 7))

    job = EpisodeJob(TASK, IMAGE, closure, execute=1, max_steps=2)
    with EpisodeRunner(job, workers=1) as runner:
        results = runner.map([3, 4], video_first=False, factory=None)
        assert [r.seed for r in results] == [3, 4] and all(r.length == 2 for r in results)
        assert envs[0] is envs[1] and p.isConnected(envs[0].client)
    assert envs[0].client is None


def test_leaving_a_pool_on_an_error_cancels_the_episodes_still_queued():
    job = EpisodeJob(TASK, IMAGE, slow, execute=1, max_steps=3)
    futures = []
    with pytest.raises(KeyboardInterrupt):
        with EpisodeRunner(job, workers=2) as runner:
            futures += [runner.submit(seed) for seed in range(12)]
            raise KeyboardInterrupt
    cancelled = [f for f in futures if f.cancelled()]
    assert len(cancelled) >= 6, [f.cancelled() for f in futures]
    assert all(f.done() for f in futures)


# A caller that starts a pool of two workers on 80-s episodes, says so, then waits.
CALLER = """
import time
from wam.config import TaskConfig
from wam.sim.rollout import EpisodeJob, EpisodeRunner
from tests.sim.test_rollout import slow
job = EpisodeJob(TaskConfig(name="peg_insertion").model_dump(), 32, slow, execute=1, max_steps=400)
with EpisodeRunner(job, workers=2) as runner:
    futures = [runner.submit(seed) for seed in range(4)]
    while not any(f.running() for f in futures):
        time.sleep(0.1)
    print("running", flush=True)
    time.sleep(600)
"""


def test_a_pool_ends_soon_after_its_caller_is_killed():
    """SIGKILL of the caller mid-episode (a sweep trial's worker killed by Ray, a `wam demos
    collect` killed by the user): its episode workers, their forkserver and the resource
    tracker all end within a few seconds instead of waiting for work for ever."""
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    caller = subprocess.Popen([sys.executable, "-c", CALLER], cwd=root, stdout=subprocess.PIPE, text=True)
    try:
        assert caller.stdout.readline().strip() == "running"
        helpers = psutil.Process(caller.pid).children(recursive=True)
        assert len(helpers) >= 3, helpers  # the forkserver and the two workers, at least
    finally:
        caller.send_signal(signal.SIGKILL)
        caller.wait()
    gone, alive = psutil.wait_procs(helpers, timeout=10)
    for process in alive:
        process.kill()
    assert not alive, [" ".join(p.cmdline())[:80] for p in alive]


def test_nothing_is_recorded_unless_asked_and_one_runner_works_in_this_process_by_default():
    """Video frames and per-step records are opt-in (rollout, EpisodeJob.run, EpisodeRunner.submit
    and a job's record_steps all default to off), and a runner made without `workers` runs its
    episodes here (a closure, which no worker process could unpickle, works)."""
    envs = []

    def closure(env, seed):
        envs.append(env)
        return lambda history: np.zeros((1, 7))

    job = EpisodeJob(TASK, IMAGE, closure, execute=1, max_steps=2)
    with EpisodeRunner(job) as runner:
        results = [runner.result(runner.submit(3)), job.run(envs[0], 4)]
        results.append(rollout(envs[0], lambda history: np.zeros((1, 7)), 5, execute=1, max_steps=2))
    assert [r.length for r in results] == [2, 2, 2]
    assert all(r.frames is None and r.steps is None for r in results)


def _lifelines() -> int:
    return sum(t.name == "wam-lifeline" for t in threading.enumerate())


def test_a_worker_process_builds_its_env_once_and_runs_torch_on_one_thread():
    """What each worker process runs first (`_worker_init`), here in this process: torch, which
    policy evaluations preload, is limited to one intra-op thread per simulator process, and a
    lifeline to the caller's process is armed (wam.lifeline; here it watches this process)."""
    import torch

    threads, lifelines = torch.get_num_threads(), _lifelines()
    job = EpisodeJob(TASK, IMAGE, None, execute=1, max_steps=2)
    try:
        torch.set_num_threads(2)
        _worker_init(job, os.getpid())
        assert torch.get_num_threads() == 1 and _lifelines() == lifelines + 1
        assert _WORKER["job"] is job and p.isConnected(_WORKER["env"].client)
    finally:
        torch.set_num_threads(threads)
        if "env" in _WORKER:
            _WORKER.pop("env").close()
        _WORKER.clear()
