"""Object search: find, by touch, a block hidden under a cover, and stop next to it.

Scene: a hollow cover (200 x 80 x 60 mm, 5 mm walls) on the table with a slot in its top
(160 x 16 mm, along world x). A 12 x 12 x 16 mm block (0.3 kg, rubber-footed: it slides at
~3 N) stands under the slot at a random x (+-50 mm). The robot holds a 10 x 10 x 90 mm probe rod
(gripper yawed 90 deg, so
the pads face the sweep direction and the wrist camera looks across the slot: the deep,
narrow slot hides the floor below it). The probe enters at the slot's -x end.

Success (at the end of a step): the probe has touched the block (contact normal force
>= 0.5 N during some step), the block moved <= 5 mm from its start, the probe tip is
within 10 mm of the block's surface, and the EE moved < 1 mm in each of the last 3 steps.
A blind sweep never stops; stopping anywhere else is not next to the block.
"""

from __future__ import annotations

import numpy as np
import pybullet as p

from wam.sim.bodies import Body, Box, body_pose, plate_with_holes, walls, world_sdf
from wam.sim.env import Scene, TaskEnv

COVER = (0.20, 0.08, 0.06)  # m, outer size x, y, height
WALL, SLOT = 0.005, (0.16, 0.016)
BLOCK_HALF = (0.006, 0.006, 0.008)
BLOCK_FRICTION = 2.0  # x the table's 0.5: the block slides at ~3 N of push, felt before it moves
PROBE_HALF, PROBE_GRIP = (0.005, 0.005, 0.045), 0.075  # grip 15 mm below the probe's top
TIP_Z = 0.006  # m, sweep height of the probe tip
TOUCH_N, MAX_SHIFT, NEAR, STILL, STILL_STEPS = 0.5, 0.005, 0.010, 0.001, 3
YAWED = tuple(p.getQuaternionFromEuler((np.pi, 0.0, np.pi / 2)))


def cover_boxes() -> list[Box]:
    """The cover: a slotted top plate and four walls, origin at the floor centre."""
    sx, sy, h = COVER
    return plate_with_holes((sx, sy), WALL, [(0.0, 0.0, *SLOT)], h - WALL) + walls((sx, sy), WALL, 0.0, h - WALL)


class ObjectSearch(TaskEnv):
    name = "object_search"
    expert_kind = "search"
    start_spread_mm = 10.0

    def _build(self, rng: np.random.Generator) -> Scene:
        centre = self.target_xy(rng)
        self.cover = self.add_body(cover_boxes(), (*centre, 0.0), rgba=(0.45, 0.5, 0.55, 1))
        block_at = np.array(
            [centre[0] + rng.uniform(-0.05, 0.05), centre[1] + rng.uniform(-0.003, 0.003), BLOCK_HALF[2]]
        )
        self.block = self.add_body(
            (Box(BLOCK_HALF),), block_at, mass=0.3, rgba=(0.8, 0.3, 0.2, 1), friction=BLOCK_FRICTION
        )
        self.block_start = block_at
        probe = self.add_body(
            (Box(PROBE_HALF, (0, 0, PROBE_HALF[2])),), (0, 0, 1), mass=0.05, rgba=(0.2, 0.4, 0.8, 1), friction=1.0
        )
        self.slot = (np.array([centre[0] - 0.07, centre[1], TIP_Z]), np.array([centre[0] + 0.07, centre[1], TIP_Z]))
        start = np.array([*(self.slot[0][:2] + self.spread(rng, self.start_spread())), COVER[2] + 0.015 + PROBE_GRIP])
        self.touched = False
        self.ee_history: list[np.ndarray] = []  # EE positions (3,) m at the end of each step
        low = np.array([centre[0] - 0.1, centre[1] - 0.04, 0.0])
        return Scene(
            probe,
            (0, 0, PROBE_GRIP),
            2 * PROBE_HALF[0],
            start,
            (self.cover.uid, self.block.uid),
            (low, low + np.array([0.2, 0.08, 0.3])),
            YAWED,
        )

    def slot_ends(self) -> tuple[np.ndarray, np.ndarray]:
        """Probe-tip positions (3,) m at the two ends of the sweep (privileged)."""
        return self.slot

    def block_position(self) -> np.ndarray:
        return body_pose(self.client, self.block.uid)[0]

    def view_targets(self) -> tuple[Body, np.ndarray]:
        """The block and its top face (5, 3) world m: corners inset 0.5 mm + centre, 0.5 mm above."""
        hx, hy, hz = BLOCK_HALF[0] - 0.0005, BLOCK_HALF[1] - 0.0005, BLOCK_HALF[2] + 0.0005
        local = np.array([(sx * hx, sy * hy, hz) for sx, sy in ((-1, -1), (-1, 1), (1, -1), (1, 1), (0, 0))])
        origin, rot = body_pose(self.client, self.block.uid)
        return self.block, origin + local @ rot.T

    def _success(self, penetration: float) -> bool:
        self.touched = self.touched or self.step_forces[self.block.uid] >= TOUCH_N
        self.ee_history.append(self.robot.ee_pose()[0])
        moves = np.linalg.norm(np.diff(self.ee_history[-STILL_STEPS - 1 :], axis=0), axis=1)
        still = len(moves) == STILL_STEPS and bool(np.all(moves < STILL))
        tip = self.held_pose()[0]
        near = world_sdf(self.client, self.block, tip[None])[0] <= NEAR
        shifted = np.linalg.norm(self.block_position() - self.block_start) > MAX_SHIFT
        return bool(self.touched and still and near and not shifted)
