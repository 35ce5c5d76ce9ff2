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
- Moment (`moment_fields`): a rigid grasp in pybullet transmits the moment of the held
  part's contacts (a peg pressed on a rim off its axis) without a trace in the two pads' solver
  forces. The env passes that moment (contact_patch.py: the external contact force taken at
  its patch's centre of pressure, about the footprints' centre) to the pads as the taxel
  forces of least weighted norm (weights: the footprint) that add no net force: an elastic
  pad's answer, a normal-pressure gradient for a moment in the pad plane and torsional shear
  for one about the pad normal. The field's own moment (`field_wrench`) then reads it back.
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
    z: np.ndarray
    x: np.ndarray
    z, x = np.meshgrid(np.linspace(*PAD_Z, ROWS), np.linspace(*PAD_X, COLS), indexing="ij")
    y = np.full_like(x, -side * FACE_DEPTH)
    return np.stack([x, y, z], axis=-1).reshape(-1, 3)


class TactileSensor:
    """One finger pad. `read()` -> (3, 10, 14) float32 N; `tare()` zeroes it; `taxels()` says
    where its taxels are and which way its channels point."""

    def __init__(self, robot: Panda, finger: int, bodies: Mapping[int, Body], tare_normal: bool):
        self.robot, self.link, self.other = robot, FINGERS[finger], FINGERS[1 - finger]
        self.side = 1 if finger == 0 else -1
        self.points = taxel_grid(self.side)
        self.bodies = bodies  # uid -> Body: the bodies the pad can feel
        self.tare_normal = tare_normal
        self._offset: np.ndarray = np.zeros((3, ROWS, COLS), np.float32)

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
        field: np.ndarray = np.zeros((3, ROWS, COLS), np.float32)
        weights = self._footprint(origin, rot, {c[2] for c in contacts})
        if contacts and weights.sum() > 0:
            share = weights / weights.sum()
            friction = self._friction(contacts) @ rot
            field[0] = (sum(c[9] for c in contacts) * share).reshape(ROWS, COLS)
            field[1] = (friction[0] * share).reshape(ROWS, COLS)
            field[2] = (friction[2] * share).reshape(ROWS, COLS)
        return field - self._offset

    def taxels(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World taxel points (140, 3) m; world directions (3, 3) of the channels' forces on the
        pad (rows: normal, shear x, shear z); footprint weights (140,) m (0 where nothing touches)."""
        origin, rot = self.robot.link_frame(self.link)
        touching = {c[2] for c in self._contacts(self.link)}
        weights = self._footprint(origin, rot, touching) if touching else np.zeros(len(self.points))
        return origin + self.points @ rot.T, channel_axes(rot, self.side), weights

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


def channel_axes(rot: np.ndarray, side: int) -> np.ndarray:
    """World directions (3, 3) of the forces a pad's channels measure (rows: normal, i.e. the
    push of the object on the pad, then shear along pad x, shear along pad z), for a finger
    frame with rotation rot (3, 3); side +1 for the left finger, -1 for the right."""
    return np.stack([side * rot[:, 1], rot[:, 0], rot[:, 2]])


def moment_fields(
    pads: list[tuple[np.ndarray, np.ndarray, np.ndarray]], moment: np.ndarray, centre: np.ndarray
) -> list[np.ndarray]:
    """Per pad, the field (3, 10, 14) float32 N that adds no net force and the moment (3,) N m
    about centre (3,) m (world), with the least weighted norm over the pads' footprints.

    pads: each pad's `taxels()`. Zeros when nothing touches the pads or the moment is 0."""
    weights = np.concatenate([np.repeat(w, 3) for _, _, w in pads])
    if not np.any(moment) or weights.sum() <= 0:
        return [np.zeros((3, ROWS, COLS), np.float32) for _ in pads]
    wrench_of = np.concatenate([_unit_wrenches(points, axes, centre) for points, axes, _ in pads], axis=1)
    weighted = wrench_of * weights
    solution = weighted.T @ np.linalg.lstsq(weighted @ wrench_of.T, np.r_[np.zeros(3), moment], rcond=None)[0]
    per_pad = solution.reshape(len(pads), ROWS * COLS, 3)
    return [pad.T.reshape(3, ROWS, COLS).astype(np.float32) for pad in per_pad]


def _unit_wrenches(points: np.ndarray, axes: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """(6, 3 N) force and moment about centre of a 1 N reading of each taxel (N, 3) and channel
    (axes (3, 3)), ordered taxel-major like the field's (taxel, channel) pairs."""
    forces = np.broadcast_to(axes, (len(points), 3, 3))
    moments = np.cross((points - centre)[:, None, :], forces)
    return np.concatenate([forces, moments], axis=2).reshape(-1, 6).T


def field_wrench(
    fields: list[np.ndarray], points: list[np.ndarray], axes: list[np.ndarray], centre: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Net force (3,) N and moment (3,) N m about centre (3,) m of the taxel forces of pad
    fields (3, 10, 14), with each pad's taxel points (140, 3) and channel axes (3, 3)."""
    force, moment = np.zeros(3), np.zeros(3)
    for field, where, axis in zip(fields, points, axes):
        per_taxel = field.reshape(3, -1).T @ axis  # (140, 3) world force of each taxel
        force += per_taxel.sum(axis=0)
        moment += np.cross(where - centre, per_taxel).sum(axis=0)
    return force, moment


def _friction_sum(contacts: list[tuple]) -> np.ndarray:
    """Total world friction force (3,) N of pybullet contact points (both lateral directions)."""
    return sum((c[10] * np.asarray(c[11]) + c[12] * np.asarray(c[13]) for c in contacts), np.zeros(3))
