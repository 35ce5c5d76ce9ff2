"""Rigid bodies built from axis-aligned boxes, with an exact signed distance field.

Every non-robot body in the scenes (floor, sockets, plugs, covers) is a union of boxes
given in the body frame, so the tactile sensor can ask for exact per-taxel distances with
numpy instead of one collision query per taxel. Units: metres, kilograms.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pybullet as p


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in a body frame: half extents and centre, m."""

    half: tuple[float, float, float]
    centre: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class BoxBody:
    """A pybullet body id and the boxes it is made of (body frame)."""

    uid: int
    boxes: tuple[Box, ...]


def create_body(
    client: int,
    boxes: Sequence[Box],
    position: Sequence[float],
    mass: float = 0.0,
    rgba: Sequence[float] = (0.6, 0.6, 0.6, 1.0),
    friction: float = 0.5,
) -> BoxBody:
    """One pybullet body (static when mass == 0) made of `boxes`, placed at `position`."""
    halves = [list(b.half) for b in boxes]
    centres = [list(b.centre) for b in boxes]
    n = len(boxes)
    col = p.createCollisionShapeArray(
        [p.GEOM_BOX] * n, halfExtents=halves, collisionFramePositions=centres, physicsClientId=client
    )
    vis = p.createVisualShapeArray(
        [p.GEOM_BOX] * n,
        halfExtents=halves,
        visualFramePositions=centres,
        rgbaColors=[list(rgba)] * n,
        physicsClientId=client,
    )
    uid = p.createMultiBody(mass, col, vis, list(position), physicsClientId=client)
    p.changeDynamics(uid, -1, lateralFriction=friction, physicsClientId=client)
    return BoxBody(uid, tuple(boxes))


def body_pose(client: int, uid: int) -> tuple[np.ndarray, np.ndarray]:
    """World position (3,) m and rotation matrix (3, 3) of a body's base frame."""
    pos, orn = p.getBasePositionAndOrientation(uid, physicsClientId=client)
    return np.asarray(pos), np.asarray(p.getMatrixFromQuaternion(orn)).reshape(3, 3)


def boxes_sdf(points: np.ndarray, boxes: Sequence[Box]) -> np.ndarray:
    """Signed distance (N,) m from points (N, 3) in the body frame to the union of boxes.

    Negative inside. The union's distance is the minimum over boxes (exact outside,
    a lower bound of the depth inside, which is all the sensor needs).
    """
    best = np.full(len(points), np.inf)
    for box in boxes:
        q = np.abs(points - np.asarray(box.centre)) - np.asarray(box.half)
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        inside = np.minimum(q.max(axis=1), 0.0)
        best = np.minimum(best, outside + inside)
    return best


def world_sdf(client: int, body: BoxBody, points_world: np.ndarray) -> np.ndarray:
    """Signed distance (N,) m from world points (N, 3) to a box body at its current pose."""
    pos, rot = body_pose(client, body.uid)
    return boxes_sdf((points_world - pos) @ rot, body.boxes)


def plate_with_holes(
    size: tuple[float, float], thickness: float, holes: Sequence[tuple[float, float, float, float]], z0: float
) -> list[Box]:
    """Boxes tiling a plate (size x, y; centred at the origin) minus rectangular holes.

    holes: (centre x, centre y, width x, width y) m. The plate spans z0 .. z0 + thickness.
    The plane is cut on every hole edge into a grid; each cell outside all holes is a box,
    and cells are merged along x so the body stays small.
    """
    xs = sorted({-size[0] / 2, size[0] / 2, *[h[0] + s * h[2] / 2 for h in holes for s in (-1, 1)]})
    ys = sorted({-size[1] / 2, size[1] / 2, *[h[1] + s * h[3] / 2 for h in holes for s in (-1, 1)]})

    def solid(cx: float, cy: float) -> bool:
        return not any(abs(cx - h[0]) < h[2] / 2 and abs(cy - h[1]) < h[3] / 2 for h in holes)

    boxes = []
    zc, hz = z0 + thickness / 2, thickness / 2
    for y0, y1 in zip(ys[:-1], ys[1:]):
        run_start = None
        for i, (x0, x1) in enumerate(zip(xs[:-1], xs[1:])):
            filled = solid((x0 + x1) / 2, (y0 + y1) / 2)
            if filled and run_start is None:
                run_start = x0
            end_of_run = run_start is not None and (not filled or i == len(xs) - 2)
            if end_of_run:
                xe = x1 if filled else x0
                boxes.append(Box(((xe - run_start) / 2, (y1 - y0) / 2, hz), ((xe + run_start) / 2, (y0 + y1) / 2, zc)))
                run_start = None
    return boxes
