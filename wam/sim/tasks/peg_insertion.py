"""Peg insertion: a 12 x 12 x 55 mm square peg, grasped 10 mm below its top, into a blind
square hole 25 mm deep; clearance (hole - peg width) 0.5-2 mm; success at >= 15 mm depth."""

from __future__ import annotations

from wam.sim.tasks.insertion import InsertionTask, Prong


class PegInsertion(InsertionTask):
    name = "peg_insertion"
    prongs = (Prong(0.0, 0.0, 0.012, 0.012, 0.055),)
    grip_z = 0.045
    clearance_mm = (0.5, 2.0)
    hole_depth = 0.025
    required_depth = 0.015
