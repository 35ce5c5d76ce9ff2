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
    """A batchable actor factory whose act_fns move towards +x by an amount set by the first
    proprio value (so each episode's chunks depend on its own history); `calls` records the
    size of every batched call; `bad_seed`'s input cannot be built; `answer_short`: a call for
    more than one episode returns one chunk too few."""

    def __init__(self, bad_seed: int | None = None, answer_short: bool = False):
        self.calls: list[int] = []
        self.bad_seed, self.answer_short = bad_seed, answer_short

    def __call__(self, env, seed):
        return DriftActor(self, seed)

    def many(self, inputs):
        self.calls.append(len(inputs))
        chunks = [chunk(x) for x in inputs]
        return chunks[:-1] if self.answer_short and len(chunks) > 1 else np.stack(chunks)


def chunk(proprio):
    out = np.zeros((2, 7), dtype=np.float32)
    out[:, 0] = 0.002 * np.cos(1000.0 * proprio[1])  # mm apart in y: far apart in x
    return out


class DriftActor:
    def __init__(self, factory: Drift, seed: int):
        self.factory, self.seed, self.batch = factory, seed, factory.many

    def prepare(self, history):
        if self.seed == self.factory.bad_seed:
            raise ValueError("no input for this seed")
        return np.asarray(history["proprio"])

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
        together = runner.map(SEEDS, video_first=False, factory=None)
        envs = list(runner._envs)
    assert all(env.client is None for env in envs)  # closed with the runner
    batched_calls = list(factory.calls)
    factory.calls.clear()
    alone = sequential(job, factory)
    assert outcome(together) == outcome(alone)
    assert {r.length for r in together} == {9} and len({tuple(r.final_proprio) for r in together}) == 5
    # 5 episodes x 5 chunks each: alone 25 calls of 1, together 3 at a time while 3 run
    assert factory.calls == [1] * 25
    assert max(batched_calls) == 3 and sum(batched_calls) == 25 and len(batched_calls) < 25


def test_an_input_that_cannot_be_built_fails_only_its_episode():
    factory = Drift(bad_seed=5)
    job = EpisodeJob(TASK, IMAGE, factory, execute=2, max_steps=6)
    with LockstepRunner(job, batch=3) as runner:
        results = runner.map(SEEDS, video_first=False, factory=None)
    failed = {r.seed: r.failure for r in results if r.failure and "act_fn" in r.failure}
    assert list(failed) == [5] and "ValueError: no input for this seed" in failed[5]
    assert failed[5].startswith("act_fn failed at step 0")
    assert all(r.length == 6 for r in results if r.seed != 5)


def test_a_batched_call_that_answers_short_fails_the_episodes_it_was_asked_for():
    job = EpisodeJob(TASK, IMAGE, Drift(answer_short=True), execute=2, max_steps=6)
    with LockstepRunner(job, batch=2) as runner:
        results = runner.map(SEEDS[:3], video_first=False, factory=None)
    assert [r.length for r in results] == [0, 0, 6]  # the third ran alone: a batch of one answers
    for r in results[:2]:
        assert "ChunkError: a batched act call for 2 episodes returned 1 chunks" in r.failure


def test_a_runner_outside_its_block_refuses_and_a_batch_below_one_is_an_error():
    job = EpisodeJob(TASK, IMAGE, Drift(), execute=2, max_steps=6)
    with pytest.raises(RuntimeError, match="outside its `with` block"):
        LockstepRunner(job, batch=2).map(SEEDS, video_first=False, factory=None)
    with pytest.raises(ValueError, match="batch must be >= 1"):
        LockstepRunner(job, batch=0)
