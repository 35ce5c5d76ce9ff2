"""Ball sorting: pick a ball off its stand and drop it into the bin of its class, which only
touch can tell.

Scene: a stand (40 x 40 x 30 mm with a 28 mm square cup in its top) holds a 40 mm ball
(60 g, friction 1.0); two identical open bins (90 x 120 mm inside, 40 mm high) stand 140 mm to either side
(+-y). The hand starts open around the ball at its centre, off by +-task.start_spread_mm (3 mm)
along the pads only (the cup holds the ball, so an offset across the grasp would close one
finger on it and leave the other short), the sensors tared empty. The EE target is kept
within 80 mm of the stand along x, 200 mm along y (over both bins) and 0-300 mm above the
table. Each seed draws the ball's class (after the layout): `hard` (0) goes to the +y bin,
`soft` (1) to the -y bin. The two classes are the same body to the physics — same
size, mass, friction and colour — so every image of an episode is bit-identical for either
class under the same actions. Only the pads feel the difference: a soft ball's skin gives 3 mm
(bodies.Body.skin), so the same grip force spreads over a patch twice as wide and flat
(tactile.py).

Success (at the end of a step): the ball rests (< 0.05 m/s) inside the bin of its class, below
its rim, touching neither finger. The episode ends as a failure when the ball rests in the
other bin.
"""

from __future__ import annotations

import numpy as np
import pybullet as p

from wam.sim.bodies import Body, Box, Sphere, body_pose, plate_with_holes, tray
from wam.sim.env import Scene, TaskEnv
from wam.sim.robot import FINGERS

BALL_R, BALL_MASS = 0.02, 0.06
STAND, STAND_H, CUP, CUP_DEPTH = 0.04, 0.03, 0.028, 0.008
BIN_INNER, BIN_WALL, BIN_H, BIN_OFFSET = (
    (0.09, 0.12),
    0.005,
    0.04,
    0.14,
)  # inner x, y; the hand (81 mm across y) goes in
SKINS = (0.0, 0.003)  # m: hard, soft
BIN_SIDE = (1.0, -1.0)  # class -> bin at +y or -y of the stand
RESTING = 0.05  # m/s


class BallSorting(TaskEnv):
    name = "ball_sorting"
    expert_kind = "sorting"
    start_spread_mm = 3.0

    def _build(self, rng: np.random.Generator) -> Scene:
        centre = self.target_xy(rng)
        offset = np.array([self.spread(rng, self.start_spread())[0], 0.0, 0.0])  # along the pads only
        self.ball_class = self._draw_class(rng)
        self.stand = self.add_body(self._stand_shapes(), (*centre, 0.0), rgba=(0.45, 0.5, 0.55, 1))
        self.bins = [
            self.add_body(
                tuple(tray(BIN_INNER, BIN_WALL, BIN_H)),
                (centre[0], centre[1] + side * BIN_OFFSET, 0.0),
                rgba=(0.75, 0.72, 0.65, 1),
            )
            for side in BIN_SIDE
        ]
        rest = np.array([*centre, STAND_H + np.sqrt(BALL_R**2 - (CUP / 2) ** 2)])
        ball = self.add_body(
            (Sphere(BALL_R),),
            rest,
            mass=BALL_MASS,
            rgba=(0.85, 0.45, 0.15, 1),
            friction=1.0,
            skin=SKINS[self.ball_class],
        )
        low = np.array([centre[0] - 0.08, centre[1] - 0.2, 0.0])
        return Scene(
            ball,
            tuple(offset),
            2 * BALL_R,
            rest + offset,
            (self.stand.uid, *(b.uid for b in self.bins)),
            (low, low + np.array([0.16, 0.4, 0.3])),
            grasped=False,
        )

    @staticmethod
    def _draw_class(rng: np.random.Generator) -> int:
        """This seed's ball class (0 hard, 1 soft), drawn after the layout."""
        return int(rng.integers(2))

    @staticmethod
    def _stand_shapes() -> tuple[Box, ...]:
        cup = plate_with_holes((STAND, STAND), CUP_DEPTH, [(0.0, 0.0, CUP, CUP)], STAND_H - CUP_DEPTH)
        block = Box((STAND / 2, STAND / 2, (STAND_H - CUP_DEPTH) / 2), (0.0, 0.0, (STAND_H - CUP_DEPTH) / 2))
        return (block, *cup)

    def target_bin(self) -> Body:
        """The bin the ball belongs in (privileged)."""
        return self.bins[self.ball_class]

    def bin_drop_point(self, bin_body: Body) -> np.ndarray:
        """World position (3,) m of a bin's inner floor centre."""
        return body_pose(self.client, bin_body.uid)[0] + np.array([0.0, 0.0, BIN_WALL])

    def view_targets(self) -> tuple[Body, np.ndarray]:
        """The target bin and its floor (5, 3) world m: corners inset 5 mm + centre, 0.5 mm above."""
        hx, hy = BIN_INNER[0] / 2 - 0.005, BIN_INNER[1] / 2 - 0.005
        local = np.array([(sx * hx, sy * hy, 0.0005) for sx, sy in ((-1, -1), (-1, 1), (1, -1), (1, 1), (0, 0))])
        return self.target_bin(), self.bin_drop_point(self.target_bin()) + local

    def _resting_in(self, bin_body: Body) -> bool:
        ball = self.held_pose()[0]
        rel = ball - self.bin_drop_point(bin_body)
        inside = np.all(np.abs(rel[:2]) <= np.asarray(BIN_INNER) / 2) and rel[2] < BIN_H - BIN_WALL
        speed = np.linalg.norm(p.getBaseVelocity(self.scene.held.uid, physicsClientId=self.client)[0])
        held = any(
            p.getContactPoints(self.robot.uid, self.scene.held.uid, finger, -1, physicsClientId=self.client)
            for finger in FINGERS
        )
        return bool(inside and speed < RESTING and not held)

    def _success(self, penetration: float) -> bool:
        return self._resting_in(self.target_bin())

    def _failure(self) -> str | None:
        wrong = self.bins[1 - self.ball_class]
        return "the ball rests in the other class's bin" if self._resting_in(wrong) else None
