"""TacFF sensor on a Panda finger pad: a 10 x 14 field of normal and shear force, N.

Model (measured facts behind it in notes/pybullet.md):
- Footprint: 140 taxel points on the pad's inner face (finger frame x in [-8.7, 8.7] mm,
  14 columns; z in [36.2, 53.7] mm, 10 rows; the face sits 1.05 mm inside the finger
  frame's y = 0 plane). Each taxel's indentation is `COMPLIANCE - sdf`, clipped to
  [0, COMPLIANCE], where sdf is the exact signed distance to the touching box bodies.
- Normal channel: the pad's total solver normal force F_n, spread over the footprint by a
  linear pressure law whose centre of pressure matches the solver's contact points
  (so a moment on the grasp shows up as a pressure gradient).
- Shear channels (pad x, pad z): the pad's total friction force, projected on the pad axes,
  spread over the footprint like the pressure.
- Tare: `tare()` stores the current reading; later reads subtract it (shear always — raw
  solver friction in a static grasp is internal squeeze, not shear; normal only when
  `tare_normal`). A static grasp in free air then reads ~0 on the tared channels.
Output (3, 10, 14) float32: [normal, shear along pad x, shear along pad z], N per taxel.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np
import pybullet as p

from wam.sim.bodies import BoxBody, world_sdf
from wam.sim.robot import FINGERS, Panda

ROWS, COLS = 10, 14
PAD_X = (-0.0087, 0.0087)  # m, finger frame
PAD_Z = (0.0362, 0.0537)  # m, finger frame
FACE_DEPTH = 0.00105  # m, |y| of the inner face in the finger frame
COMPLIANCE = 0.0015  # m, indentation range of the pad skin


def taxel_grid(side: int) -> np.ndarray:
    """Taxel points (ROWS*COLS, 3) in the finger frame; side +1 left finger, -1 right."""
    z, x = np.meshgrid(np.linspace(*PAD_Z, ROWS), np.linspace(*PAD_X, COLS), indexing="ij")
    y = np.full_like(x, -side * FACE_DEPTH)
    return np.stack([x, y, z], axis=-1).reshape(-1, 3)


class TactileSensor:
    """One finger pad. `read()` -> (3, 10, 14) float32 N; `tare()` zeroes it."""

    def __init__(self, robot: Panda, finger: int, bodies: Mapping[int, BoxBody], tare_normal: bool = True):
        self.robot, self.link = robot, FINGERS[finger]
        self.side = 1 if finger == 0 else -1
        self.points = taxel_grid(self.side)
        self.bodies = bodies  # uid -> BoxBody: the bodies the pad can feel
        self.tare_normal = tare_normal
        self._offset = np.zeros((3, ROWS, COLS), np.float32)

    def tare(self) -> None:
        """Zero the sensor at its current reading."""
        self._offset = np.zeros_like(self._offset)
        raw = self.read()
        if not self.tare_normal:
            raw[0] = 0.0
        self._offset = raw

    def read(self) -> np.ndarray:
        """(3, 10, 14) float32: normal, shear x, shear z per taxel, N, minus the tare."""
        origin, rot = self.robot.link_frame(self.link)
        contacts = [
            c for c in p.getContactPoints(bodyA=self.robot.uid, linkIndexA=self.link, physicsClientId=self.robot.client)
            if c[2] in self.bodies
        ]
        field = np.zeros((3, ROWS, COLS), np.float32)
        weights = self._footprint(origin, rot, {c[2] for c in contacts})
        if contacts and weights.sum() > 0:
            normal = np.array([c[9] for c in contacts])
            where = (np.array([c[5] for c in contacts]) - origin) @ rot  # contact points, finger frame
            friction = sum(c[10] * np.asarray(c[11]) + c[12] * np.asarray(c[13]) for c in contacts) @ rot
            pressure = self._pressure(weights, normal.sum(), where, normal)
            share = pressure / max(pressure.sum(), 1e-9)
            field[0] = pressure.reshape(ROWS, COLS)
            field[1] = (friction[0] * share).reshape(ROWS, COLS)
            field[2] = (friction[2] * share).reshape(ROWS, COLS)
        return field - self._offset

    def _footprint(self, origin: np.ndarray, rot: np.ndarray, touching: set[int]) -> np.ndarray:
        """Indentation (140,) m of each taxel by the touching bodies."""
        world = origin + self.points @ rot.T
        depth = np.zeros(len(self.points))
        for uid in touching:
            sdf = world_sdf(self.robot.client, self.bodies[uid], world)
            depth = np.maximum(depth, np.clip(COMPLIANCE - sdf, 0.0, COMPLIANCE))
        return depth

    def _pressure(self, weights: np.ndarray, total: float, where: np.ndarray, forces: np.ndarray) -> np.ndarray:
        """Per-taxel normal force (140,) N: linear law on the footprint, total and CoP matched."""
        cop = (where * forces[:, None]).sum(0) / max(forces.sum(), 1e-9)
        pressure = np.full(len(weights), total / weights.sum()) * weights
        for axis in (0, 2):  # pad x and pad z
            u = self.points[:, axis]
            mean = (weights * u).sum() / weights.sum()
            var = (weights * (u - mean) ** 2).sum()
            if var > 1e-12:
                pressure += weights * total * (cop[axis] - mean) * (u - mean) / var
        pressure = np.clip(pressure, 0.0, None)
        return pressure * total / max(pressure.sum(), 1e-9)
