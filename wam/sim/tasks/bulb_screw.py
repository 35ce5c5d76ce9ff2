"""Bulb screw: a light bulb (48 mm glass sphere on a 26 mm E26 base, 22 mm long; the glass's
centre 20 mm above the base's top, where it is held; 50 g) into a lamp socket (44 x 44 x 26 mm
block whose 23 mm mouth, 20 mm deep over a 6 mm floor, is narrower than the base, so the bulb
rests on it). Thread: E26, 3.63 mm pitch (7 per inch), running the mouth's depth less 2 mm;
the bulb must be turned 3/4 turn (2.7 mm in). Engagement tolerance (clearance 0.8-1.6 mm):
0.7-1.1 mm."""

from __future__ import annotations

import numpy as np
import pybullet as p

from wam.sim.bodies import Body, Box, Cylinder, Shape, Sphere, plate_with_holes
from wam.sim.env import Scene
from wam.sim.tasks.threading import ThreadTask

GLASS_R, BASE_R, BASE_L = 0.024, 0.013, 0.022
GLASS_Z = BASE_L + 0.020  # glass centre above the base's bottom
SOCKET, MOUTH, DEPTH, FLOOR = 0.044, 0.023, 0.020, 0.006
GLASS_SPIN_FRICTION = 0.1  # torsional friction of glass on the pads (x 0.1 of the pads: 0.2 N m at 20 N)


class BulbScrew(ThreadTask):
    name = "bulb_screw"
    grip_z = GLASS_Z
    clearance_mm = (0.8, 1.6)
    pitch = 0.00363
    required_turns = 0.75
    thread_length = DEPTH - 0.002
    plug_rgba = (0.95, 0.93, 0.8, 1)

    @property
    def socket_top_z(self) -> float:
        return FLOOR + DEPTH

    def _build(self, rng: np.random.Generator) -> Scene:
        scene = super()._build(rng)
        p.changeDynamics(scene.held.uid, -1, spinningFriction=GLASS_SPIN_FRICTION, physicsClientId=self.client)
        return scene

    def _plug_shapes(self) -> tuple[Shape, ...]:
        return (Cylinder(BASE_R, BASE_L / 2, (0.0, 0.0, BASE_L / 2)), Sphere(GLASS_R, (0.0, 0.0, GLASS_Z)))

    def _grip_width(self, shapes: tuple[Shape, ...]) -> float:
        return 2 * GLASS_R

    def _make_socket(self, centre: np.ndarray, orientation: tuple[float, float, float, float]) -> Body:
        mouth = plate_with_holes((SOCKET, SOCKET), DEPTH, [(0.0, 0.0, MOUTH, MOUTH)], -DEPTH)
        floor = Box((SOCKET / 2, SOCKET / 2, FLOOR / 2), (0.0, 0.0, -DEPTH - FLOOR / 2))
        return self.add_body(
            (*mouth, floor), (*centre, self.socket_top_z), rgba=(0.3, 0.3, 0.32, 1), orientation=orientation
        )
