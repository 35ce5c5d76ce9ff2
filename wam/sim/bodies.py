"""Rigid bodies built from boxes, spheres and z-axis cylinders, with an exact signed distance field.

Every non-robot body in the scenes (floor, sockets, plugs, covers, balls) is a union of these
shapes given in the body frame, so the tactile sensor can ask for exact per-taxel distances
with numpy instead of one collision query per taxel. Units: metres, kilograms.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from wam.sim.engine import p


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in a body frame: half extents and centre, m."""

    half: tuple[float, float, float]
    centre: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def sdf(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (N,) m from body-frame points (N, 3); negative inside."""
        q = np.abs(points - np.asarray(self.centre)) - np.asarray(self.half)
        return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)

    def geometry(self) -> dict:
        return {"shapeType": p.GEOM_BOX, "halfExtents": list(self.half)}


@dataclass(frozen=True)
class Sphere:
    """A sphere in a body frame: radius and centre, m."""

    radius: float
    centre: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def sdf(self, points: np.ndarray) -> np.ndarray:
        return np.linalg.norm(points - np.asarray(self.centre), axis=1) - self.radius

    def geometry(self) -> dict:
        return {"shapeType": p.GEOM_SPHERE, "radius": self.radius}


@dataclass(frozen=True)
class Cylinder:
    """A cylinder along the body z axis: radius, half height and centre, m."""

    radius: float
    half_height: float
    centre: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def sdf(self, points: np.ndarray) -> np.ndarray:
        rel = points - np.asarray(self.centre)
        q = np.stack([np.linalg.norm(rel[:, :2], axis=1) - self.radius, np.abs(rel[:, 2]) - self.half_height], axis=1)
        return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)

    def geometry(self) -> dict:
        return {"shapeType": p.GEOM_CYLINDER, "radius": self.radius, "length": 2 * self.half_height}


Shape = Box | Sphere | Cylinder


@dataclass(frozen=True)
class Body:
    """A pybullet body id, the shapes it is made of (body frame), and its skin: how far (m)
    its surface gives under a finger pad beyond the pad's own compliance (tactile.py); 0 for
    rigid parts."""

    uid: int
    shapes: tuple[Shape, ...]
    skin: float


def _shape_arrays(shapes: Sequence[Shape]) -> dict[str, list]:
    """createCollisionShapeArray / createVisualShapeArray keyword lists for `shapes`."""
    geometry = [s.geometry() for s in shapes]
    return {
        "shapeTypes": [g["shapeType"] for g in geometry],
        "radii": [g.get("radius", 0.0) for g in geometry],
        "halfExtents": [g.get("halfExtents", [0.0, 0.0, 0.0]) for g in geometry],
        "lengths": [g.get("length", 0.0) for g in geometry],
    }


def create_body(
    client: int,
    shapes: Sequence[Shape],
    position: Sequence[float],
    *,
    rgba: Sequence[float],
    mass: float = 0.0,
    friction: float = 0.5,
    orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
    skin: float = 0.0,
    drawn: Sequence[Shape] | None = None,
) -> Body:
    """One pybullet body (static when mass == 0) made of `shapes`, placed at `position` (m)
    with `orientation` (quaternion xyzw), in colour `rgba` (no default: a body's colour is part
    of every image it appears in, see the tasks' colour table). The camera sees `drawn`
    (default: `shapes` themselves); physics and touch always use `shapes`."""
    arrays = _shape_arrays(shapes)
    centres = [list(s.centre) for s in shapes]
    col = p.createCollisionShapeArray(**arrays, collisionFramePositions=centres, physicsClientId=client)
    vis = _visual_shape(client, shapes if drawn is None else drawn, rgba)
    uid = p.createMultiBody(mass, col, vis, list(position), list(orientation), physicsClientId=client)
    p.changeDynamics(uid, -1, lateralFriction=friction, physicsClientId=client)
    return Body(uid, tuple(shapes), skin)


def _visual_shape(client: int, shapes: Sequence[Shape], rgba: Sequence[float]) -> int:
    """A pybullet visual shape of `shapes` (body frame) in colour `rgba`."""
    return p.createVisualShapeArray(
        **_shape_arrays(shapes),
        visualFramePositions=[list(s.centre) for s in shapes],
        rgbaColors=[list(rgba)] * len(shapes),
        physicsClientId=client,
    )


def create_mark(client: int, shapes: Sequence[Shape], position: Sequence[float], *, rgba: Sequence[float]) -> int:
    """A body the camera sees and nothing touches (no collision shape, so no physics and no
    touch): e.g. a mark printed on a surface. Returns its pybullet uid."""
    vis = _visual_shape(client, shapes, rgba)
    return p.createMultiBody(0.0, -1, vis, list(position), physicsClientId=client)


def body_pose(client: int, uid: int) -> tuple[np.ndarray, np.ndarray]:
    """World position (3,) m and rotation matrix (3, 3) of a body's base frame."""
    pos, orn = p.getBasePositionAndOrientation(uid, physicsClientId=client)
    return np.asarray(pos), np.asarray(p.getMatrixFromQuaternion(orn)).reshape(3, 3)


def shapes_sdf(points: np.ndarray, shapes: Sequence[Shape]) -> np.ndarray:
    """Signed distance (N,) m from points (N, 3) in the body frame to the union of shapes.

    Negative inside. The union's distance is the minimum over shapes (exact outside,
    a lower bound of the depth inside, which is all the sensor needs).
    """
    best = np.full(len(points), np.inf)
    for shape in shapes:
        best = np.minimum(best, shape.sdf(points))
    return best


def world_sdf(client: int, body: Body, points_world: np.ndarray) -> np.ndarray:
    """Signed distance (N,) m from world points (N, 3) to a body at its current pose."""
    pos, rot = body_pose(client, body.uid)
    return shapes_sdf((points_world - pos) @ rot, body.shapes)


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """Quaternion (xyzw) of a rotation by `yaw` rad about the world z axis."""
    return tuple(p.getQuaternionFromEuler((0.0, 0.0, float(yaw))))


def yaw_of(rot: np.ndarray) -> float:
    """Rotation (rad) about z of the x axis of a frame with rotation matrix rot (3, 3)."""
    return float(np.arctan2(rot[1, 0], rot[0, 0]))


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
        run_start: float | None = None
        for i, (x0, x1) in enumerate(zip(xs[:-1], xs[1:])):
            filled = solid((x0 + x1) / 2, (y0 + y1) / 2)
            if filled and run_start is None:
                run_start = x0
            end_of_run = run_start is not None and (not filled or i == len(xs) - 2)
            if end_of_run and run_start is not None:
                xe = x1 if filled else x0
                boxes.append(Box(((xe - run_start) / 2, (y1 - y0) / 2, hz), ((xe + run_start) / 2, (y0 + y1) / 2, zc)))
                run_start = None
    return boxes


def walls(outer: tuple[float, float], wall: float, z0: float, z1: float) -> list[Box]:
    """Four walls of thickness `wall` around a rectangle of outer size (x, y) m, centred at the
    origin, spanning z0 .. z1 m."""
    sx, sy = outer
    hz, zc = (z1 - z0) / 2, (z0 + z1) / 2
    return [Box((wall / 2, sy / 2, hz), (s * (sx - wall) / 2, 0.0, zc)) for s in (-1, 1)] + [
        Box((sx / 2 - wall, wall / 2, hz), (0.0, s * (sy - wall) / 2, zc)) for s in (-1, 1)
    ]


def tray(inner: tuple[float, float], wall: float, height: float) -> list[Box]:
    """An open box (floor + four walls) with inner size (x, y) m, wall and floor thickness
    `wall` and total height m; origin at the floor's bottom centre."""
    outer = (inner[0] + 2 * wall, inner[1] + 2 * wall)
    return [Box((outer[0] / 2, outer[1] / 2, wall / 2), (0.0, 0.0, wall / 2)), *walls(outer, wall, wall, height)]
