"""Wrist camera: mounted on the Panda hand, looking past the fingers at the work point.

ER_TINY_RENDERER, no shadows, no segmentation mask (each halves the frame rate). The eye
sits EYE_OFFSET from the hand frame and looks at LOOK_AT (hand frame), i.e. a few cm past
the fingertips, so the held object and the fingers are in view and cover the contact
region when close to it — the occlusion the tactile sensor has to make up for.
"""

from __future__ import annotations

import numpy as np

from wam.sim.engine import p
from wam.sim.robot import HAND, Panda
from wam.sim.signals import MIN_IMAGE_PX

EYE_OFFSET = (0.07, 0.0, 0.03)  # m, hand frame (x: away from the fingers' opening axis)
LOOK_AT = (0.0, 0.0, 0.19)  # m, hand frame (z: the approach direction)
FOV_DEG, NEAR, FAR = 60.0, 0.01, 1.5


class WristCamera:
    """`render()` -> (3, S, S) uint8 RGB."""

    def __init__(self, robot: Panda, image_size: int):
        if image_size < MIN_IMAGE_PX:
            raise ValueError(f"image_size must be >= {MIN_IMAGE_PX} px, got {image_size}")
        self.robot, self.size = robot, int(image_size)
        self._proj = p.computeProjectionMatrixFOV(FOV_DEG, 1.0, NEAR, FAR)

    def pose(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Eye (3,), look-at point (3,) and up vector (3,) in the world, m."""
        origin, rot = self.robot.link_frame(HAND)
        eye = origin + rot @ np.asarray(EYE_OFFSET)
        target = origin + rot @ np.asarray(LOOK_AT)
        return eye, target, rot[:, 0]

    def render(self) -> np.ndarray:
        eye, target, up = self.pose()
        view = p.computeViewMatrix(eye.tolist(), target.tolist(), up.tolist())
        _, _, rgba, _, _ = p.getCameraImage(
            self.size,
            self.size,
            view,
            self._proj,
            renderer=p.ER_TINY_RENDERER,
            shadow=0,
            flags=p.ER_NO_SEGMENTATION_MASK,
            physicsClientId=self.robot.client,
        )
        rgb = np.asarray(rgba, np.uint8).reshape(self.size, self.size, 4)[:, :, :3]
        return np.ascontiguousarray(rgb.transpose(2, 0, 1))
