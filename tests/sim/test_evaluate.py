"""Closed-loop evaluation of actors (no policy: act_fn stubs, the expert, the zero policy) on
the real peg_insertion env (32 px, a few short episodes)."""

from __future__ import annotations

import re

import numpy as np
import psutil
import pytest
import torch

from wam.data.obs import ObsHistory, env_obs_to_policy
from wam.sim import make_env
from wam.sim.evaluate import ClosedLoopEvaluator, EvalResult, ExpertPolicy, ZeroPolicy, evaluate_callable
from wam.sim.rollout import EpisodeResult, rollout

from .conftest import tiny_config


class BreaksAfter:
    """Zero chunks for `good` calls, then `bad` (a NaN chunk, a wrong shape, a single action
    instead of a chunk, a chunk shorter than execute, or an exception)."""

    def __init__(self, good: int, bad: str):
        self.good, self.bad = good, bad

    def __call__(self, env, seed):
        calls = []

        def act(history):
            calls.append(1)
            if len(calls) <= self.good:
                return np.zeros((4, 7))
            if self.bad == "nan":
                return np.full((4, 7), np.nan)
            if self.bad == "shape":
                return np.zeros((4, 6))
            if self.bad == "flat":
                return np.zeros(7)
            if self.bad == "short":
                return np.zeros((1, 7))
            raise RuntimeError("policy exploded")

        return act


@pytest.mark.parametrize(
    "bad, reason",
    [
        ("nan", "non-finite"),
        ("shape", r"shape \(4, 6\)"),
        ("flat", r"shape \(7,\), expected \(H, 7\)"),
        ("short", r"shape \(1, 7\), expected \(H, 7\) with H >= execute = 2"),
        ("raise", "RuntimeError: policy exploded"),
    ],
)
def test_broken_act_fn_is_a_recorded_failure(bad, reason):
    config = tiny_config("eval.episodes=1", "task.max_steps=20", "horizon.execute=2")
    result = evaluate_callable(BreaksAfter(2, bad), config)
    (episode,) = result.episodes
    assert not episode.success and result.success_rate == 0.0
    assert episode.length == 4  # two good chunks of execute = 2 steps ran before the bad one
    assert "step 4" in episode.failure
    assert re.search(reason, episode.failure), episode.failure


def test_the_time_limit_ends_an_episode_in_the_middle_of_a_chunk():
    config = tiny_config("eval.episodes=1", "task.max_steps=5", "horizon.execute=4")
    (episode,) = evaluate_callable(ZeroPolicy(horizon=4), config).episodes
    assert (episode.success, episode.length) == (False, 5)
    assert episode.failure == "time limit: no success within 5 steps"


def test_an_episode_ends_at_its_first_successful_step_even_in_the_middle_of_a_chunk():
    """The expert's actions of one successful episode, replayed four at a time (and zeros after
    them): the replay succeeds at the same step, not at the end of that step's chunk."""
    config = tiny_config("eval.episodes=1")
    env = make_env(config.task, config.obs.image_size)
    try:
        recorded = rollout(env, ExpertPolicy()(env, 11), seed=11, execute=1, record_steps=True)
        assert recorded.success and recorded.length % 4 != 0, recorded.length  # it ends inside a chunk
        actions = np.concatenate([recorded.steps["action"], np.zeros((8, 7), np.float32)])
        starts = iter(range(0, len(actions), 4))

        def four_at_a_time(history):
            start = next(starts)
            return actions[start : start + 4]

        replay = rollout(env, four_at_a_time, seed=11, execute=4)
    finally:
        env.close()
    assert (replay.success, replay.length) == (True, recorded.length)


def test_expert_parallel_equals_serial():
    config = tiny_config("eval.episodes=3")
    serial = evaluate_callable(ExpertPolicy(), config, execute=1, n_obs=1)
    parallel = evaluate_callable(
        ExpertPolicy(),
        config.model_copy(update={"eval": config.eval.model_copy(update={"workers": 2})}),
        execute=1,
        n_obs=1,
    )
    assert [e.seed for e in serial.episodes] == [100_000, 100_001, 100_002]
    for a, b in zip(serial.episodes, parallel.episodes):
        assert (a.seed, a.success, a.length, a.failure) == (b.seed, b.success, b.length, b.failure)
        assert a.final_proprio == b.final_proprio
    assert serial.success_rate >= 2 / 3, serial.summary()


def test_the_noisy_experts_stream_is_the_documented_one():
    """default_rng([seed, 1]): noisy demonstrations made today and cached ones agree."""
    actor = ExpertPolicy(noise=1.0)(None, 7)
    np.testing.assert_array_equal(actor.rng.normal(size=5), np.random.default_rng([7, 1]).normal(size=5))


def test_observation_history_matches_training():
    config = tiny_config("policy.name=dp", "horizon.obs=3")
    env = make_env(config.task, config.obs.image_size)
    try:
        seen = []

        def act(history):
            seen.append(env_obs_to_policy(history, config))
            return np.zeros((1, 7))

        rollout(env, act, seed=5, execute=1, max_steps=4, n_obs=3)
        reference, history = [], ObsHistory(config)
        obs = env.reset(5)
        for _ in range(4):
            reference.append(history.push(obs))
            obs, _ = env.step(np.zeros(7))
    finally:
        env.close()
    assert len(seen) == 4
    for got, want in zip(seen, reference):
        assert got.keys() == want.keys()
        assert all(torch.equal(got[k], want[k]) for k in got)


def test_an_evaluation_s_rate_and_length_are_means_over_its_episodes_and_its_dict_leaves_out_arrays():
    frames, steps = [np.zeros((2, 2, 3), np.uint8)], {"action": np.zeros((3, 7))}
    episodes = [
        EpisodeResult(seed=s, success=ok, length=n, frames=frames, steps=steps)
        for s, ok, n in [(0, True, 10), (1, True, 20), (2, False, 30), (3, True, 60)]
    ]
    result = EvalResult.from_episodes(episodes, step=7)
    assert (result.success_rate, result.mean_length, result.step) == (0.75, 30.0, 7)
    empty = EvalResult.from_episodes([])
    assert np.isnan(empty.success_rate) and np.isnan(empty.mean_length)
    saved = result.to_dict()
    assert (saved["success_rate"], saved["mean_length"], saved["step"], saved["video_path"]) == (0.75, 30.0, 7, None)
    assert [e["seed"] for e in saved["episodes"]] == [0, 1, 2, 3]
    assert all(e.keys() == {"seed", "success", "length", "failure", "final_proprio"} for e in saved["episodes"])


@pytest.mark.parametrize("workers, episodes, used", [(1, 3, 1), (4, 3, 3), (4, 1, 1), (2, 5, 2)])
def test_the_evaluator_uses_at_most_one_worker_per_episode(workers, episodes, used):
    config = tiny_config(f"eval.episodes={episodes}", f"eval.workers={workers}")
    evaluator = ClosedLoopEvaluator(config, execute=1, n_obs=1)
    assert evaluator.runner.workers == used and evaluator.parallel == (used > 1)


def test_video_of_the_first_episode(tmp_path):
    """A video path asks for the first episode's video; so does eval.video (frames recorded);
    with neither, no frames are kept."""
    config = tiny_config("eval.video=false", "task.max_steps=5")
    result = evaluate_callable(ZeroPolicy(16), config, video_path=tmp_path / "zero.gif")
    assert result.video_path.stat().st_size > 0
    assert len(result.episodes[0].frames) == result.episodes[0].length + 1
    assert result.episodes[1].frames is None
    assert evaluate_callable(ZeroPolicy(16), config).episodes[0].frames is None
    recorded = evaluate_callable(ZeroPolicy(16), tiny_config("eval.video=true", "task.max_steps=5"))
    assert len(recorded.episodes[0].frames) == recorded.episodes[0].length + 1 and recorded.video_path is None
    with pytest.raises(ValueError, match="imageio-ffmpeg|unknown format"):
        evaluate_callable(ZeroPolicy(16), config, video_path=tmp_path / "zero.avi")


def test_the_evaluator_stops_its_worker_pool_when_it_closes():
    """The pool stays up across evaluations of one trial and is gone once the evaluator closes:
    a trial that evaluates every eval.every steps leaves no worker processes behind. (A first
    evaluator starts what multiprocessing keeps for the whole process: its fork server.)"""
    config = tiny_config("eval.episodes=2", "eval.workers=2", "task.max_steps=4")
    me = psutil.Process()

    def children() -> set[int]:
        return {c.pid for c in me.children(recursive=True) if c.status() != psutil.STATUS_ZOMBIE}

    with ClosedLoopEvaluator(config, execute=1, n_obs=1) as evaluator:
        evaluator.evaluate(ZeroPolicy(horizon=1))
    before = children()
    with ClosedLoopEvaluator(config, execute=1, n_obs=1) as evaluator:
        for _ in range(2):
            assert len(evaluator.evaluate(ZeroPolicy(horizon=1)).episodes) == 2
        workers = children() - before
        assert len(workers) >= 2
    assert children() == before
