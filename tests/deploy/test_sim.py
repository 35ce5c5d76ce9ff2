"""The control loop on the pybullet task retraces `wam eval`: the same per-seed successes and the
same trajectories (final proprio) for a PyTorch checkpoint, its ONNX export and the scripted
expert, from the same evaluation seeds (wam.sim.evaluate.eval_seeds)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.deploy.conftest import SIM_OVERRIDES, RecordingSimRobot
from tests.sim.conftest import tiny_config
from wam.data.obs import raw_to_policy
from wam.deploy.loop import ControlLoop
from wam.deploy.policy import Runner, load_runner
from wam.deploy.torch_policy import TorchChunkPolicy
from wam.evaluate.closed_loop import evaluate_checkpoint, with_eval_overrides
from wam.runtime import ExportedPolicy
from wam.runtime.manifest import ObservationSpec
from wam.sim.evaluate import ExpertPolicy, eval_seeds, evaluate_callable, run_eval

pytestmark = pytest.mark.filterwarnings("ignore::wam.deploy.loop.RateWarning")


def _loop_run(runner: Runner, config, episodes: int):
    with RecordingSimRobot(config, eval_seeds(config)) as robot:
        stats = ControlLoop(1000.0).run(robot, runner, episodes)
    return stats, robot.finals


def _assert_same_episodes(stats, finals, reference):
    assert [e.success for e in stats.episodes] == [e.success for e in reference.episodes]
    assert [e.steps for e in stats.episodes] == [e.length for e in reference.episodes]
    for final, episode in zip(finals, reference.episodes):
        np.testing.assert_allclose(final, episode.final_proprio, atol=1e-5)
    assert finals[0] != finals[1]  # the seeds differ, so the equality above is not trivial


@pytest.fixture(scope="module")
def reference(tiny_target):
    """`wam eval`'s episodes of the tiny checkpoint on peg insertion."""
    return evaluate_checkpoint(tiny_target[0], SIM_OVERRIDES)


def test_the_loop_gives_wam_evals_episodes_for_a_checkpoint(tiny_target, reference):
    runner = load_runner(tiny_target[0])
    assert isinstance(runner.policy, TorchChunkPolicy)
    stats, finals = _loop_run(runner, with_eval_overrides(runner.config, SIM_OVERRIDES, "test"), 2)
    _assert_same_episodes(stats, finals, reference)
    assert [t.step for t in stats.ticks if t.inference_ms is not None] == [0, 8] * 2  # horizon.execute = 8


def _exported_actor(policy: ExportedPolicy, config):
    """`wam eval`'s actor form ((env, seed) -> act_fn of raw env observations) of an export."""

    def factory(env, seed):
        policy.reset()
        return lambda raw: policy.predict_action_chunk({k: v.numpy() for k, v in raw_to_policy(raw, config).items()})

    return factory


def test_the_loop_gives_the_closed_loop_evaluators_episodes_for_an_onnx_export(tiny_target, reference):
    """The export's chunks differ from PyTorch's by ~1e-7 m, but the 32 px uint8 camera turns the
    few-um difference this makes into other pixel values and the untrained policy amplifies
    those: the trajectory is compared with `wam eval`'s closed-loop evaluator running the same
    export, the successes also with the checkpoint's."""
    runner = load_runner(tiny_target[1])
    assert isinstance(runner.policy, ExportedPolicy)
    config = with_eval_overrides(runner.config, SIM_OVERRIDES, "test")
    exported = run_eval(_exported_actor(runner.policy, config), config, runner.execute, runner.n_obs)
    stats, finals = _loop_run(runner, config, 2)
    _assert_same_episodes(stats, finals, exported)
    assert [e.success for e in stats.episodes] == [e.success for e in reference.episodes]


class ExpertChunks:
    """The scripted expert (noise 0) as a chunk policy: one action per chunk, computed from the
    SimRobot's env and raw observation (privileged state), as ExpertPolicy's actor does."""

    def __init__(self, robot: RecordingSimRobot):
        self.robot = robot

    def reset(self) -> None:
        self.act = ExpertPolicy(0.0)(self.robot.env, self.robot.seed)

    def predict_action_chunk(self, obs):
        return self.act(self.robot.raw)


def test_the_scripted_expert_succeeds_on_the_same_seeds_in_the_loop_as_in_wam_eval():
    config = tiny_config("task.max_steps=40", "eval.episodes=2")
    reference = evaluate_callable(ExpertPolicy(0.0), config, execute=1, n_obs=1)
    with RecordingSimRobot(config, eval_seeds(config)) as robot:
        proprio = ObservationSpec("proprio", (10,), "float32", "")  # checked by the loop, unread by the expert
        runner = Runner(ExpertChunks(robot), 1, 1, 7, (proprio,), config, "expert")
        stats = ControlLoop(1000.0).run(robot, runner, 2)
    assert sum(e.success for e in reference.episodes) == 2
    _assert_same_episodes(stats, robot.finals, reference)
    assert [e.ended_by for e in stats.episodes] == ["robot", "robot"]
