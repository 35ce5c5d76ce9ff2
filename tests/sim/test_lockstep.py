"""LockstepRunner (eval.batch): episodes `batch` at a time in one process give each seed the
episode it gets alone, in the order of the seeds; act_fns that share a `batch` are answered by
one call per round, and a fault fails only the episodes it touched."""

from __future__ import annotations

import numpy as np
import pytest

from wam.config import TaskConfig
from wam.sim.evaluate import ExpertPolicy
from wam.sim.lockstep import LockstepRunner
from wam.sim.rollout import EpisodeJob, EpisodeRunner

from .simtools import IMAGE

TASK = TaskConfig(name="peg_insertion").model_dump()
SEEDS = [3, 4, 5, 6, 7]


def outcome(results):
    return [(r.seed, r.success, r.length, r.failure, r.final_proprio) for r in results]


def sequential(job, factory, seeds=SEEDS):
    with EpisodeRunner(job) as runner:
        return runner.map(seeds, video_first=False, factory=factory)


class Drift:
    """A batchable actor factory whose act_fns move along x by an amount set by the hand's y (so
    each episode's chunks depend on its own history); `calls` records the size of every batched
    call. stagger: seed s's episode ends after 1 + s % 3 chunks (a non-finite one), so slots
    refill at different rounds; alone: seeds whose act_fn has no `batch`; bad_seed: the seed
    whose input cannot be built; fault: "raise" or "short" (one chunk too few) for a call of
    more than one episode."""

    def __init__(self, stagger=False, alone=(), bad_seed=None, fault=None):
        self.calls: list[int] = []
        self.stagger, self.alone, self.bad_seed, self.fault = stagger, set(alone), bad_seed, fault

    def __call__(self, env, seed):
        actor = DriftActor(self, seed)
        return (lambda history: actor(history)) if seed in self.alone else actor

    def many(self, inputs):
        self.calls.append(len(inputs))
        if self.fault == "raise" and len(inputs) > 1:
            raise MemoryError("no room for this batch")
        chunks = [chunk(*x) for x in inputs]
        return chunks[:-1] if self.fault == "short" and len(inputs) > 1 else np.stack(chunks)


def chunk(proprio, last: bool):
    out = np.zeros((2, 7), dtype=np.float32)
    out[:, 0] = np.nan if last else 0.002 * np.cos(1000.0 * proprio[1])  # mm apart in y: far apart in x
    return out


class DriftActor:
    def __init__(self, factory: Drift, seed: int):
        self.factory, self.seed, self.batch, self.asked = factory, seed, factory.many, 0

    def prepare(self, history):
        if self.seed == self.factory.bad_seed:
            raise ValueError("no input for this seed")
        self.asked += 1
        return np.asarray(history["proprio"]), self.factory.stagger and self.asked > 1 + self.seed % 3

    def __call__(self, history):
        return self.batch([self.prepare(history)])[0]


def test_an_actor_called_alone_gives_every_seed_its_episode_in_order():
    """The expert (no `batch`) in 2 slots over 5 seeds: slots refill, results match one at a time."""
    job = EpisodeJob(TASK, IMAGE, ExpertPolicy(), execute=1, max_steps=40)
    with LockstepRunner(job, batch=2) as runner:
        together = runner.map(SEEDS, video_first=True, factory=None)
    alone = sequential(job, None)
    assert outcome(together) == outcome(alone)
    assert together[0].frames is not None and all(r.frames is None for r in together[1:])
    assert len(together[0].frames) == together[0].length + 1


def test_batched_act_fns_are_answered_together_and_act_as_alone():
    factory = Drift()
    job = EpisodeJob(TASK, IMAGE, factory, execute=2, max_steps=9)
    with LockstepRunner(job, batch=3) as runner:
        together = runner.map(SEEDS, video_first=True, factory=None)
        envs = list(runner._envs)
    assert all(env.client is None for env in envs)  # closed with the runner
    batched_calls = list(factory.calls)
    factory.calls.clear()
    alone = sequential(job, factory)
    assert outcome(together) == outcome(alone)
    assert {r.length for r in together} == {9} and len({tuple(r.final_proprio) for r in together}) == 5
    assert together[0].frames is not None and len(together[0].frames) == 10
    # 5 episodes x 5 chunks each: alone 25 calls of 1, together 3 at a time while 3 run
    assert factory.calls == [1] * 25
    assert batched_calls == [3] * 5 + [2] * 5


def test_episodes_that_end_at_other_rounds_and_actors_called_alone_mix_in_one_round():
    """Seeds 3..7 end after 2, 4, 6, 2, 4 steps (a non-finite chunk); seed 6's act_fn has no
    `batch` and is called alone beside the batch: every episode is the one it gets alone."""
    factory = Drift(stagger=True, alone={6})
    job = EpisodeJob(TASK, IMAGE, factory, execute=2, max_steps=9)
    with LockstepRunner(job, batch=3) as runner:
        together = runner.map(SEEDS, video_first=False, factory=None)
    batched_calls = list(factory.calls)
    factory.calls.clear()
    alone = sequential(job, Drift(stagger=True, alone={6}))
    assert outcome(together) == outcome(alone)
    assert [r.length for r in together] == [2, 4, 6, 2, 4]
    assert all("non-finite" in r.failure for r in together)
    # seeds 3, 4, 5 batched twice; then 3 has ended and 6 is called alone (a call of 1, its
    # act_fn asks the batch callable by itself) beside the batch of 4 and 5
    assert batched_calls[:4] == [3, 3, 1, 2]


def test_an_input_that_cannot_be_built_fails_only_its_episode():
    factory = Drift(bad_seed=5)
    job = EpisodeJob(TASK, IMAGE, factory, execute=2, max_steps=6)
    with LockstepRunner(job, batch=3) as runner:
        results = runner.map(SEEDS, video_first=False, factory=None)
    failed = {r.seed: r.failure for r in results if r.failure and "act_fn" in r.failure}
    assert list(failed) == [5] and "ValueError: no input for this seed" in failed[5]
    assert failed[5].startswith("act_fn failed at step 0")
    assert all(r.length == 6 for r in results if r.seed != 5)


@pytest.mark.parametrize(("fault", "says"), [("raise", "MemoryError: no room"), ("short", "returned 1 chunks")])
def test_a_batched_call_that_fails_is_asked_again_one_episode_at_a_time(fault, says):
    job = EpisodeJob(TASK, IMAGE, Drift(fault=fault), execute=2, max_steps=6)
    with pytest.warns(RuntimeWarning, match=f"batched act call for 2 episodes failed .*{says}.*each episode alone"):
        with LockstepRunner(job, batch=2) as runner:
            results = runner.map(SEEDS[:3], video_first=False, factory=None)
    assert outcome(results) == outcome(sequential(job, Drift(), SEEDS[:3]))
    assert all(r.length == 6 and r.failure.startswith("time limit") for r in results)


def test_a_runner_outside_its_block_refuses_and_a_batch_below_one_is_an_error():
    job = EpisodeJob(TASK, IMAGE, Drift(), execute=2, max_steps=6)
    with pytest.raises(RuntimeError, match="outside its `with` block"):
        LockstepRunner(job, batch=2).map(SEEDS, video_first=False, factory=None)
    with pytest.raises(ValueError, match="batch must be >= 1"):
        LockstepRunner(job, batch=0)
