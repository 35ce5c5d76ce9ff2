"""The task registry: name -> TaskEnv subclass (the nine simulated tasks of the paper's Table I)."""

from __future__ import annotations

from wam.sim.env import TaskEnv
from wam.sim.tasks.ball_sorting import BallSorting
from wam.sim.tasks.bulb_screw import BulbScrew
from wam.sim.tasks.gear_assembly import GearAssembly
from wam.sim.tasks.nut_bolt_threading import NutBoltThreading
from wam.sim.tasks.object_search import ObjectSearch
from wam.sim.tasks.peg_insertion import PegInsertion
from wam.sim.tasks.peg_reorientation import PegReorientation
from wam.sim.tasks.power_plug_insertion import PowerPlugInsertion
from wam.sim.tasks.usb_insertion import UsbInsertion

TASKS: dict[str, type[TaskEnv]] = {
    cls.name: cls
    for cls in (
        PegInsertion,
        UsbInsertion,
        PowerPlugInsertion,
        GearAssembly,
        ObjectSearch,
        BulbScrew,
        NutBoltThreading,
        PegReorientation,
        BallSorting,
    )
}
