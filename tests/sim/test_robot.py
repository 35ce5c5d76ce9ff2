"""The Panda (wam/sim/robot.py) on real pybullet: the low-poly model is written once into its
cache, and the gripper's command range is the fingers' travel."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from wam.sim.bodies import Box, create_body
from wam.sim.robot import DOWN, FINGERS, Panda, lowpoly_urdf

from .simtools import GREY, constraints


def test_the_low_poly_model_is_written_once_into_a_cache_folder_that_may_already_exist(tmp_path):
    cache = tmp_path / "sim"
    cache.mkdir()  # e.g. made by another tool, or by a worker that lost the race
    path = lowpoly_urdf(cache)
    assert path.parent == cache and "meshes/collision/" in path.read_text()
    stamp = path.stat().st_mtime_ns
    assert lowpoly_urdf(cache) == path and path.stat().st_mtime_ns == stamp
    assert [f.name for f in cache.iterdir()] == [path.name]
    nested = tmp_path / "home" / ".cache" / "wam" / "sim"  # a fresh machine: no ~/.cache yet
    assert lowpoly_urdf(nested).parent == nested


@pytest.fixture
def panda():
    client = p.connect(p.DIRECT)
    yield Panda(client)
    p.disconnect(client)


def _settle(robot: Panda, opening: float, steps: int = 240) -> float:
    ee = (0.5, 0.0, 0.3)
    robot.reset(ee, DOWN, opening=0.0)
    robot.command(ee, DOWN, opening)
    for _ in range(steps):
        p.stepSimulation(physicsClientId=robot.client)
    return robot.opening()


def test_the_opening_is_both_fingers_travel_even_when_one_is_held_back(panda):
    """The gear couples the fingers softly: a ball pinned under one pad holds it back by up
    to 0.6 mm (ball sorting), so the opening adds both fingers' positions."""
    for left, right in ((0.01, 0.03), (0.03, 0.01)):
        p.resetJointState(panda.uid, FINGERS[0], left, physicsClientId=panda.client)
        p.resetJointState(panda.uid, FINGERS[1], right, physicsClientId=panda.client)
        assert panda.opening() == pytest.approx(0.04, abs=1e-9)


def test_the_gripper_opens_as_commanded_up_to_the_fingers_travel(panda):
    assert _settle(panda, 0.03) == pytest.approx(0.03, abs=1e-3)
    assert _settle(panda, 0.08) == pytest.approx(0.08, abs=1e-3)
    assert _settle(panda, 0.5) == pytest.approx(0.08, abs=1e-3)  # beyond the travel: fully open
    assert _settle(panda, -0.2) == pytest.approx(0.0, abs=1e-3)
    assert np.isfinite(panda.opening())


def test_the_fingers_grip_with_friction_1_and_torsional_friction_0_1(panda):
    """Read back from pybullet (getDynamicsInfo: lateral friction [1], spinning friction [7])."""
    for finger in FINGERS:
        info = p.getDynamicsInfo(panda.uid, finger, physicsClientId=panda.client)
        assert (info[1], info[7]) == pytest.approx((1.0, 0.1))


def test_the_fingers_are_geared_to_mirror_each_other_with_up_to_50_newtons(panda):
    """Read back from pybullet (getConstraintInfo: maxAppliedForce [10], gearRatio [11])."""
    gears = constraints(panda.client, p.JOINT_GEAR)
    assert [(g[1], g[3], g[10], g[11]) for g in gears] == [(FINGERS[0], FINGERS[1], 50.0, -1.0)]


@pytest.mark.parametrize("offset", [0.006, -0.008])
def test_the_coupled_fingers_close_on_a_part_off_centre_and_centre_it(panda, offset):
    """A free 20 mm cube (no gravity here: only the fingers move it) starts `offset` m off the
    pads' middle. The gear couples the fingers, so they close symmetrically and push it into
    the middle; uncoupled, the first finger to touch would leave it where it met it."""
    ee = np.array([0.5, 0.0, 0.3])
    panda.reset(ee, DOWN, opening=0.08)
    at = (ee + [0.0, offset, 0.0]).tolist()
    cube = create_body(panda.client, [Box((0.01, 0.01, 0.01))], at, mass=0.05, rgba=GREY)
    panda.command(ee, DOWN, 0.0)
    for _ in range(240):
        p.stepSimulation(physicsClientId=panda.client)
    pos = np.asarray(p.getBasePositionAndOrientation(cube.uid, physicsClientId=panda.client)[0])
    left, right = (s[0] for s in p.getJointStates(panda.uid, FINGERS, physicsClientId=panda.client))
    assert abs((pos - panda.ee_pose()[0])[1]) < 0.001
    assert left == pytest.approx(right, abs=5e-4)
    assert 0.02 < left + right < 0.023  # closed on the cube, both pads on it


def test_a_reset_arm_holds_the_pose_and_opening_it_was_put_in(panda):
    """reset teleports the arm and commands its motors there (not to the last episode's targets):
    left alone under gravity, the EE stays within a millimetre and the fingers at the opening."""
    p.setGravity(0, 0, -9.81, physicsClientId=panda.client)
    _settle(panda, 0.01)  # the motors' last command: the EE at (0.5, 0, 0.3), nearly closed
    panda.reset((0.45, 0.1, 0.25), DOWN, opening=0.04)
    start = panda.ee_pose()[0]
    for _ in range(240):
        p.stepSimulation(physicsClientId=panda.client)
    assert np.linalg.norm(panda.ee_pose()[0] - start) < 0.001, panda.ee_pose()[0] - start
    assert panda.opening() == pytest.approx(0.04, abs=1e-3)
