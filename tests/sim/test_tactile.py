"""TacFF sensor: quiet in free air, alive at contact (every task), structured on a rim, shear
that follows the push, no friction left locked in the grasp after a knock."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from wam.sim import TASKS
from wam.sim.bodies import Box
from wam.sim.robot import FINGERS
from wam.sim.signals import CONTACT_N, contact_signal

from .simtools import GREY, env_factory, move_tip  # noqa: F401  (fixture)


def _both(obs) -> np.ndarray:
    return np.stack([obs["tactile_left"], obs["tactile_right"]])  # (2, 3, 10, 14) N


def _move_ee(env, delta: np.ndarray, steps: int):
    """Drive the EE by delta (m, world) over `steps` steps, gripper target unchanged from its
    start (closed on the held object, open when the hand starts open); returns the last obs."""
    goal, grip = env.robot.ee_pose()[0] + delta, 0.0 if env.scene.grasped else 0.08
    for _ in range(steps):
        obs, _ = env.step(np.r_[np.clip(goal - env.robot.ee_pose()[0], -0.01, 0.01), 0, 0, 0, grip])
    return obs


@pytest.mark.parametrize("name", sorted(TASKS))
def test_free_air_reads_about_zero(env_factory, name):
    env = env_factory(name)
    for seed in (0, 1):
        obs = env.reset(seed)
        assert np.abs(_both(obs)).max() < 0.05
        obs = _move_ee(env, np.array([0.01, -0.01, 0.02]), 5)  # moving, touching nothing new
        assert contact_signal(obs) < 1.0, (name, seed, contact_signal(obs))


@pytest.mark.parametrize("name", sorted(TASKS))
def test_touch_registers_at_contact(env_factory, name):
    """Straight down with the gripper closing: the pads feel the first thing the held object
    (or, for ball sorting, the closing hand) meets."""
    env = env_factory(name)
    obs = env.reset(2)
    for _ in range(30):
        obs, _ = env.step(np.r_[0.0, 0.0, -0.01, 0, 0, 0, 0.0])
        if contact_signal(obs) > CONTACT_N:
            break
    assert contact_signal(obs) > CONTACT_N, (name, contact_signal(obs))


def test_pressing_on_the_rim_gives_a_strong_structured_field(env_factory):
    env = env_factory("peg_insertion", socket_yaw_deg=0.0)
    env.reset(seed=1)
    move_tip(env, env.socket_position() + np.array([0.004, 0.0, 0.003]), 6)
    obs, _ = move_tip(env, env.socket_position() + np.array([0.004, 0.0, -0.004]), 2)
    field = _both(obs)
    assert np.abs(field[:, 2]).sum() > 5.0  # vertical shear: the rim pushes the peg up in the grasp
    per_column = np.abs(field).sum(axis=(0, 1, 2))  # (14,) the 12 mm peg covers only part of the 17.4 mm pad
    assert per_column.min() < 0.05 * per_column.max()
    assert per_column.max() > 0.5


def test_a_knock_leaves_no_shear_behind(env_factory):
    """After pressing on the rim and lifting clear, the tared shear is back near 0: the
    solver's equal-and-opposite squeeze is not read as shear (tactile.py)."""
    env = env_factory("peg_insertion", socket_yaw_deg=0.0)
    env.reset(seed=1)
    move_tip(env, env.socket_position() + np.array([0.004, 0.0, 0.003]), 6)
    pressed, _ = move_tip(env, env.socket_position() + np.array([0.004, 0.0, -0.004]), 2)
    lifted, _ = move_tip(env, env.socket_position() + np.array([0.004, 0.0, 0.02]), 4)
    assert np.abs(_both(pressed)[:, 1:]).sum() > 5.0  # the knock was felt as shear
    assert np.abs(_both(lifted)[:, 1:]).sum() < 0.5


def _shear_x_after_push(env, seed: int, direction: float) -> float:
    env.reset(seed)
    hole = env.socket_position()
    move_tip(env, hole + np.array([0.0, 0.0, 0.004]), 6)
    move_tip(env, hole + np.array([0.0, 0.0, -0.010]), 6)  # 10 mm inside the hole
    obs, _ = move_tip(env, hole + np.array([direction * 0.006, 0.0, -0.010]), 3)  # into the wall
    return float(_both(obs)[:, 1].sum())


def test_shear_flips_with_the_push_direction(env_factory):
    env = env_factory("peg_insertion", clearance_mm=1.0, socket_yaw_deg=0.0)
    plus, minus = _shear_x_after_push(env, 2, +1.0), _shear_x_after_push(env, 2, -1.0)
    assert abs(plus) > 1.0 and abs(minus) > 1.0, (plus, minus)
    assert np.sign(plus) == -np.sign(minus), (plus, minus)


def test_untared_normal_channel_shows_the_grip(env_factory):
    env = env_factory("peg_insertion", tactile_tare=False)
    obs = env.reset(seed=0)
    for pad in ("tactile_left", "tactile_right"):
        normal, shear = obs[pad][0], obs[pad][1:]
        assert 15.0 < normal.sum() < 25.0  # the 20 N finger force on the peg
        assert (normal > 0).sum() < normal.size  # the 12 mm peg covers part of the 17.4 mm pad
        assert np.abs(shear).max() < 0.05  # shear stays tared


def test_the_contact_signal_is_a_float_for_one_observation_and_one_value_per_stacked_one():
    left, right = np.zeros((2, 3, 10, 14), np.float32), np.zeros((2, 3, 10, 14), np.float32)
    left[0, 0, 1, 2], left[0, 1, 3, 4], right[1, 2, 5, 6] = 2.0, -0.5, -4.0
    np.testing.assert_array_equal(contact_signal({"tactile_left": left, "tactile_right": right}), [2.5, 4.0])
    one = contact_signal({"tactile_left": left[1], "tactile_right": right[1]})
    assert type(one) is float and one == 4.0


def test_a_body_against_the_back_of_a_finger_is_not_felt_by_its_pad(env_factory):
    """The pad feels only what indents its face: a block touching the finger's outer side
    (18 mm behind the pad) leaves the reading as it was, finite, not 0/0."""
    env = env_factory("ball_sorting")  # the hand starts open: nothing touches the pads
    env.reset(0)
    sensor = env.sensors[0]
    before = sensor.read()
    origin, rot = env.robot.link_frame(sensor.link)
    pad, outward = origin + rot @ np.array([0.0, 0.0, 0.045]), rot[:, 1] * sensor.side
    hit = p.rayTest((pad + 0.05 * outward).tolist(), pad.tolist(), physicsClientId=env.client)[0]
    assert (hit[0], hit[1]) == (env.robot.uid, sensor.link)  # the finger's outer face
    into = np.asarray(hit[3]) + outward * 0.0027  # 0.3 mm into it
    env.add_body((Box((0.003, 0.003, 0.003)),), into.tolist(), rgba=GREY)
    p.performCollisionDetection(physicsClientId=env.client)
    assert sensor._contacts(sensor.link)  # the finger does touch the block
    after = sensor.read()
    assert np.isfinite(after).all() and np.array_equal(after, before)


def test_the_pads_shear_adds_up_to_the_load_on_the_held_part_shared_equally(env_factory):
    """Pressed down on the socket's rim and held still, the part is pushed up the grasp by the
    rim: the two pads' tared shear along pad z (down the fingers) sums to minus the rim's push
    (the weight was tared away; the rim's moment, added by tactile.moment_fields, adds no net
    force), and each pad's own reading carries half of it (the net load, split equally: see
    tactile.py); the moment is what sets the observed pads apart."""
    env = env_factory("peg_insertion", socket_yaw_deg=0.0)
    env.reset(0)
    move_tip(env, env.socket_position() + np.array([0.018, 0.0, 0.003]), 10)  # over the rim, beside the hole
    for k in range(10):
        obs, _ = env.step(np.r_[0.0, 0.0, -0.002 if k < 4 else 0.0, 0, 0, 0, 0.0])
    rim = env.step_forces[env.socket.uid]
    left, right = (float(obs[pad][2].sum()) for pad in ("tactile_left", "tactile_right"))
    own_left, own_right = (float(sensor.read()[2].sum()) for sensor in env.sensors)
    assert rim > 20.0  # pressing: the case this test is about
    assert left + right == pytest.approx(-rim, rel=0.03)
    assert own_left == pytest.approx(own_right, rel=1e-4)
    assert own_left + own_right == pytest.approx(left + right, rel=1e-4)


@pytest.mark.parametrize("finger, pad", [(0, "tactile_left"), (1, "tactile_right")])
def test_each_pad_in_the_observation_is_its_own_fingers(env_factory, finger, pad):
    """The hand starts open around the ball (5 mm clear of each pad); a fixed 3 mm plate pressed
    0.3 mm into one finger's pad face is felt in that pad's field of the observation only."""
    env = env_factory("ball_sorting")
    env.reset(0)
    sensor = env.sensors[finger]
    assert sensor.link == FINGERS[finger]
    origin, rot = env.robot.link_frame(sensor.link)
    face, inward = origin + rot @ np.array([0.0, 0.0, 0.045]), -rot[:, 1] * sensor.side
    hit = p.rayTest((face + 0.004 * inward).tolist(), (face - 0.002 * inward).tolist(), physicsClientId=env.client)[0]
    assert (hit[0], hit[1]) == (env.robot.uid, sensor.link)  # the pad's inner face
    env.add_body((Box((0.003, 0.0015, 0.003)),), (np.asarray(hit[3]) + inward * 0.0012).tolist(), rgba=GREY)
    obs, _ = env.step(np.r_[0.0, 0.0, 0.0, 0, 0, 0, env.robot.opening()])
    other = "tactile_right" if pad == "tactile_left" else "tactile_left"
    assert obs[pad][0].sum() > 1.0, obs[pad][0].sum()
    assert np.abs(obs[other]).max() < 1e-3


@pytest.mark.parametrize("finger", [0, 1])
def test_the_taxels_lie_on_their_pads_inner_face(env_factory, finger):
    """A ray along the pad's normal through each taxel point hits the pad's own finger within
    0.7 mm of the point (the face's mesh is not flat: 0.8-1.04 mm deep at its middle rows),
    for all but its two bevelled corners (the docstring's 17.4 x 17.5 mm footprint)."""
    env = env_factory("ball_sorting")  # the hand starts open: nothing else is between the pads
    env.reset(0)
    sensor = env.sensors[finger]
    origin, rot = env.robot.link_frame(sensor.link)
    world, inward = origin + sensor.points @ rot.T, -rot[:, 1] * sensor.side
    hits = p.rayTestBatch(
        (world + 0.004 * inward).tolist(), (world - 0.003 * inward).tolist(), physicsClientId=env.client
    )
    on_face = [
        (h[0], h[1]) == (env.robot.uid, sensor.link) and abs((np.asarray(h[3]) - w) @ inward) < 0.0007
        for h, w in zip(hits, world)
    ]
    assert sum(on_face) >= 138, sum(on_face)
