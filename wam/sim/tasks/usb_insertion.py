"""USB insertion: a thin 12 x 4.5 x 14 mm plug tongue under a 16 x 8 x 30 mm housing (held
across its 8 mm side) into a slot 12 mm deep in a 50 x 40 mm socket; clearance 0.4-1.2 mm;
success at >= 8 mm depth."""

from __future__ import annotations

from wam.sim.bodies import Box
from wam.sim.tasks.insertion import InsertionTask, Prong


class UsbInsertion(InsertionTask):
    name = "usb_insertion"
    prongs = (Prong(0.0, 0.0, 0.012, 0.0045, 0.014),)
    housing = (Box((0.008, 0.004, 0.015), (0.0, 0.0, 0.029)),)
    grip_z = 0.032
    clearance_mm = (0.4, 1.2)
    hole_depth = 0.012
    required_depth = 0.008
    socket_size = (0.05, 0.04)
    yaw_period_deg = 180.0
