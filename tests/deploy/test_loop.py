"""The control loop on a fake robot: which action each tick executes (synchronous and threaded),
the observation history, how episodes end, deadlines, misses and the one rate warning."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from tests.deploy.conftest import StampedPolicy, StepRobot, stamped_runner
from wam.deploy.loop import ControlLoop, RateWarning
from wam.deploy.stats import LoopStats

FAST = 2000.0  # Hz: timing is not what these tests look at
pytestmark = pytest.mark.filterwarnings("ignore::wam.deploy.loop.RateWarning")


def _run(policy, execute, robot, rate=FAST, episodes=1, n_obs=1, **loop) -> LoopStats:
    return ControlLoop(rate, **loop).run(robot, stamped_runner(policy, execute, n_obs), episodes)


def test_synchronous_chunks_run_their_first_execute_actions_each_from_the_latest_observation():
    robot, policy = StepRobot(), StampedPolicy(horizon=5)
    stats = _run(policy, 3, robot, max_steps=10)
    executed = np.stack(robot.actions[0])
    assert executed[:, 0].tolist() == list(range(10))  # every action meant for the tick that ran it
    assert executed[:, 1].tolist() == [0, 0, 0, 1, 1, 1, 2, 2, 2, 3]  # a new chunk every 3 ticks
    assert [t.step for t in stats.ticks if t.inference_ms is not None] == [0, 3, 6, 9]
    assert [t.chunk_step for t in stats.ticks] == [0, 1, 2] * 3 + [0]
    assert not any(t.in_flight or t.blocked or t.skipped for t in stats.ticks)


def test_the_history_repeats_the_first_frame_at_the_episode_start_and_restarts_per_episode():
    robot, policy = StepRobot(), StampedPolicy(horizon=2)
    stats = _run(policy, 2, robot, episodes=2, n_obs=3, max_steps=6)
    frames = [s.reshape(-1).tolist() for s in policy.seen]
    assert frames == [[0, 0, 0], [0, 1, 2], [2, 3, 4]] * 2
    assert policy.resets == 2 and [e.steps for e in stats.episodes] == [6, 6]
    assert [e.ended_by for e in stats.episodes] == ["max_steps"] * 2 and stats.episodes[0].success is None


def test_an_episode_ends_when_the_robot_says_done_and_records_its_success():
    class Done(StepRobot):
        def done(self):
            return len(self.actions[-1]) >= 4

        def success(self):
            return len(self.actions) == 2

    stats = _run(StampedPolicy(horizon=3), 3, Done(), episodes=2)
    assert [(e.steps, e.ended_by, e.success) for e in stats.episodes] == [(4, "robot", False), (4, "robot", True)]
    with pytest.raises(ValueError, match="StepRobot has no done"):
        _run(StampedPolicy(horizon=3), 3, StepRobot())


@pytest.mark.parametrize("rate", [0, -30.0, float("nan"), float("inf")])
def test_a_rate_that_is_not_a_positive_number_of_hz_is_refused(rate):
    with pytest.raises(ValueError, match="rate: expected a positive number of Hz"):
        ControlLoop(rate)


def test_ticks_sit_on_absolute_deadlines_so_work_inside_the_period_does_not_slow_the_rate():
    robot = StepRobot(act_s=0.01)  # 10 ms of the 33 ms period in every tick
    stats = _run(StampedPolicy(horizon=4), 4, robot, rate=30.0, max_steps=16)
    assert stats.deadline_misses == 0
    assert stats.achieved_hz == pytest.approx(30.0, rel=0.01)  # a sleep of one period after the work: ~23 Hz
    # a deadline grid keeps the rate; the wake-up jitter is the OS's (3.5 ms seen with two study
    # trials and the suite on 2 cores): well under the 33 ms period, not a few ms
    assert stats.jitter_ms < 8.0
    assert all(t.latency_ms >= 10.0 for t in stats.ticks)


def test_a_policy_slower_than_the_period_misses_the_deadlines_of_the_ticks_that_predict_and_warns_once():
    robot, policy = StepRobot(), StampedPolicy(horizon=4, sleep_s=0.05)  # 50 ms > 33 ms
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        stats = _run(policy, 4, robot, rate=30.0, episodes=2, max_steps=8)
    predicting = [t for t in stats.ticks if t.inference_ms is not None]
    assert len(predicting) == 4 and all(t.missed for t in predicting)
    assert all(t.inference_ms >= 50.0 for t in predicting)
    assert stats.deadline_misses - len(predicting) <= 1  # the other ticks have 33 ms to spare
    assert [e.deadline_misses >= 2 for e in stats.episodes] == [True, True]
    rate_warnings = [w for w in caught if issubclass(w.category, RateWarning)]
    assert len(rate_warnings) == 1
    first = LoopStats(30.0, False, stats.episodes[:1], [t for t in stats.ticks if t.episode == 0])
    text = str(rate_warnings[0].message)
    assert f"achieved {first.achieved_hz:.1f} Hz" in text and "did not hold 30 Hz" in text
    assert first.achieved_hz < 25.0  # a missed instant is dropped: the next tick waits for the grid


def test_threaded_inference_overlaps_execution_and_skips_the_actions_whose_ticks_are_over():
    robot, policy = StepRobot(), StampedPolicy(horizon=16, sleep_s=0.05)  # 1.5 periods per chunk
    stats = _run(policy, 4, robot, rate=30.0, max_steps=24, threaded=True)
    executed = np.stack(robot.actions[0])
    assert len(stats.ticks) == len(executed) == 24
    assert executed[:, 0].tolist() == list(range(24))  # C[d] on the d-th tick after C's observation
    adopted = [t for t in stats.ticks if t.inference_ms is not None]
    assert len(adopted) >= 5 and adopted[0].blocked and adopted[0].skipped == 0
    assert all(t.skipped >= 1 and t.chunk_step == t.skipped and not t.blocked for t in adopted[1:])
    summary = stats.summary()
    assert summary["in_flight_ticks"] >= len(adopted) - 1 and summary["skipped_actions"] >= len(adopted) - 1
    assert stats.deadline_misses <= 2  # only the first tick waits (for the first chunk)
    sync = _run(StampedPolicy(horizon=16, sleep_s=0.05), 4, StepRobot(), rate=30.0, max_steps=24)
    assert sync.deadline_misses >= 6 > stats.deadline_misses


def test_threaded_with_no_spare_actions_waits_for_every_chunk_like_the_synchronous_loop():
    robot = StepRobot()
    stats = _run(StampedPolicy(horizon=3), 3, robot, max_steps=9, threaded=True)
    assert np.stack(robot.actions[0])[:, 1].tolist() == [0, 0, 0, 1, 1, 1, 2, 2, 2]
    assert [t.blocked for t in stats.ticks if t.inference_ms is not None] == [True] * 3


def test_a_chunk_that_cannot_be_executed_names_the_policy_and_the_step():
    class Short(StampedPolicy):
        def predict_action_chunk(self, obs):
            return super().predict_action_chunk(obs)[:2]

    with pytest.raises(ValueError, match=r"stamped policy: predict_action_chunk at step 0 returned .* \(2, 2\)"):
        _run(Short(horizon=4), 3, StepRobot(), max_steps=4)


def test_an_observation_without_a_key_or_with_a_wrong_shape_is_named_with_the_step():
    class Missing(StepRobot):
        def observe(self):
            return {"image": np.zeros((3, 4, 4), np.float32)}

    class Wrong(StepRobot):
        def observe(self):
            return {"proprio": np.zeros(2, np.float32)} if self.actions[-1] else super().observe()

    with pytest.raises(ValueError, match=r"robot.observe\(\) at step 0 of episode 1: observation lacks \['proprio'\]"):
        _run(StampedPolicy(horizon=2), 2, Missing(), max_steps=3)
    with pytest.raises(
        ValueError, match=r"at step 1 of episode 1: observation 'proprio' has shape \(2,\), expected \(1,\)"
    ):
        _run(StampedPolicy(horizon=2), 2, Wrong(), n_obs=2, max_steps=3)


def test_the_run_writes_one_csv_row_per_tick_and_a_summary(tmp_path):
    import csv
    import json

    stats = _run(StampedPolicy(horizon=4), 2, StepRobot(), episodes=2, max_steps=5)
    steps, summary = stats.write(tmp_path / "out", {"target": "x"})
    rows = list(csv.DictReader(steps.open()))
    assert len(rows) == 10 and rows[7]["episode"] == "1" and rows[7]["step"] == "2"
    data = json.loads(summary.read_text())
    assert data["target"] == "x" and data["ticks"] == 10 and data["chunks"] == 6
    assert [e["steps"] for e in data["episodes"]] == [5, 5]
