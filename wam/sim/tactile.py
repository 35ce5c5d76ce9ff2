"""TacFF sensor on a Panda finger pad: a 10 x 14 field of normal and shear force, N.

Model:
- Footprint: 140 taxel points on the pad's inner face (finger frame x in [-8.7, 8.7] mm,
  14 columns; z in [36.2, 53.7] mm, 10 rows; the face sits 1.05 mm inside the finger
  frame's y = 0 plane). Each taxel's indentation is `COMPLIANCE + skin - sdf`, clipped to
  [0, COMPLIANCE + skin], where sdf is the exact signed distance to a touching body and
  skin that body's own give (bodies.Body.skin: 0 for rigid parts; a soft ball spreads the
  same force over a wider, flatter patch).
- Normal channel: the pad's total solver normal force F_n, spread over the footprint in
  proportion to the indentation. The solver's contact points do not place a centre of
  pressure: what they carry is statically indeterminate in a two-finger grasp, and for an
  object wider than the pad (gear, nut, plug housing) pybullet keeps a single point at a
  corner of the pad's hull, later up to four clustered at one edge; a pressure law fitted to
  them moved 15-30 N of tared pressure around a plug carried through free air. The price: a
  moment on the grasp shows only through the footprint and the two pads' totals, not as a
  pressure gradient.
- Shear channels (pad x, pad z): the pad's total friction force, projected on the pad axes,
  spread over the footprint like the pressure. For a body both pads touch (the held
  object), the two pads' friction on it is split equally between them: how a rigid
  two-finger grasp shares a load is statically indeterminate, and the solver fills the
  indeterminate, equal-and-opposite part with internal squeeze that drifts with every
  twist or knock (+-2-15 N per pad after a 30 deg turn or a rim contact, locked in
  afterwards). The net load on the object, which is what the pads can know, is kept.
- Tare: `tare()` stores the current reading; later reads subtract it (shear always — the
  held object's weight and the squeeze of closing; normal only when `tare_normal`). A
  static grasp in free air then reads ~0 on the tared channels.
Output (3, 10, 14) float32: [normal, shear along pad x, shear along pad z], N per taxel.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pybullet as p

from wam.shapes import TACTILE_SHAPE
from wam.sim.bodies import Body, world_sdf
from wam.sim.robot import FINGERS, Panda

_, ROWS, COLS = TACTILE_SHAPE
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

    def __init__(self, robot: Panda, finger: int, bodies: Mapping[int, Body], tare_normal: bool):
        self.robot, self.link, self.other = robot, FINGERS[finger], FINGERS[1 - finger]
        self.side = 1 if finger == 0 else -1
        self.points = taxel_grid(self.side)
        self.bodies = bodies  # uid -> Body: the bodies the pad can feel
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
        contacts = self._contacts(self.link)
        field = np.zeros((3, ROWS, COLS), np.float32)
        weights = self._footprint(origin, rot, {c[2] for c in contacts})
        if contacts and weights.sum() > 0:
            share = weights / weights.sum()
            friction = self._friction(contacts) @ rot
            field[0] = (sum(c[9] for c in contacts) * share).reshape(ROWS, COLS)
            field[1] = (friction[0] * share).reshape(ROWS, COLS)
            field[2] = (friction[2] * share).reshape(ROWS, COLS)
        return field - self._offset

    def _contacts(self, link: int) -> list[tuple]:
        """pybullet contact points of a finger link with the bodies the pads can feel."""
        points = p.getContactPoints(bodyA=self.robot.uid, linkIndexA=link, physicsClientId=self.robot.client)
        return [c for c in points if c[2] in self.bodies]

    def _friction(self, contacts: list[tuple]) -> np.ndarray:
        """World friction force (3,) N on this pad: per touched body its own, or the mean of
        both pads' when the other pad touches that body too."""
        other = self._contacts(self.other)
        total = np.zeros(3)
        for uid in {c[2] for c in contacts}:
            own = _friction_sum([c for c in contacts if c[2] == uid])
            shared = [c for c in other if c[2] == uid]
            total += (own + _friction_sum(shared)) / 2 if shared else own
        return total

    def _footprint(self, origin: np.ndarray, rot: np.ndarray, touching: set[int]) -> np.ndarray:
        """Indentation (140,) m of each taxel by the touching bodies."""
        world = origin + self.points @ rot.T
        depth = np.zeros(len(self.points))
        for uid in touching:
            body = self.bodies[uid]
            give = COMPLIANCE + body.skin
            depth = np.maximum(depth, np.clip(give - world_sdf(self.robot.client, body, world), 0.0, give))
        return depth


def _friction_sum(contacts: list[tuple]) -> np.ndarray:
    """Total world friction force (3,) N of pybullet contact points (both lateral directions)."""
    return sum((c[10] * np.asarray(c[11]) + c[12] * np.asarray(c[13]) for c in contacts), np.zeros(3))
