"""Is the wrist camera's view of the task's target feature blocked? (a ray test, no rendering)

Definition (used by benchmarks/occlusion.py): each task names a target body and a few
feature points on it (`env.view_targets()`): the mouth of every hole, 1 mm below the socket
top and inset 0.5 mm from its walls (corners + centre); the thread start (an 8 mm square
about the axis and its centre, 0.5 mm above the bolt's or lamp socket's top); the gear
shaft's or hidden block's top face (corners inset 0.5 mm + centre, 0.5 mm above it); or the
target bin's floor (corners inset 5 mm + centre, 0.5 mm above it). A point is visible when
the straight ray from the camera eye reaches it without hitting anything, or hits the target
body itself within 1 mm of it. The view is occluded when fewer than half of the points are visible.
A step is near contact when the held object is within 10 mm of the target body.
"""

from __future__ import annotations

import numpy as np

from wam.sim.engine import p

NEAR_CONTACT_M = 0.010
OCCLUDED_BELOW = 0.5  # visible fraction under which the view counts as occluded
HIT_TOLERANCE_M = 0.001


def visible_fraction(env) -> float:
    """Fraction (0..1) of the task's feature points the wrist camera can see."""
    body, points = env.view_targets()
    eye = env.camera.pose()[0]
    hits = p.rayTestBatch([eye.tolist()] * len(points), points.tolist(), physicsClientId=env.client)
    seen = 0
    for hit, point in zip(hits, points):
        uid, hit_at = hit[0], np.asarray(hit[3])
        seen += int(uid < 0 or (uid == body.uid and np.linalg.norm(hit_at - point) <= HIT_TOLERANCE_M))
    return seen / len(points)


def near_contact(env) -> bool:
    """True when the held object is within NEAR_CONTACT_M of the target body (closest points)."""
    body, _ = env.view_targets()
    return bool(p.getClosestPoints(env.scene.held.uid, body.uid, NEAR_CONTACT_M, physicsClientId=env.client))


def occluded(env) -> bool:
    return bool(visible_fraction(env) < OCCLUDED_BELOW)
