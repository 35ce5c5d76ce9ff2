"""The Panda (wam/sim/robot.py) on real pybullet: the low-poly model is written once into its
cache, and the gripper's command range is the fingers' travel."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from wam.sim.robot import DOWN, FINGERS, Panda, lowpoly_urdf


def test_the_low_poly_model_is_written_once_into_a_cache_folder_that_may_already_exist(tmp_path):
    cache = tmp_path / "sim"
    cache.mkdir()  # e.g. made by another tool, or by a worker that lost the race
    path = lowpoly_urdf(cache)
    assert path.parent == cache and "meshes/collision/" in path.read_text()
    stamp = path.stat().st_mtime_ns
    assert lowpoly_urdf(cache) == path and path.stat().st_mtime_ns == stamp
    assert [f.name for f in cache.iterdir()] == [path.name]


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
