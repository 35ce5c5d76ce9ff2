"""The fixed-rate control loop: a chunk policy drives a Robot at a target rate, receding horizon.

Every tick of an episode: observe (checked against the policy's inputs, wam.deploy.robot), push
the observation into the history of the last T frames (the first repeated at the episode start,
wam.sim.rollout.History, as `wam eval` does), take the next action of the current chunk (a new
chunk when its `execute` actions are used up), act, then sleep until the next tick. Ticks sit on
a grid of absolute deadlines t0 + m / rate (time.perf_counter; no drift): a tick whose act()
returns after its deadline is a miss, and the next tick starts at the next grid instant still
ahead, so missed instants are dropped, never made up in a burst.

Synchronous (default): the chunk is predicted in the tick that needs it, from the history ending
at that tick's observation, and its actions 0 .. execute-1 run on that tick and the following
ones: the same chunks and actions as wam.sim.rollout, so a deterministic policy on the pybullet
task (SimRobot) retraces `wam eval`'s episodes.

Threaded (`threaded=True`): predictions run in one worker thread, one at a time. Each chunk C
is predicted from the history ending at the observation of the tick that launched it, and
C[i] is the action for the i-th tick from that one. The next prediction is launched in the tick
whose action index into the current chunk reaches `execute` (where the synchronous loop would
predict), from that tick's observation; meanwhile the current chunk keeps running past
`execute` (its actions execute .. H-1). The new chunk is adopted at the first tick that starts
after it is ready: if d ticks have acted since its observation, its actions 0 .. d-1 are skipped
(those ticks are over) and that tick executes C[d]. If the current chunk is used up first, the
tick waits for the worker (`blocked`). A chunk adopted with d >= execute launches the next at
once. The first chunk of an episode is waited for (nothing else could be executed), so
H == execute, or a prediction as slow as H - execute ticks, degrades to the synchronous loop.

A policy error is never swallowed: it propagates from the tick that needs the chunk (the robot's
own code should stop the arm on an exception). If a run misses deadlines, one RateWarning says
so (at the end of the first episode that missed), with the measured rate.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Mapping
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import replace

import numpy as np

from wam.deploy.policy import Runner
from wam.deploy.robot import Robot, checked_observation, episode_done, episode_success, step_specs
from wam.deploy.stats import EpisodeOutcome, LoopStats, Tick
from wam.sim.rollout import History, check_chunk

DEFAULT_RATE_HZ = 30.0  # the paper's camera rate


class RateWarning(UserWarning):
    """The loop missed deadlines: the policy (or the robot) did not hold the target rate."""


class ControlLoop:
    """Runs episodes of a Runner's policy on a Robot (see the module docstring).

    rate_hz: ticks per second (> 0); threaded: predict in a worker thread; max_steps: actions
    per episode at most (None: until robot.done(), which the robot must then have)."""

    def __init__(self, rate_hz: float = DEFAULT_RATE_HZ, threaded: bool = False, max_steps: int | None = None):
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate: expected a positive number of Hz, got {rate_hz!r}")
        if max_steps is not None and max_steps < 1:
            raise ValueError(f"max_steps: expected at least 1 action per episode, got {max_steps}")
        self.rate_hz, self.threaded, self.max_steps = float(rate_hz), threaded, max_steps
        self.period = 1.0 / self.rate_hz

    def run(self, robot: Robot, runner: Runner, episodes: int = 1) -> LoopStats:
        """`episodes` episodes, one after the other; the robot's reset() between them is not timed."""
        if self.max_steps is None and getattr(robot, "done", None) is None:
            raise ValueError(f"{type(robot).__name__} has no done(): give the loop a max_steps")
        stats = LoopStats(self.rate_hz, self.threaded, [], [])
        worker = ThreadPoolExecutor(1, thread_name_prefix="wam-inference") if self.threaded else None
        run_start, warned = time.perf_counter(), False
        try:
            for index in range(episodes):
                outcome, ticks = self._episode(robot, runner, index, worker, run_start)
                stats.episodes.append(outcome)
                stats.ticks.extend(ticks)
                if outcome.deadline_misses and not warned:
                    episode = LoopStats(self.rate_hz, self.threaded, [outcome], ticks)
                    warnings.warn(self._rate_message(episode), RateWarning, stacklevel=2)
                    warned = True
        finally:
            if worker is not None:
                worker.shutdown(wait=True, cancel_futures=True)
        return stats

    def _rate_message(self, episode: LoopStats) -> str:
        s = episode.summary()
        return (
            f"the control loop did not hold {self.rate_hz:g} Hz: {s['deadline_misses']} of {s['ticks']} ticks of "
            f"episode {episode.episodes[0].index + 1} missed their deadline, achieved {s['achieved_hz']:.1f} Hz "
            f"(period {1000 * self.period:.1f} ms; latency p95 {s['latency_p95_ms']:.1f} ms, inference "
            f"{s['inference_p50_ms']:.1f} ms per chunk); warned once per run"
        )

    def _episode(
        self, robot: Robot, runner: Runner, index: int, worker: ThreadPoolExecutor | None, run_start: float
    ) -> tuple[EpisodeOutcome, list[Tick]]:
        robot.reset()
        runner.policy.reset()
        specs = step_specs(runner.observations, runner.n_obs)
        chunks = _Chunks(runner, worker)
        history: History | None = None
        ticks: list[Tick] = []
        t0, slot = time.perf_counter(), 0
        while True:
            start = time.perf_counter()
            step = len(ticks)
            obs = checked_observation(robot.observe(), specs, f"robot.observe() at step {step} of episode {index + 1}")
            if history is None:
                history = History(obs, runner.n_obs)
            else:
                history.push(obs)
            action, tick = chunks.next_action(history, index, step, start - run_start)
            robot.act(action)
            end = time.perf_counter()
            missed = end > t0 + (slot + 1) * self.period
            ticks.append(replace(tick, latency_ms=1000 * (end - start), missed=missed))
            done = episode_done(robot)
            if done or (self.max_steps is not None and len(ticks) >= self.max_steps):
                break
            slot = slot + 1 if not missed else math.floor((end - t0) / self.period) + 1
            time.sleep(max(0.0, t0 + slot * self.period - time.perf_counter()))
        chunks.finish()
        misses = sum(t.missed for t in ticks)
        outcome = EpisodeOutcome(index, len(ticks), episode_success(robot), "robot" if done else "max_steps", misses)
        return outcome, ticks


class _Chunks:
    """The receding-horizon schedule of one episode: which action each tick executes.

    `chunk` is being executed and `index` is the number of ticks since the observation it was
    predicted from (the next action is chunk[index]); `pending`, a prediction in the worker
    (threaded) launched `since_launch` ticks ago."""

    def __init__(self, runner: Runner, worker: ThreadPoolExecutor | None):
        self.runner, self.worker = runner, worker
        self.chunk: np.ndarray | None = None
        self.index = 0
        self.pending: Future[tuple[np.ndarray, float]] | None = None
        self.since_launch = 0

    def next_action(self, history: History, episode: int, step: int, start_s: float) -> tuple[np.ndarray, Tick]:
        """The action of this tick and its Tick (latency and miss filled in by the caller)."""
        adopted: tuple[float, int] | None = None
        blocked = False
        if self.pending is not None and self.pending.done():
            adopted = self._adopt()
        if (self.chunk is None or self.index >= self.runner.execute) and self.pending is None:
            self._launch(history.view(), step)
        if self.pending is not None and (self.worker is None or self.chunk is None or self.index >= len(self.chunk)):
            blocked = self.worker is not None
            adopted = self._adopt()
        assert self.chunk is not None  # adopted above at the episode's first tick
        action, chunk_step = self.chunk[self.index], self.index
        self.index += 1
        in_flight = self.pending is not None
        if in_flight:
            self.since_launch += 1
        inference_ms, skipped = adopted if adopted is not None else (None, 0)
        tick = Tick(
            episode=episode,
            step=step,
            start_s=start_s,
            latency_ms=0.0,
            missed=False,
            chunk_step=chunk_step,
            inference_ms=inference_ms,
            skipped=skipped,
            in_flight=in_flight,
            blocked=blocked,
        )
        return action, tick

    def _launch(self, obs: Mapping[str, np.ndarray], step: int) -> None:
        self.since_launch = 0
        if self.worker is None:
            self.pending = Future()
            self.pending.set_result(self._predict(obs, step))
        else:
            self.pending = self.worker.submit(self._predict, obs, step)

    def _predict(self, obs: Mapping[str, np.ndarray], step: int) -> tuple[np.ndarray, float]:
        """(checked (H, A) chunk, predict ms): runs in the worker thread when threaded."""
        r = self.runner
        start = time.perf_counter()
        raw = r.policy.predict_action_chunk(obs)
        ms = 1000 * (time.perf_counter() - start)
        return check_chunk(raw, r.execute, r.action_dim, f"{r.source}: predict_action_chunk at step {step}"), ms

    def _adopt(self) -> tuple[float, int]:
        """Make the pending prediction current (waiting for it if needed): (its ms, actions skipped)."""
        assert self.pending is not None
        self.chunk, ms = self.pending.result()
        self.pending, self.index = None, self.since_launch
        return ms, self.since_launch

    def finish(self) -> None:
        """Wait for a prediction still running at the episode's end (its error, if any, is raised)."""
        if self.pending is not None:
            self.pending.result()
            self.pending = None
