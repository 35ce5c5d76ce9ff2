"""The thread model (wam/sim/thread.py) on both threading tasks: an aligned part pressed on
and turned advances by the pitch; a misaligned one does not engage and does not advance;
pressing alone does not advance; unscrewing stops at the thread start; the engagement rule's
pressing force, seat distance and tilt, one at a time."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from wam.sim.bodies import body_pose
from wam.sim.thread import HelicalThread

from .simtools import constraints, env_factory, move_tip  # noqa: F401  (fixture)

THREADS = ("bulb_screw", "nut_bolt_threading")
PITCH = {"bulb_screw": 0.00363, "nut_bolt_threading": 0.002}  # m per turn: E26 (7 per inch), M16 coarse
REQUIRED_TURNS = 0.75  # both tasks' docstrings
TURN = -0.1  # rad per step about world z: clockwise seen from above, tightening


def _press_on(env, offset: float):
    """Bring the part's tip `offset` (m, along world x) from the axis onto the thread start and press."""
    start = env.socket_position()
    move_tip(env, start + np.array([offset, 0.0, 0.004]), 8)
    for _ in range(3):  # down to it, then the EE target 1 mm into it: a light push
        env.step(np.r_[0.0, 0.0, -0.003, 0, 0, 0, 0.0])


def _turn(env, steps: int, rate: float = TURN) -> None:
    for _ in range(steps):
        env.step(np.r_[0.0, 0.0, 0.0, 0, 0, rate, 0.0])


def _screw(env, steps: int, rate: float = TURN) -> None:
    """Turn as a hand screws: the EE follows the thread, pitch * rate / (2 pi) down per step
    (holding its height instead, the grasp resists and the part follows a quarter to a half
    of the thread's advance)."""
    for _ in range(steps):
        env.step(np.r_[0.0, 0.0, env.pitch * rate / (2 * np.pi), 0, 0, rate, 0.0])


def _depth(env) -> float:
    """How far (m) the part's tip is below the thread start, measured."""
    return float(-env.thread.part_in_socket()[0][2])


@pytest.mark.parametrize("name", THREADS)
def test_turning_an_aligned_part_advances_it_by_the_pitch(env_factory, name):
    env = env_factory(name, socket_yaw_deg=0.0)
    env.reset(seed=2)
    _press_on(env, 0.0)
    engaged_at = _depth(env)  # the press seats it up to SEAT_M into the thread start
    assert env.thread.engaged and engaged_at < 0.0005
    _screw(env, 20)
    assert 1.7 < env.thread.turned < 2.1  # most of the 2 rad commanded
    expected = PITCH[name] * env.thread.turned / (2 * np.pi)
    moved = _depth(env) - engaged_at
    assert abs(moved - expected) < 0.0002 and expected > 0.0005, (moved, expected)
    _screw(env, 20, rate=-TURN)  # unscrew, rising with the thread
    _turn(env, 10, rate=-TURN)  # and further than it went in
    assert env.thread.turned == 0.0 and abs(_depth(env) - engaged_at) < 0.0003, (_depth(env), engaged_at)


def test_an_engaged_thread_holds_the_parts_axis_with_up_to_2000_newtons(env_factory):
    """Two points of the part's axis, each held with at most 2000 N: far above the 20 N grasp,
    so the thread never gives way to the hand (the measured peak is ~20 N)."""
    env = env_factory("bulb_screw", socket_yaw_deg=0.0)
    env.reset(seed=2)
    _press_on(env, 0.0)
    assert env.thread.engaged
    assert [info[10] for info in constraints(env.client, p.JOINT_POINT2POINT)] == [2000.0, 2000.0]


@pytest.mark.parametrize("name", THREADS)
def test_turning_a_misaligned_part_does_not_advance_it(env_factory, name):
    env = env_factory(name, socket_yaw_deg=0.0)
    env.reset(seed=2)
    _press_on(env, 0.0025)  # more than the engagement tolerance, still on the socket's end
    assert env.step_forces[env.socket.uid] > 0  # it rests on the socket
    _turn(env, 20)
    assert not env.thread.engaged and env.thread.turned == 0.0
    assert _depth(env) < 0.001, _depth(env)


@pytest.mark.parametrize("name", THREADS)
def test_pressing_an_engaged_part_without_turning_does_not_advance_it(env_factory, name):
    """Shoving (the EE target up to 2 cm into the part) only strains the thread's constraints,
    by about a millimetre; the thread does not advance."""
    env = env_factory(name, socket_yaw_deg=0.0)
    env.reset(seed=3)
    _press_on(env, 0.0)
    for _ in range(10):
        _, info = env.step(np.r_[0.0, 0.0, -0.01, 0, 0, 0, 0.0])
        assert not info["success"]
    assert env.thread.engaged and env.thread.turned < 0.05 and env.thread.advance < 0.00002
    assert _depth(env) < 0.0015, _depth(env)


@pytest.mark.parametrize("name", THREADS)
def test_screwing_past_the_end_of_the_thread_stops_the_part_there(env_factory, monkeypatch, name):
    """A thread a quarter turn long: screwing on for 3 rad turns and advances the part no further."""
    env = env_factory(name, socket_yaw_deg=0.0)
    monkeypatch.setattr(type(env), "thread_length", env.pitch / 4)
    env.reset(seed=2)
    _press_on(env, 0.0)
    engaged_at = _depth(env)
    _screw(env, 30)
    assert env.thread.turned == pytest.approx(np.pi / 2)
    assert env.thread.advance == pytest.approx(env.pitch / 4)
    assert abs(_depth(env) - engaged_at - env.pitch / 4) < 0.0003, (_depth(env) - engaged_at, env.pitch / 4)


@pytest.mark.parametrize("name", THREADS)
def test_a_part_succeeds_once_screwed_in_by_the_required_turns_and_not_before(env_factory, name):
    env = env_factory(name, socket_yaw_deg=0.0)
    env.reset(seed=2)
    _press_on(env, 0.0)
    required = 2 * np.pi * REQUIRED_TURNS
    for _ in range(70):
        _, info = env.step(np.r_[0.0, 0.0, env.pitch * TURN / (2 * np.pi), 0, 0, TURN, 0.0])
        if env.thread.turned < required:
            assert not info["success"], env.thread.turned
        elif info["success"]:
            break
    assert info["success"], (env.thread.turned, _depth(env))
    assert env.thread.turned < required + 2 * abs(TURN), (env.thread.turned, required)  # within two steps
    # turned enough, the measured depth decides: it may lag the required depth by 0.3 mm (the docstring), no more
    depth = PITCH[name] * REQUIRED_TURNS
    _place_tip_at_depth(env, depth - 0.0002)
    assert env._success(0.0)
    _place_tip_at_depth(env, depth - 0.0004)
    assert not env._success(0.0)


def _place_tip_at_depth(env, depth: float) -> None:
    """Put the part's tip (its frame's origin) on the socket axis, `depth` m below the thread start."""
    origin, rot = body_pose(env.client, env.socket.uid)
    _, orientation = p.getBasePositionAndOrientation(env.thread.part, physicsClientId=env.client)
    tip = origin + rot @ np.array([0.0, 0.0, -depth])
    p.resetBasePositionAndOrientation(env.thread.part, tip.tolist(), orientation, physicsClientId=env.client)


@pytest.mark.parametrize(
    ("press_n", "above_mm", "off_axis_mm", "tilt_deg", "engages"),
    [
        (1.2, 0.8, 0.0, 0.0, True),
        (0.8, 0.8, 0.0, 0.0, False),  # pressed too lightly (< 1 N)
        (1.2, 1.2, 0.0, 0.0, False),  # not seated: the tip more than 1 mm above the thread start
        (1.2, -0.8, 0.0, 0.0, True),  # within 1 mm below it
        (1.2, 0.0, 0.3, 4.0, True),
        (1.2, 0.0, 0.0, 6.0, False),  # tilted more than 5 deg: cross-threaded
        (1.2, 0.0, 0.8, 0.0, False),  # beyond the nut's 0.5-0.7 mm tolerance
    ],
)
def test_the_thread_engages_only_pressed_seated_and_aligned(
    env_factory, press_n, above_mm, off_axis_mm, tilt_deg, engages
):
    """The engagement rule of wam/sim/thread.py, one condition at a time: a fresh thread on the
    nut and bolt, the nut put where asked (its tip above the thread start, off the axis along
    x, tilted about x), pressed on with press_n for one substep."""
    env = env_factory("nut_bolt_threading", socket_yaw_deg=0.0)
    env.reset(seed=2)
    origin, srot = body_pose(env.client, env.socket.uid)
    tip = origin + srot @ (np.array([off_axis_mm, 0.0, above_mm]) / 1000.0)
    tilt = p.getQuaternionFromEuler((np.radians(tilt_deg), 0.0, 0.0))
    p.resetBasePositionAndOrientation(env.scene.held.uid, tip.tolist(), tilt, physicsClientId=env.client)
    thread = HelicalThread(env.client, env.scene.held.uid, env.socket.uid, env.pitch, env.thread.tolerance, 0.027)
    assert 0.0005 <= env.thread.tolerance <= 0.0007
    thread.update(press_n)
    assert thread.engaged == engages
