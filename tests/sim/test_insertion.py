"""Insertion success (wam/sim/tasks/insertion.py): it starts at each task's documented depth;
under a soft solver depth, centring and tilt are not enough, a step that drove the plug more
than 1.5 mm into the socket never counts; peg reorientation also asks for an upright hand."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from wam.sim import TASKS

from .simtools import env_factory, move_tip, push_to_the_workspace_edge  # noqa: F401  (fixture)

MAX_PENETRATION_M = 0.0015  # docs/simulation.md: "penetration during the step <= 1.5 mm"


def _geometry_ok(env) -> bool:
    """Depth, centring and tilt of the success rule of docs/simulation.md, from the true poses."""
    rel, cos_tilt = env.tip_in_socket()
    centred = np.all(np.abs(rel[:2]) <= env.clearance / 2 + 0.0003)
    return bool(-rel[2] >= env.required_depth and centred and cos_tilt >= np.cos(np.radians(10.0)))


def test_a_peg_shoved_into_a_soft_hole_floor_is_not_a_success(env_factory):
    """At 20 solver iterations (softer than the default 150) a peg pushed 10 mm per step
    down a 2 mm-clearance hole reaches the floor and sinks 3-4 mm into it, still deep,
    centred and upright. Checks: the clean steps before that count as inserted, and no step
    whose penetration exceeded 1.5 mm does, although its geometry alone would pass."""
    env = env_factory("peg_insertion", clearance_mm=2.0, solver_iterations=20, socket_yaw_deg=0.0)
    env.reset(seed=0)
    move_tip(env, env.socket_position() + np.array([0.0, 0.0, 0.004]), 8)
    clean, sunk, deepest = [], [], 0.0
    for _ in range(6):
        _, info = env.step(np.r_[0.0, 0.0, -0.01, 0, 0, 0, 0.0])
        deepest = max(deepest, info["penetration_m"])
        assert env.penetration == deepest  # the episode's deepest so far
        if _geometry_ok(env):
            (sunk if info["penetration_m"] > MAX_PENETRATION_M else clean).append(info["success"])
    assert clean and all(clean), clean  # a real insertion is a success
    assert sunk, "the peg never sank into the floor: the scenario did not happen"
    assert not any(sunk), sunk  # through the floor: never a success


# task -> (the success depth, the hole's depth: its floor), mm, from the task modules' docstrings
DEPTHS_MM = {
    "peg_insertion": (15.0, 25.0),
    "usb_insertion": (8.0, 12.0),
    "power_plug_insertion": (8.0, 16.0),
    "gear_assembly": (8.0, 25.0),
}


@pytest.mark.parametrize("name", sorted(DEPTHS_MM))
def test_success_starts_at_the_documented_depth_and_the_plug_stops_at_the_holes_floor(env_factory, name):
    """Centred over the true hole, unturned, the widest clearance: lowered 1 mm per step, the
    plug is a success exactly from the documented depth on, down to the hole's floor."""
    required, floor = DEPTHS_MM[name]
    env = env_factory(name, clearance_mm=TASKS[name].clearance_mm[1], socket_yaw_deg=0.0)
    env.reset(seed=0)
    move_tip(env, env.socket_position() + np.array([0.0, 0.0, 0.004]), 10)
    depths, successes = [], []
    for _ in range(int(floor) + 4):  # from 4 mm above the socket to its floor
        _, info = env.step(np.r_[0.0, 0.0, -0.001, 0, 0, 0, 0.0])
        depths.append(-env.tip_in_socket()[0][2] * 1000.0)
        successes.append(info["success"])
    assert min(abs(d - required) for d in depths) > 0.05  # no step ends on the boundary itself
    assert successes == [d >= required for d in depths], list(zip(depths, successes))
    assert depths[-1] == pytest.approx(floor, abs=0.7)  # on the floor (it gives a little)


def test_the_reoriented_peg_counts_only_with_the_hand_within_15_degrees_of_straight_down(env_factory):
    """hand_upright, which peg reorientation's success adds to the insertion's: the hand turned
    1 deg per step about y is upright up to 15 deg of tilt and not beyond."""
    env = env_factory("peg_reorientation")
    env.reset(3)
    tilts, upright = [], []
    for _ in range(25):
        env.step(np.r_[0.0, 0.0, 0.0, 0.0, np.radians(1.0), 0.0, 0.0])
        approach = np.asarray(p.getMatrixFromQuaternion(env.robot.ee_pose()[1])).reshape(3, 3)[:, 2]
        tilts.append(np.degrees(np.arccos(-approach[2])))
        upright.append(env.hand_upright())
    assert min(abs(t - 15.0) for t in tilts) > 0.05 and max(tilts) > 20.0
    assert upright == [t < 15.0 for t in tilts], list(zip(tilts, upright))


def _rule_at(env, rel_mm, tilt_deg: float = 0.0, penetration_mm: float = 0.0) -> bool:
    """The success rule for the plug's tip placed at `rel_mm` (socket frame, mm) with its axis
    tilted `tilt_deg` about the socket's x axis, and a step's penetration of `penetration_mm`
    (the plug is teleported, nothing is simulated)."""
    origin, orn = p.getBasePositionAndOrientation(env.socket.uid, physicsClientId=env.client)
    tilt = p.getQuaternionFromEuler((np.radians(tilt_deg), 0.0, 0.0))
    offset, turned = p.multiplyTransforms(origin, orn, np.asarray(rel_mm) / 1000.0, tilt)
    p.resetBasePositionAndOrientation(env.scene.held.uid, offset, turned, physicsClientId=env.client)
    return env._success(penetration_mm / 1000.0)


def test_the_success_rule_one_condition_at_a_time_in_the_turned_sockets_frame(env_factory):
    """Peg, 1 mm clearance, socket turned 20 deg: the rule of docs/simulation.md is depth >= 15 mm, tip within
    clearance/2 + 0.3 mm = 0.8 mm of the hole's axis along each socket axis, axis within 10 deg,
    penetration during the step <= 1.5 mm; each is checked on both sides of its bound."""
    env = env_factory("peg_insertion", clearance_mm=1.0, socket_yaw_deg=20.0)
    env.reset(seed=0)
    assert abs(np.degrees(env.socket_yaw)) > 1.0  # the socket's axes are not the world's
    assert _rule_at(env, (0.0, 0.0, -16.0))
    assert not _rule_at(env, (0.0, 0.0, -14.9)) and _rule_at(env, (0.0, 0.0, -15.1))
    for axis in (0, 1):
        for sign in (-1, 1):
            near, far = np.zeros(3), np.zeros(3)
            near[axis], far[axis] = sign * 0.75, sign * 0.85
            assert _rule_at(env, near + [0, 0, -16.0]) and not _rule_at(env, far + [0, 0, -16.0]), (axis, sign)
    assert _rule_at(env, (0.0, 0.0, -16.0), 9.8) and not _rule_at(env, (0.0, 0.0, -16.0), 10.2)
    assert _rule_at(env, (0.0, 0.0, -16.0), penetration_mm=1.5)  # the bound itself counts
    assert not _rule_at(env, (0.0, 0.0, -16.0), penetration_mm=1.55)


@pytest.mark.parametrize(("axis", "sign"), [(0, 1), (0, -1), (1, 1), (1, -1)])
def test_the_hand_reaches_80_mm_about_the_socket_and_no_further(env_factory, axis, sign):
    """The EE target is kept within 80 mm of the socket along x and y, and between the table
    and 300 mm above it (the helper asserts the top), whatever the socket's yaw."""
    env = env_factory("peg_insertion")
    env.reset(2)
    socket = env.socket_position()
    push_to_the_workspace_edge(env, axis, sign, 80.0)
    assert sign * (env.target[axis] - socket[axis]) == pytest.approx(0.08)
