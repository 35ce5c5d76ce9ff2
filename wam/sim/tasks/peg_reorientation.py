"""Peg reorientation: a peg held tilted 40-60 deg must be stood upright by pivoting it in the
grasp against a wall, then placed upright in a holder.

Scene: the insertion task's socket is the holder (50 x 50 mm, a 15 mm deep square hole over a
5 mm floor, 1.5-3 mm clearance, turned by the socket yaw); a wall (30 x 80 x 35 mm) stands with its face
70 mm beyond the holder's centre in +x. The 12 x 12 x 60 mm peg is grasped 45 mm above its
tip, its axis tilted by 40-60 deg (per seed) about world y so the tip points towards the
wall; the tip starts 20 mm (+-task.start_spread_mm, 8 mm) short of the wall face, 55-65 mm
above the table. Pushing the tip's edge against the wall while the hand moves on an arc
around it turns the peg in the grasp (the pads' torsional friction is the only resistance).

Success: the insertion success on the holder (>= 10 mm deep, on its axis, peg within 10 deg
of vertical, penetration <= 1.5 mm) with the hand upright too (its axis within 15 deg of
straight down): a wrist turned 50 deg cannot stand in for the pivot.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pybullet as p

from wam.sim.bodies import Box
from wam.sim.env import Scene
from wam.sim.tasks.insertion import InsertionTask, Prong

PEG_W, PEG_L, GRIP = 0.012, 0.06, 0.045
WALL_GAP = 0.07  # m from the holder's centre to the wall face (+x)
WALL = (0.03, 0.08, 0.035)  # m: thickness (x), width (y), height
TILT_DEG = (40.0, 60.0)
TIP_SHORT = 0.02  # m: the tip starts this far short of the wall face
MAX_HAND_TILT = np.cos(np.radians(15.0))


class PegReorientation(InsertionTask):
    name = "peg_reorientation"
    expert_kind = "reorientation"
    prongs = (Prong(0.0, 0.0, PEG_W, PEG_W, PEG_L),)
    grip_z = GRIP
    clearance_mm = (1.5, 3.0)
    hole_depth = 0.015
    socket_floor = 0.005
    socket_size = (0.05, 0.05)
    required_depth = 0.010
    start_spread_mm = 8.0

    def _build(self, rng: np.random.Generator) -> Scene:
        scene = super()._build(rng)
        tilt = np.radians(rng.uniform(*TILT_DEG))
        centre = self.socket_position()
        self.wall_x = float(centre[0] + WALL_GAP)
        self.wall = self.add_body(
            (Box((WALL[0] / 2, WALL[1] / 2, WALL[2] / 2)),),
            (self.wall_x + WALL[0] / 2, centre[1], WALL[2] / 2),
            rgba=(0.55, 0.5, 0.45, 1),
        )
        orn = tuple(p.getQuaternionFromEuler((0.0, -tilt, 0.0)))
        axis = np.asarray(p.getMatrixFromQuaternion(orn)).reshape(3, 3)[:, 2]
        tip = np.array([scene.ee_start[0] + WALL_GAP - TIP_SHORT, scene.ee_start[1], scene.ee_start[2] - GRIP])
        return dataclasses.replace(
            scene, ee_start=tip + GRIP * axis, held_orn=orn, contact_bodies=(self.socket.uid, self.wall.uid)
        )

    def hand_upright(self) -> bool:
        """The EE's approach axis is within 15 deg of straight down."""
        rot = np.asarray(p.getMatrixFromQuaternion(self.robot.ee_pose()[1])).reshape(3, 3)
        return bool(-rot[2, 2] >= MAX_HAND_TILT)

    def _success(self, penetration: float) -> bool:
        return super()._success(penetration) and self.hand_upright()
