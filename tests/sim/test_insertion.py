"""Insertion success (wam/sim/tasks/insertion.py) under a soft solver: depth, centring and
tilt are not enough, a step that drove the plug more than 1.5 mm into the socket never counts."""

from __future__ import annotations

import numpy as np

from .simtools import env_factory, move_tip  # noqa: F401  (fixture)

MAX_PENETRATION_M = 0.0015  # README: "penetration during the step <= 1.5 mm"


def _geometry_ok(env) -> bool:
    """Depth, centring and tilt of the README's success rule, from the true poses."""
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
    clean, sunk = [], []
    for _ in range(6):
        _, info = env.step(np.r_[0.0, 0.0, -0.01, 0, 0, 0, 0.0])
        if _geometry_ok(env):
            (sunk if info["penetration_m"] > MAX_PENETRATION_M else clean).append(info["success"])
    assert clean and all(clean), clean  # a real insertion is a success
    assert sunk, "the peg never sank into the floor: the scenario did not happen"
    assert not any(sunk), sunk  # through the floor: never a success
