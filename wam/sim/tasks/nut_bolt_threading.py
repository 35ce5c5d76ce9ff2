"""Nut-bolt threading: a square M16 nut (24 x 24 x 13 mm, 14 mm bore: the thread's minor
diameter, narrower than the 16 mm bolt, so it rests on the bolt's end; 50 g, held at half its
thickness) onto a 16 mm bolt standing 40 mm on a 60 x 60 x 10 mm base; the thread runs the
bolt's length less the nut's thickness. Thread: M16 coarse, 2 mm pitch; the nut must be turned 3/4 turn
(1.5 mm in). Engagement tolerance ("tight fit", clearance 0.4-0.8 mm): 0.5-0.7 mm."""

from __future__ import annotations

import numpy as np

from wam.sim.bodies import Body, Box, Cylinder, plate_with_holes
from wam.sim.tasks.threading import ThreadTask

NUT, THICK, BORE = 0.024, 0.013, 0.014
BOLT_R, SHAFT_H, BASE_H = 0.008, 0.04, 0.01


class NutBoltThreading(ThreadTask):
    name = "nut_bolt_threading"
    grip_z = THICK / 2
    clearance_mm = (0.4, 0.8)
    pitch = 0.002
    required_turns = 0.75
    thread_length = SHAFT_H - THICK

    @property
    def socket_top_z(self) -> float:
        return BASE_H + SHAFT_H

    def _plug_shapes(self) -> tuple[Box, ...]:
        return tuple(plate_with_holes((NUT, NUT), THICK, [(0.0, 0.0, BORE, BORE)], 0.0))

    def _make_socket(self, centre: np.ndarray, orientation: tuple[float, float, float, float]) -> Body:
        shaft = Cylinder(BOLT_R, SHAFT_H / 2, (0.0, 0.0, -SHAFT_H / 2))
        base = Box((0.03, 0.03, BASE_H / 2), (0.0, 0.0, -SHAFT_H - BASE_H / 2))
        return self.add_body(
            (shaft, base), (*centre, self.socket_top_z), rgba=(0.7, 0.7, 0.72, 1), orientation=orientation
        )
