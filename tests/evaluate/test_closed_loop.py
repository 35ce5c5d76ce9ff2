"""Closed-loop evaluation of trained policies (wam.evaluate.closed_loop) on the real
peg_insertion env: shipped to worker processes, reused across evaluations, from checkpoints."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tests.sim.conftest import TINY_POLICY, tiny_config
from wam import make_policy
from wam.checkpoint import load_policy, save_checkpoint
from wam.configure import with_values
from wam.evaluate.actors import HeldTouch
from wam.evaluate.closed_loop import PolicyEvaluator, evaluate_checkpoint, evaluate_policy
from wam.policies import registered_policies
from wam.policies.base import eval_mode
from wam.train import run_trial


def test_policy_shipped_to_workers_acts_like_the_original():
    config = tiny_config(*TINY_POLICY, "task.max_steps=6", "horizon.execute=3")
    torch.manual_seed(0)
    policy = make_policy(config)
    serial = evaluate_policy(policy, config, step=7)
    parallel = evaluate_policy(
        policy, config.model_copy(update={"eval": config.eval.model_copy(update={"workers": 2})}), step=7
    )
    assert serial.step == 7 and policy.training  # evaluation restores the training mode
    for a, b in zip(serial.episodes, parallel.episodes):
        assert (a.length, a.failure) == (b.length, b.failure)
        np.testing.assert_allclose(a.final_proprio, b.final_proprio, atol=1e-5)
    # different seeds start differently, so the comparison above is not trivially equal
    assert serial.episodes[0].final_proprio != serial.episodes[1].final_proprio


def test_one_worker_pool_serves_every_evaluation_of_a_trial():
    config = tiny_config(*TINY_POLICY, "task.max_steps=4", "horizon.execute=2", "eval.workers=2")
    torch.manual_seed(0)
    policy = make_policy(config)
    with PolicyEvaluator(config) as evaluator:
        pool = evaluator.closed_loop.runner._pool
        first = evaluator.evaluate(policy, step=1)
        with torch.no_grad():
            for p in policy.parameters():
                p.add_(0.5 * torch.randn_like(p))  # new weights: the workers must use them
        second = evaluator.evaluate(policy, step=2)
        assert evaluator.closed_loop.runner._pool is pool
    serial = evaluate_policy(policy, config.model_copy(update={"eval": config.eval.model_copy(update={"workers": 1})}))
    for a, b in zip(second.episodes, serial.episodes):
        np.testing.assert_allclose(a.final_proprio, b.final_proprio, atol=1e-5)
    assert [e.final_proprio for e in first.episodes] != [e.final_proprio for e in second.episodes]


def test_a_policy_in_lockstep_answers_the_running_episodes_in_one_pass(monkeypatch):
    """eval.batch = 3 over 4 episodes: calls of 3 (then 1), the touch-held control's too; each
    row of a batched call is the chunk that row's input gets alone (to float rounding: the
    episodes then differ from one at a time by what the simulator makes of 1e-7; the lockstep
    itself hands each episode its own chunk, tests/sim/test_lockstep.py). A policy with
    per-episode state is refused."""
    config = tiny_config(*TINY_POLICY, "task.max_steps=6", "horizon.execute=2", "eval.episodes=4")
    torch.manual_seed(0)
    policy = make_policy(config)
    calls = []
    forward = policy.predict_action_chunk

    def recorded(obs):
        chunks = forward(obs)
        calls.append((obs, chunks))
        return chunks

    monkeypatch.setattr(policy, "predict_action_chunk", recorded)
    lockstep = with_values(config, {"eval.batch": 3})
    for hold_touch in (False, True):
        alone = evaluate_policy(policy, config, hold_touch=hold_touch)
        assert {len(chunks) for _, chunks in calls} == {1}
        calls.clear()
        together = evaluate_policy(policy, lockstep, hold_touch=hold_touch)
        assert [len(chunks) for _, chunks in calls] == [3, 3, 3, 1, 1, 1]  # 3 chunks of 2 steps each
        assert [e.seed for e in together.episodes] == [e.seed for e in alone.episodes]
        assert [e.length for e in together.episodes] == [6] * 4
        with torch.inference_mode(), eval_mode(policy):
            for obs, chunks in calls[:3]:
                rows = torch.cat([forward({k: v[i : i + 1] for k, v in obs.items()}) for i in range(3)])
                torch.testing.assert_close(chunks, rows, atol=1e-5, rtol=0)
        calls.clear()
    policy.__class__ = type("Remembers", (type(policy),), {"reset": lambda self: None})
    with pytest.raises(ValueError, match="Remembers keeps per-episode state"):
        evaluate_policy(policy, lockstep)


def test_a_sampling_policy_draws_the_evaluations_own_noise_and_leaves_the_callers_stream():
    """DP in lockstep: the same weights give the same episodes twice, and torch's global stream
    (a training trial's) is where it was before the evaluation."""
    config = tiny_config(
        *TINY_POLICY, "policy.name=dp", "task.max_steps=4", "horizon.execute=2", "eval.episodes=3", "eval.batch=2"
    )
    torch.manual_seed(0)
    policy = make_policy(config)
    before = torch.get_rng_state()
    first = evaluate_policy(policy, config)
    assert torch.equal(torch.get_rng_state(), before)
    again = evaluate_policy(policy, config)
    assert [e.final_proprio for e in first.episodes] == [e.final_proprio for e in again.episodes]
    assert len({tuple(e.final_proprio) for e in first.episodes}) == 3


def _checkpoint(tmp_path, *overrides):
    config = tiny_config(*TINY_POLICY, *overrides)
    path = tmp_path / "best.pt"
    save_checkpoint(path, {"config": config.to_dict(), "step": 0, "policy": make_policy(config).inference_state_dict()})
    return path


def test_checkpoint_that_does_not_fit_the_task(tmp_path):
    path = _checkpoint(tmp_path, "obs.proprio_dim=12")
    with pytest.raises(ValueError, match=r"proprio \(12,\).*proprio \(10,\)") as info:
        evaluate_checkpoint(path)
    assert str(path) in str(info.value) and "peg_insertion" in str(info.value)
    fitting = _checkpoint(tmp_path)
    with pytest.raises(ValueError, match=r"image \(3, 32, 32\).*image \(3, 48, 48\)"):
        evaluate_checkpoint(fitting, image_size=48)
    with pytest.raises(ValueError, match="only task"):
        evaluate_checkpoint(fitting, {"loss.vis": 0.0})
    result = evaluate_checkpoint(fitting, {"eval.episodes": 1, "task.max_steps": 3})
    assert len(result.episodes) == 1 and result.episodes[0].length == 3


@pytest.mark.slow
@pytest.mark.parametrize("name", registered_policies())
def test_every_policy_trains_and_evaluates_closed_loop_on_peg_insertion(name, tmp_path, monkeypatch):
    """The closed-loop smoke of each family: demos -> a few steps -> a real pybullet evaluation."""
    monkeypatch.setenv("WAM_DEMO_CACHE", str(tmp_path.parent / "smoke_demos"))
    config = tiny_config(
        *TINY_POLICY,
        f"policy.name={name}",
        "data.demos=2",
        "task.max_steps=30",
        "train.steps=2",
        "train.batch_size=4",
        "eval.every=2",
        "eval.episodes=1",
    )
    result = run_trial(config, tmp_path / "run")
    assert result.steps == 2 and 0.0 <= result.success_rate_final <= 1.0
    assert result.metrics["eval/episodes"] == 1 and result.deployable.exists()
    assert load_policy(result.deployable).config.policy.name == name


def test_a_held_touch_actor_sees_the_episodes_first_force_fields_and_everything_else_live():
    seen = []

    def factory(env, seed):
        return lambda history: seen.append({k: np.array(v) for k, v in history.items()}) or np.zeros((4, 7))

    act = HeldTouch(factory)(None, 0)
    for step in range(3):
        fields = {"tactile_left": np.full((3, 10, 14), step), "tactile_right": np.full((3, 10, 14), -step)}
        act({**fields, "proprio": [step]})
    assert [float(s["tactile_left"].max()) for s in seen] == [0.0, 0.0, 0.0]
    assert [float(s["tactile_right"].min()) for s in seen] == [0.0, 0.0, 0.0]
    assert [float(s["proprio"][0]) for s in seen] == [0.0, 1.0, 2.0]
    again = HeldTouch(factory)(None, 1)  # a new episode holds its own first reading
    assert act.batch is None  # the act_fn it wraps joins no batch: neither does it
    again({"tactile_left": np.full((3, 10, 14), 5.0), "tactile_right": np.zeros((3, 10, 14)), "proprio": [0]})
    assert float(seen[-1]["tactile_left"].max()) == 5.0


class Batchable:
    """A batchable act_fn (wam.sim.lockstep.BatchedActFn) whose prepare returns the history."""

    def __init__(self):
        self.batch = lambda inputs: np.zeros((len(inputs), 4, 7))

    def prepare(self, history):
        return history

    def __call__(self, history):
        return self.batch([self.prepare(history)])[0]


def test_a_held_touch_actor_joins_its_act_fns_batch_with_the_held_fields():
    inner = Batchable()
    act = HeldTouch(lambda env, seed: inner)(None, 0)
    assert act.batch is inner.batch
    fields = [{"tactile_left": np.full((3, 10, 14), step), "tactile_right": np.zeros((3, 10, 14))} for step in range(3)]
    prepared = [act.prepare({**f, "proprio": [step]}) for step, f in enumerate(fields)]
    assert [float(p["tactile_left"].max()) for p in prepared] == [0.0, 0.0, 0.0]
    assert [float(p["proprio"][0]) for p in prepared] == [0.0, 1.0, 2.0]
