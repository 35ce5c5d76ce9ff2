"""Power plug insertion: two 1.5 x 6 x 16 mm blades, 12.7 mm apart, under a 34 x 18 x 24 mm
housing (held across its 18 mm side; 80 g in all), into two slots 16 mm deep in a 60 x 50 mm
socket; clearance 0.6-1.5 mm; success at >= 8 mm depth (the midpoint between the blades is
the plug's tip).

With task.ground_pin (the `contact` setting's plug) it is a grounded plug: a 6 x 6 x 16 mm
pin midway between the blades leads them by 3 mm (the blades are 13 mm long, from 3 mm above
the tip), as a grounding pin does, so a miss rests the pin alone on the rim of its hole; the
pin's hole takes the clearance, the blades' slots 0.6 mm more, so that a pin in its hole
brings the blades in without jamming them. The tip is then the pin's lower face."""

from __future__ import annotations

from wam.sim.bodies import Box
from wam.sim.tasks.insertion import InsertionTask, Prong

BLADE_LEAD = 0.003  # m: how far the grounding pin reaches below the blades
BLADE_SLACK = 0.0006  # m: the blades' slots' width beyond the clearance, with a grounding pin
BLADES = (Prong(-0.00635, 0.0, 0.0015, 0.006, 0.016), Prong(0.00635, 0.0, 0.0015, 0.006, 0.016))
GROUNDED = (
    Prong(0.0, 0.0, 0.006, 0.006, 0.016),
    *(b._replace(length=b.length - BLADE_LEAD, bottom=BLADE_LEAD, slack=BLADE_SLACK) for b in BLADES),
)


class PowerPlugInsertion(InsertionTask):
    name = "power_plug_insertion"
    prongs = BLADES
    housing = (Box((0.017, 0.009, 0.012), (0.0, 0.0, 0.028)),)
    grip_z = 0.030
    clearance_mm = (0.6, 1.5)
    hole_depth = 0.016
    required_depth = 0.008
    socket_size = (0.06, 0.05)
    plug_mass = 0.08
    yaw_period_deg = 180.0

    def plug_prongs(self) -> tuple[Prong, ...]:
        """The two blades, or with task.ground_pin the grounding pin and the shorter blades."""
        return GROUNDED if self.config.ground_pin else BLADES
