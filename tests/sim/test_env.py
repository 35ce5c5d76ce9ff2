"""TaskEnv contract, for every task in TASKS: registry, observation layout, bad actions,
determinism, no success without the task's skill; solid rims and the socket yaw."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from wam.config import ConfigError, TaskConfig
from wam.configure import load_config
from wam.sim import TASKS, make_expert
from wam.sim.bodies import Box, body_pose
from wam.sim.tasks.insertion import InsertionTask
from wam.sim.tasks.threading import ThreadTask

from .simtools import GREY, IMAGE, env_factory, move_tip  # noqa: F401  (fixture)


def test_the_package_exports_the_registry_the_base_class_and_the_factories():
    """wam.sim resolves its public names on first use, from the modules that define them."""
    import wam.sim
    from wam.sim.env import TaskEnv
    from wam.sim.experts import make_expert as expert_factory
    from wam.sim.tasks import TASKS as registry

    assert sorted(wam.sim.__all__) == ["TASKS", "TaskEnv", "make_env", "make_expert"]
    assert (wam.sim.TASKS, wam.sim.TaskEnv, wam.sim.make_expert) == (registry, TaskEnv, expert_factory)
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        wam.sim.nope  # noqa: B018


def test_unknown_task_is_a_config_error_listing_the_known_ones():
    """task.name is a rule of the config, checked wherever a config is built (not by make_env)."""
    with pytest.raises(
        ConfigError, match="key 'task.name': unknown task 'nope'.*peg_insertion.*usb_insertion.*synthetic"
    ):
        load_config(None, ["task.name=nope"])


@pytest.mark.parametrize("name", sorted(TASKS))
def test_observation_layout(env_factory, name):
    env = env_factory(name)
    obs = env.reset(seed=1)
    assert obs["image"].dtype == np.uint8 and obs["image"].shape == (3, IMAGE, IMAGE)
    assert obs["image"].std() > 5  # a real picture, not a blank frame
    for pad in ("tactile_left", "tactile_right"):
        assert obs[pad].dtype == np.float32 and obs[pad].shape == (3, 10, 14)
    assert obs["proprio"].dtype == np.float32 and obs["proprio"].shape == (10,)
    pos, orn = env.robot.ee_pose()
    ee_rot = np.asarray(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
    np.testing.assert_allclose(obs["proprio"][:3], pos, atol=1e-6)
    np.testing.assert_allclose(obs["proprio"][3:9], np.r_[ee_rot[:, 0], ee_rot[:, 1]], atol=1e-6)  # the 6D rotation
    assert 0.0 < obs["proprio"][9] < 0.08  # the object is held: the gripper is partly closed
    assert env.time_limit == TaskConfig().max_steps and env.substeps == 24


@pytest.mark.parametrize("name", sorted(TASKS))
def test_bad_actions_are_value_errors(env_factory, name):
    env = env_factory(name)
    env.reset(seed=0)
    for bad, match in (
        (np.zeros(6), r"shape \(7,\)"),
        (np.zeros((1, 7)), r"shape \(7,\)"),
        (np.r_[np.nan, np.zeros(6)], "NaN"),
        (np.r_[np.zeros(6), np.inf], "NaN or inf"),
    ):
        with pytest.raises(ValueError, match=match):
            env.step(bad)
    assert env.steps == 0  # nothing was executed


def _expert_run(env, seed: int, steps: int):
    obs = env.reset(seed)
    first = {k: v.copy() for k, v in obs.items()}
    expert, trace = make_expert(env), []
    for _ in range(steps):
        action = expert.act(obs)
        obs, info = env.step(action)
        trace.append(np.r_[action, obs["proprio"], obs["tactile_left"].ravel()])
    return first, np.array(trace)


@pytest.mark.parametrize("name", sorted(TASKS))
def test_same_seed_same_start_and_same_expert_trajectory(env_factory, name):
    env, other = env_factory(name), env_factory(name)
    first_a, trace_a = _expert_run(env, 7, 12)
    first_b, trace_b = _expert_run(other, 7, 12)
    for key in first_a:
        np.testing.assert_array_equal(first_a[key], first_b[key], err_msg=key)
    np.testing.assert_array_equal(trace_a, trace_b)
    first_c, _ = _expert_run(env, 8, 0)
    assert not np.array_equal(first_a["proprio"], first_c["proprio"])


@pytest.mark.parametrize("name", sorted(TASKS))
def test_holding_still_or_pushing_blindly_down_never_succeeds(env_factory, name):
    env = env_factory(name)
    env.reset(seed=4)
    for action in [np.zeros(7)] * 15 + [np.r_[0.0, 0.0, -0.01, 0, 0, 0, 0.0]] * 25:
        _, info = env.step(action)
        assert not info["success"], (name, info)


SOCKETS = sorted(name for name, cls in TASKS.items() if issubclass(cls, InsertionTask))
HOLES = [name for name in SOCKETS if not issubclass(TASKS[name], ThreadTask)]  # thread: tests/sim/test_thread.py


@pytest.mark.parametrize("name", HOLES)
def test_plug_on_the_rim_with_3mm_offset_never_counts_as_inserted(env_factory, name):
    env = env_factory(name, clearance_mm=max(TASKS[name].clearance_mm))  # the widest hole: easiest to cheat into
    env.reset(seed=3)
    above_rim = env.socket_position() + np.array([0.003, 0.0, 0.004])
    move_tip(env, above_rim, 6)
    deepest = 0.0
    for _ in range(15):  # keep shoving down 10 mm per step into the rim
        _, info = env.step(np.r_[0.0, 0.0, -0.01, 0, 0, 0, 0.0])
        assert not info["success"]
        deepest = max(deepest, info["penetration_m"])
    rel, _ = env.tip_in_socket()
    assert -rel[2] < 0.003 and deepest < 0.003, (rel, deepest)  # it stayed on the rim


@pytest.mark.parametrize("name", SOCKETS)
def test_socket_yaw_is_drawn_per_seed_and_zero_turns_it_off(env_factory, name):
    turned, straight = env_factory(name), env_factory(name, socket_yaw_deg=0.0)
    yaws = []
    for seed in range(5):
        turned.reset(seed)
        straight.reset(seed)
        yaws.append(turned.socket_yaw)
        yaw = np.arctan2(*body_pose(turned.client, turned.socket.uid)[1][[1, 0], 0])
        assert np.isclose(yaw, turned.socket_yaw, atol=1e-6)
        assert straight.socket_yaw == 0.0 and np.allclose(body_pose(straight.client, straight.socket.uid)[1], np.eye(3))
        # every other draw of the seed is the same with the yaw off
        np.testing.assert_allclose(turned.socket_position(), straight.socket_position(), atol=1e-9)
        np.testing.assert_allclose(turned.scene.ee_start, straight.scene.ee_start, atol=1e-9)
    assert max(np.abs(yaws)) <= np.radians(30.0) and len(set(yaws)) == 5 and max(np.abs(yaws)) > np.radians(10.0)


@pytest.mark.parametrize("name", SOCKETS)
def test_the_coarse_estimate_is_off_by_task_offset_mm_in_every_direction(env_factory, name):
    """The expert's coarse estimate of the socket is off by 2-4 mm (task.offset_mm), in a
    direction drawn per seed, at the socket's top."""
    env = env_factory(name)
    errors, angles = [], []
    for seed in range(8):
        env.reset(seed)
        error = env.coarse_estimate - env.socket_position()
        errors.append(np.linalg.norm(error[:2]) * 1000.0)
        angles.append(np.arctan2(error[1], error[0]))
        assert error[2] == pytest.approx(0.0, abs=1e-6)
    assert 2.0 <= min(errors) and max(errors) <= 4.0 and max(errors) - min(errors) > 0.5, errors
    assert np.ptp(angles) > np.pi / 2, angles


def test_the_table_top_is_at_z_0_from_x_minus_0_1_to_1_1_m_and_y_plus_minus_0_6_m(env_factory):
    """The floor is the first body after the robot; its box read back from pybullet."""
    env = env_factory("peg_insertion")
    env.reset(seed=0)
    floor = sorted(env.bodies)[0]
    assert floor == env.robot.uid + 1
    low, high = p.getAABB(floor, physicsClientId=env.client)
    np.testing.assert_allclose(low, (-0.1, -0.6, -0.02), atol=1e-9)
    np.testing.assert_allclose(high, (1.1, 0.6, 0.0), atol=1e-9)


def test_one_control_step_is_a_tenth_of_a_second_of_physics_under_earths_gravity(env_factory):
    """A 1 cm cube let go 0.5 m above the table falls straight down for one step: 24 substeps of
    1/240 s at 9.81 m/s^2 (semi-implicit Euler, pybullet's linear damping 0.04) drop it 51.0 mm
    and leave it falling at 0.978 m/s."""
    env = env_factory("peg_insertion")
    env.reset(seed=0)
    cube = env.add_body((Box((0.005, 0.005, 0.005)),), (0.2, 0.4, 0.5), mass=0.01, rgba=GREY)
    env.step(np.r_[0.0, 0.0, 0.0, 0, 0, 0, 0.0])
    pos = p.getBasePositionAndOrientation(cube.uid, physicsClientId=env.client)[0]
    velocity = p.getBaseVelocity(cube.uid, physicsClientId=env.client)[0]
    np.testing.assert_allclose(pos[:2], (0.2, 0.4), atol=1e-9)
    assert 0.5 - pos[2] == pytest.approx(9.81 / 240**2 * 24 * 25 / 2, rel=0.01)
    np.testing.assert_allclose(velocity, (0.0, 0.0, -0.978), atol=0.002)


@pytest.mark.parametrize(
    "physics_hz, control_hz, substeps", [(240.0, 10.0, 24), (29.0, 10.0, 3), (10.0, 10.0, 1), (4.0, 10.0, 1)]
)
def test_physics_substeps_per_control_step_are_the_rates_ratio_rounded_and_at_least_one(
    env_factory, physics_hz, control_hz, substeps
):
    env = env_factory("peg_insertion", physics_hz=physics_hz, control_hz=control_hz)
    assert env.substeps == substeps


@pytest.mark.parametrize("physics_hz, settle_steps", [(240.0, 72), (29.0, 9), (31.0, 9)])
def test_a_reset_settles_the_grasp_for_0_3_s_to_the_nearest_physics_step(
    env_factory, monkeypatch, physics_hz, settle_steps
):
    """wam.sim.env.SETTLE_S of physics after the grasp closes: 8.7 steps at 29 Hz are 9."""
    env = env_factory("peg_insertion", physics_hz=physics_hz)
    steps, step = [], p.stepSimulation
    monkeypatch.setattr(p, "stepSimulation", lambda **kw: steps.append(1) or step(**kw))
    env.reset(seed=0)
    assert len(steps) == settle_steps


def test_an_episode_is_done_exactly_at_its_time_limit_and_closing_disconnects_once(env_factory):
    """task.max_steps=3, holding still: steps 1 and 2 are not done, step 3 is; close() ends the
    pybullet connection, and a second close() is harmless."""
    env = env_factory("peg_insertion", max_steps=3)
    env.reset(seed=0)
    done = [env.step(np.zeros(7))[1]["done"] for _ in range(3)]
    assert done == [False, False, True]
    client = env.client
    env.close()
    assert not p.isConnected(client) and env.client is None
    env.close()


@pytest.mark.parametrize("name", sorted(TASKS))
def test_every_task_starts_with_the_hand_on_its_start_pose_and_the_arm_clear_of_its_joint_limits(env_factory, name):
    """After the grasp has settled, the EE is within 0.5 mm of the scene's start, the held part
    within 1 mm of where the scene's grip puts it (ball sorting's ball sinks 0.6 mm into its
    cup) and every arm joint at least 0.5 rad inside the URDF's limits (the threading tasks
    start with the wrist 0.6 rad from its limit: a worse rest pose for the IK leaves them at a
    limit, or 9 cm off)."""
    env = env_factory(name)
    env.reset(seed=0)
    ee = env.robot.ee_pose()[0]
    assert np.linalg.norm(ee - env.scene.ee_start) < 0.0005
    held, rot = env.held_pose()
    assert np.linalg.norm(ee - held - rot @ np.asarray(env.scene.grip)) < 0.001
    for joint in range(7):
        info = p.getJointInfo(env.robot.uid, joint, physicsClientId=env.client)
        q = p.getJointState(env.robot.uid, joint, physicsClientId=env.client)[0]
        assert min(q - info[8], info[9] - q) > 0.5, (name, joint, q, info[8:10])
