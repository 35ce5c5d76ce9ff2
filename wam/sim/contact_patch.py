"""Where the held part touches the scene: its contact patch and the wrench that patch puts on the grasp.

pybullet reports 1-4 solver points per touching pair, clustered at one corner of a face-face
contact whatever the overlap (measured: a peg pressed on a rim put the force-weighted mean
of its points near the same corner, (-5, -5) mm of the peg axis, for offsets in every
direction), so the solver's points carry the total force well and its centre badly. The patch
is found from the geometry instead, as the tactile sensor finds its footprint:

- `surface_points(shapes)`: points on the faces of the held part's boxes (body frame), every
  SAMPLE_SPACING (0.5 mm), minus those inside the part (faces where two of its boxes meet).
- `centre_of_pressure`: an elastic-foundation patch: each surface point presses with
  `PATCH_GIVE - sdf` (clipped to [0, PATCH_GIVE]; sdf = the exact distance to the touching
  body), and the centre of pressure is the mean of the points weighted by it.
- `held_wrench`: the solver's total contact force on the held part from the tracked bodies
  (normal plus friction, N) and its moment about the grip centre (N m) taken at that centre of
  pressure, world frame. The tactile sensor passes this moment to its pads (tactile.py).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pybullet as p

from wam.sim.bodies import Body, Box, Shape, body_pose, shapes_sdf, world_sdf

SAMPLE_SPACING = 0.0005  # m between surface points
PATCH_GIVE = 0.0005  # m: a surface point this close to a touching body carries pressure


def surface_points(shapes: Sequence[Shape], spacing: float = SAMPLE_SPACING) -> np.ndarray:
    """Points (N, 3) m on the faces of the boxes in `shapes` (body frame), none inside the union.

    Only boxes are sampled (every held part is made of boxes); a grid of `spacing` on each face."""
    points = [_box_faces(shape, spacing) for shape in shapes if isinstance(shape, Box)]
    if not points:
        return np.zeros((0, 3))
    every = np.concatenate(points)
    return every[shapes_sdf(every, shapes) > -spacing / 4]


def _box_faces(box: Box, spacing: float) -> np.ndarray:
    """Grid points (N, 3) on the six faces of one box, body frame."""
    centre, half = np.asarray(box.centre), np.asarray(box.half)
    axes = [np.linspace(-h, h, max(2, int(round(2 * h / spacing)) + 1)) for h in half]
    faces = []
    for normal in range(3):
        u, v = [a for a in range(3) if a != normal]
        grid: tuple[np.ndarray, ...] = tuple(np.meshgrid(axes[u], axes[v], indexing="ij"))
        gu, gv = grid  # (nu, nv) m each
        for side in (-1.0, 1.0):
            face = np.zeros((gu.size, 3))
            face[:, u], face[:, v], face[:, normal] = gu.ravel(), gv.ravel(), side * half[normal]
            faces.append(face)
    return centre + np.concatenate(faces)


def centre_of_pressure(client: int, held: Body, points: np.ndarray, touching: Sequence[Body]) -> np.ndarray | None:
    """World centre of pressure (3,) m of the held part's patch on `touching`, or None when no
    surface point is within PATCH_GIVE of them."""
    origin, rot = body_pose(client, held.uid)
    world = origin + points @ rot.T
    press = np.zeros(len(world))
    for body in touching:
        press = np.maximum(press, np.clip(PATCH_GIVE - world_sdf(client, body, world), 0.0, PATCH_GIVE))
    total = press.sum()
    return None if total <= 0 else (press @ world) / total


def held_wrench(
    client: int, held: Body, points: np.ndarray, tracked: Mapping[int, Body], grip: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World force (3,) N and moment (3,) N m about `grip` (3,) m that the tracked bodies exert
    on the held part; zeros when they do not touch it. The moment is taken at the patch's
    centre of pressure (the solver points' force-weighted mean when the patch is empty)."""
    force, solver_centre, normal_total, touching = np.zeros(3), np.zeros(3), 0.0, []
    for uid, body in tracked.items():
        points_ab = p.getContactPoints(held.uid, uid, physicsClientId=client)
        for c in points_ab:
            force += _contact_force(c)
            solver_centre += c[9] * np.asarray(c[5])
            normal_total += c[9]
        if points_ab:
            touching.append(body)
    if normal_total <= 0:
        return np.zeros(3), np.zeros(3)
    centre = centre_of_pressure(client, held, points, touching)
    if centre is None:
        centre = solver_centre / normal_total
    return force, np.cross(centre - grip, force)


def _contact_force(point: tuple) -> np.ndarray:
    """World force (3,) N on body A of one pybullet contact point: the normal force along the
    normal on B (which points from B to A) and both friction forces. pybullet reports the
    friction force on the body of the lower uid, whichever body the query names first
    (measured: a box pushed along a floor, with either created first)."""
    normal = point[9] * np.asarray(point[7])
    friction = point[10] * np.asarray(point[11]) + point[12] * np.asarray(point[13])
    return normal + friction if point[1] < point[2] else normal - friction
