"""State -> proprio: every rotation representation gives the same rotation matrix."""

from __future__ import annotations

import numpy as np
import pytest

from wam.datasets.keymap import StateLayout
from wam.datasets.rotations import (
    axis_angle_matrices,
    euler_matrices,
    proprio_from_state,
    quaternion_matrices,
    rotation_6d_matrices,
)


def _random_quaternions(n: int, seed: int = 0) -> np.ndarray:
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_matrices_are_rotations():
    r = quaternion_matrices(_random_quaternions(50) * 3.0)  # any norm is normalised
    np.testing.assert_allclose(r @ r.transpose(0, 2, 1), np.broadcast_to(np.eye(3), r.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)


def test_representations_agree():
    q = _random_quaternions(20, seed=1)
    r = quaternion_matrices(q)
    angle = 2 * np.arccos(np.clip(q[:, 3], -1, 1))
    axis = q[:, :3] / np.linalg.norm(q[:, :3], axis=1, keepdims=True)
    np.testing.assert_allclose(axis_angle_matrices(axis * angle[:, None]), r, atol=1e-10)
    six = np.concatenate([r[:, :, 0], r[:, :, 1]], axis=1)
    np.testing.assert_allclose(rotation_6d_matrices(six * 2.0), r, atol=1e-12)  # scaled columns: re-orthonormalised
    angles = np.random.default_rng(2).uniform(-np.pi, np.pi, (20, 3))
    np.testing.assert_allclose(euler_matrices(angles, "xyz"), euler_matrices(angles[:, ::-1], "ZYX"), atol=1e-12)
    yaw = angles[:, 2]
    rz = euler_matrices(np.stack([0 * yaw, 0 * yaw, yaw], axis=1), "xyz")
    np.testing.assert_allclose(
        rz[:, :2, :2], np.stack([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]).transpose(2, 0, 1)
    )


def test_proprio_layout_units_and_order():
    yaw = np.array([0.0, 0.5, -1.0])
    state = np.stack(
        [
            np.full(3, 9.0),
            100 * yaw,
            20 * yaw,
            30 * yaw,
            np.cos(yaw / 2),
            0 * yaw,
            0 * yaw,
            np.sin(yaw / 2),
            np.degrees(yaw),
        ],
        axis=1,
    )  # gripper, mm position, wxyz quaternion, yaw in deg
    wxyz = StateLayout(
        position=(1, 2, 3), rotation=(4, 5, 6, 7), rotation_format="quaternion_wxyz", gripper=0, position_unit="mm"
    )
    proprio = proprio_from_state(state, wxyz)
    assert proprio.shape == (3, 10) and proprio.dtype == np.float32
    np.testing.assert_allclose(proprio[:, :3], state[:, 1:4] / 1000, rtol=1e-6)
    six = np.stack([np.cos(yaw), np.sin(yaw), 0 * yaw, -np.sin(yaw), np.cos(yaw), 0 * yaw], axis=1)
    np.testing.assert_allclose(proprio[:, 3:9], six, atol=1e-6)
    np.testing.assert_allclose(proprio[:, 9], 9.0)
    euler = StateLayout(position=(1, 2, 3), rotation=(5, 6, 8), rotation_format="euler", gripper=0, angle_unit="deg")
    np.testing.assert_allclose(proprio_from_state(state, euler)[:, 3:9], six, atol=1e-6)


def test_values_that_name_no_rotation():
    layout = StateLayout(position=(0, 1, 2), rotation=(3, 4, 5, 6), rotation_format="quaternion_xyzw", gripper=7)
    state = np.zeros((4, 8))
    state[:, 6] = 1.0
    state[2, 6] = 0.0
    with pytest.raises(ValueError, match=r"frame 2 holds a zero quaternion \(1 frames in all\)"):
        proprio_from_state(state, layout)
    with pytest.raises(ValueError, match="6D columns that are parallel"):
        rotation_6d_matrices(np.array([[1.0, 0, 0, 2.0, 0, 0]]))
