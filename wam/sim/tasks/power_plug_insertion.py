"""Power plug insertion: two 1.5 x 6 x 16 mm blades, 12.7 mm apart, under a 34 x 18 x 24 mm
housing (held across its 18 mm side; 80 g in all), into two slots 16 mm deep in a 60 x 50 mm
socket; clearance 0.6-1.5 mm; success at >= 8 mm depth (the midpoint between the blades is
the plug's tip)."""

from __future__ import annotations

from wam.sim.bodies import Box
from wam.sim.tasks.insertion import InsertionTask


class PowerPlugInsertion(InsertionTask):
    name = "power_plug_insertion"
    prongs = ((-0.00635, 0.0, 0.0015, 0.006, 0.016), (0.00635, 0.0, 0.0015, 0.006, 0.016))
    housing = (Box((0.017, 0.009, 0.012), (0.0, 0.0, 0.028)),)
    grip_z = 0.030
    clearance_mm = (0.6, 1.5)
    hole_depth = 0.016
    required_depth = 0.008
    socket_size = (0.06, 0.05)
    plug_mass = 0.08
    yaw_period_deg = 180.0
