"""Gear assembly: slide a held gear (a 30 x 30 x 10 mm square ring, 60 g, held at half its
thickness) onto a fixed 10 x 10 mm shaft standing 25 mm on a 60 x 60 x 10 mm base
(task.socket_width_mm sets its sides); clearance (bore - shaft width) 0.5-1.5 mm; success
when the gear's bottom is >= 8 mm below the shaft
top, centred on it within the clearance.

The inverse of the peg: the hole is in the held part. The plug frame is the gear's bottom
centre, the socket frame the shaft's top centre, so the insertion success test and expert
apply unchanged (see insertion.py).
"""

from __future__ import annotations

import numpy as np

from wam.sim.bodies import Body, Box, body_pose, plate_with_holes
from wam.sim.tasks.insertion import SOCKET_RGBA, InsertionTask, plain_block

GEAR, THICK, SHAFT, SHAFT_H, BASE_H = 0.03, 0.01, 0.01, 0.025, 0.01


class GearAssembly(InsertionTask):
    name = "gear_assembly"
    grip_z = THICK / 2
    clearance_mm = (0.5, 1.5)
    required_depth = 0.008
    plug_mass = 0.06
    held_is_female = True
    socket_size = (0.06, 0.06)  # the shaft's base

    @property
    def socket_top_z(self) -> float:
        return BASE_H + SHAFT_H

    def _plug_shapes(self) -> tuple[Box, ...]:
        bore = SHAFT + self.clearance
        return tuple(plate_with_holes((GEAR, GEAR), THICK, [(0.0, 0.0, bore, bore)], 0.0))

    def _make_socket(self, centre: np.ndarray, orientation: tuple[float, float, float, float]) -> Body:
        shaft = Box((SHAFT / 2, SHAFT / 2, SHAFT_H / 2), (0.0, 0.0, -SHAFT_H / 2))
        half = np.asarray(self.socket_footprint()) / 2
        base = Box((half[0], half[1], BASE_H / 2), (0.0, 0.0, -SHAFT_H - BASE_H / 2))
        return self.add_body(
            (shaft, base),
            (*centre, self.socket_top_z),
            rgba=SOCKET_RGBA,
            orientation=orientation,
            drawn=self._drawn_socket((plain_block(BASE_H, top=-SHAFT_H),)),
        )

    def _mark_z(self) -> float:
        """The mark is printed on the base (the shaft is not drawn under task.socket_view=mark)."""
        return BASE_H

    def view_targets(self) -> tuple[Body, np.ndarray]:
        """The shaft and its top face (5, 3) world m: corners inset 0.5 mm + centre, 0.5 mm above."""
        h = SHAFT / 2 - 0.0005
        local = np.array([(sx * h, sy * h, 0.0005) for sx, sy in ((-1, -1), (-1, 1), (1, -1), (1, 1), (0, 0))])
        origin, rot = body_pose(self.client, self.socket.uid)
        return self.socket, origin + local @ rot.T
