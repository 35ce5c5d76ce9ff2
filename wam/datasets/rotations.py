"""A recorded robot state -> our proprio convention (wam.shapes.OBSERVATION_UNITS):

    proprio (T, 10) float32 = EE position (3, m), EE rotation 6D (6: the first two columns of
                              the rotation matrix, column after column), gripper (1, as recorded)

`proprio_from_state(state, layout)` takes the columns a key map's StateLayout names. Rotation
representations: quaternion_xyzw / quaternion_wxyz (any norm > 0: normalised), euler (three
angles about `euler_axes`: lower case = extrinsic, fixed axes, first angle applied first; upper
case = intrinsic, moving axes), rotation_6d (the same two columns as ours, re-orthonormalised
by Gram-Schmidt), axis_angle (a rotation vector: axis times angle). Angles in rad or deg
(`angle_unit`), positions in m, cm or mm (`position_unit`, converted to m).

Values that name no rotation (a zero quaternion, parallel 6D columns) are a ValueError naming
the first frame.
"""

from __future__ import annotations

import numpy as np

from wam.datasets.keymap import LENGTH_UNITS, StateLayout

PROPRIO_NAMES = ("x", "y", "z", "r11", "r21", "r31", "r12", "r22", "r32", "gripper")
_TINY = 1e-9


def _first_bad(bad: np.ndarray, what: str) -> None:
    if bad.any():
        raise ValueError(f"frame {int(np.argmax(bad))} holds {what} ({int(bad.sum())} frames in all)")


def _normalised(vectors: np.ndarray, what: str) -> np.ndarray:
    norm = np.linalg.norm(vectors, axis=-1, keepdims=True)
    _first_bad(norm[..., 0] < _TINY, what)
    return vectors / norm


def quaternion_matrices(xyzw: np.ndarray) -> np.ndarray:
    """(T, 4) quaternions x, y, z, w -> (T, 3, 3) rotation matrices."""
    x, y, z, w = _normalised(xyzw, "a zero quaternion").T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def axis_angle_matrices(vectors: np.ndarray) -> np.ndarray:
    """(T, 3) rotation vectors (axis * angle, rad) -> (T, 3, 3) by Rodrigues' formula."""
    angle = np.linalg.norm(vectors, axis=-1)
    axis = vectors / np.where(angle > _TINY, angle, 1.0)[:, None]
    k = np.zeros((len(vectors), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    k = k - k.transpose(0, 2, 1)
    sin, cos = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + sin * k + (1 - cos) * (k @ k)


def _elementary(axis: str, angle: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotations by `angle` (rad) about x, y or z."""
    c, s = np.cos(angle), np.sin(angle)
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    out = np.tile(np.eye(3), (len(angle), 1, 1))
    out[:, i, i], out[:, i, j], out[:, j, i], out[:, j, j] = c, -s, s, c
    return out


def euler_matrices(angles: np.ndarray, axes: str) -> np.ndarray:
    """(T, 3) angles (rad) about `axes` -> (T, 3, 3). Extrinsic 'xyz' is R = Rz(c) Ry(b) Rx(a);
    intrinsic 'XYZ' is R = Rx(a) Ry(b) Rz(c)."""
    parts = [_elementary(a, angles[:, i]) for i, a in enumerate(axes.lower())]
    first, second, third = parts if axes.isupper() else parts[::-1]
    return first @ second @ third


def rotation_6d_matrices(six: np.ndarray) -> np.ndarray:
    """(T, 6) first two matrix columns (maybe not orthonormal) -> (T, 3, 3) by Gram-Schmidt."""
    a = _normalised(six[:, :3], "a zero first 6D column")
    b = six[:, 3:] - np.sum(a * six[:, 3:], axis=-1, keepdims=True) * a
    b = _normalised(b, "6D columns that are parallel")
    return np.stack([a, b, np.cross(a, b)], axis=-1)


def rotation_matrices(values: np.ndarray, layout: StateLayout) -> np.ndarray:
    """(T, k) rotation columns in layout.rotation_format -> (T, 3, 3)."""
    fmt = layout.rotation_format
    scale = np.pi / 180 if layout.angle_unit == "deg" else 1.0
    if fmt == "quaternion_xyzw":
        return quaternion_matrices(values)
    if fmt == "quaternion_wxyz":
        return quaternion_matrices(values[:, [1, 2, 3, 0]])
    if fmt == "euler":
        return euler_matrices(values * scale, layout.euler_axes)
    if fmt == "axis_angle":
        return axis_angle_matrices(values * scale)
    return rotation_6d_matrices(values)


def proprio_from_state(state: np.ndarray, layout: StateLayout) -> np.ndarray:
    """(T, W) recorded state -> (T, 10) float32 proprio (see the module docstring)."""
    state = np.asarray(state, dtype=np.float64)
    position = state[:, list(layout.position)] * LENGTH_UNITS[layout.position_unit]
    matrices = rotation_matrices(state[:, list(layout.rotation)], layout)
    six = np.concatenate([matrices[:, :, 0], matrices[:, :, 1]], axis=1)
    return np.concatenate([position, six, state[:, [layout.gripper]]], axis=1).astype(np.float32)
