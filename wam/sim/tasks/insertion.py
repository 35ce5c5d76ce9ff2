"""Shared insertion task: a grasped plug with one or more prongs, a socket with matching holes.

Geometry (subclasses fill the class attributes): the plug frame's origin is the bottom
centre of its prong group (its tip); prongs are `Prong`s, (centre x, centre y, width x,
width y, length) m and optionally the height of their bottom above the tip and an extra width
of their hole, the housing is boxes above them; the grip centre (placed at the EE, between the
pads) is at `grip_z` on the plug axis. The socket's holes are the prongs' cross sections
widened by the clearance (hole width - prong width, sampled per episode from
`clearance_mm` unless task.clearance_mm is set) and the prong's own slack. The socket is a `socket_size` block (60 x
60 mm unless a task says otherwise; task.socket_width_mm sets both sides, a panel) on the
table, its holes `hole_depth` deep over a `socket_floor` (10 mm) floor; its frame's origin is
the centre of its top face. The plug weighs `plug_mass` (50 g unless a task says otherwise).

Randomised per seed: socket position (+-task.target_spread_mm, 20 mm), clearance, EE start
(+-task.start_spread_mm, 15 mm by default, tip 35-45 mm above the socket), the "coarse
estimate" of the socket position a vision system would give: off by task.offset_mm (2-4 mm)
in a random direction — more than the clearance, so an expert that trusts it touches the
rim and has to correct by touch — and the socket's yaw about the vertical, uniform in
+-task.socket_yaw_deg (30 deg; 0 = never turned), drawn after everything else so that
turning it off leaves every other draw of a seed unchanged. With task.socket_view=mark the
camera sees the socket as a plain block with a dark square frame printed around the coarse
estimate (the holes are there, only not drawn): the image shows where the estimate is, never
how far off; and the estimate, not the socket, is placed at the target place (and the EE start
around it), so neither says which way the hole lies.
The plug starts unturned: it
has to be turned to the socket (modulo its symmetry, `yaw_period_deg`). The EE target is
kept within 80 mm of the socket along x and y, and between the table and 300 mm above it.

Success (all at once, at the end of a control step): tip depth below the socket top >=
`required_depth`; tip within clearance/2 + 0.3 mm of the hole axis on both socket axes;
plug axis within 10 deg of the socket axis; interpenetration of plug and socket during the
step <= 1.5 mm. A plug forced through a rim is laterally off by more than the clearance;
a plug turned against the socket's yaw cannot enter without that interpenetration.
"""

from __future__ import annotations

from typing import ClassVar, NamedTuple

import numpy as np

from wam.sim.bodies import Body, Box, Shape, body_pose, create_mark, plate_with_holes, yaw_quaternion
from wam.sim.env import Scene, TaskEnv
from wam.sim.robot import DOWN

LATERAL_SLACK = 0.0003  # m, added to clearance/2 in the lateral success test
MAX_TILT_COS = np.cos(np.radians(10.0))
MAX_PENETRATION = 0.0015  # m
SOCKET_RGBA = (0.75, 0.72, 0.65, 1)
MARK_RGBA = (0.1, 0.1, 0.12, 1)  # the printed mark of task.socket_view=mark
MARK_SIDE, MARK_LINE = 0.03, 0.003  # m: the mark's square frame, outer side and line width
PLAIN_SIDE = 1.0  # m: sides of the plain block drawn for the socket (beyond every wrist view)


class Prong(NamedTuple):
    """One prong of a plug, m in the plug frame: its centre (x, y), widths (x, y) and length;
    `bottom`: how far above the tip its lower face is (0: at the tip; a prong that another
    leads); `slack`: width its hole has beyond the episode's clearance, on both axes."""

    cx: float
    cy: float
    wx: float
    wy: float
    length: float
    bottom: float = 0.0
    slack: float = 0.0


def plain_block(height: float, top: float = 0.0) -> Box:
    """A PLAIN_SIDE-wide block `height` m tall below z = `top` (m, socket frame): what
    task.socket_view=mark draws."""
    return Box((PLAIN_SIDE / 2, PLAIN_SIDE / 2, height / 2), (0.0, 0.0, top - height / 2))


class InsertionTask(TaskEnv):
    expert_kind = "insertion"
    prongs: ClassVar[tuple[Prong, ...]]
    housing: ClassVar[tuple[Box, ...]] = ()
    grip_z: ClassVar[float]
    clearance_mm: ClassVar[tuple[float, float]]
    hole_depth: ClassVar[float]
    socket_size: ClassVar[tuple[float, float]] = (0.06, 0.06)
    socket_floor: ClassVar[float] = 0.01
    plug_mass: ClassVar[float] = 0.05
    plug_rgba: ClassVar[tuple[float, float, float, float]] = (0.2, 0.4, 0.8, 1)
    start_spread_mm: ClassVar[float] = 15.0
    yaw_period_deg: ClassVar[float | None] = 90.0  # the plug's symmetry about its axis; None: round
    ee_orn: ClassVar[tuple[float, float, float, float]] = DOWN  # EE start orientation
    held_is_female: ClassVar[bool] = False  # the hole is in the held part (a gear over a shaft)

    def _build(self, rng: np.random.Generator) -> Scene:
        lo, hi = self.clearance_mm
        clearance_mm = self.config.clearance_mm or rng.uniform(lo, hi)
        self.clearance = clearance_mm / 1000.0
        centre = self.target_xy(rng)
        angle, radius = rng.uniform(0, 2 * np.pi), rng.uniform(*self.config.offset_mm) / 1000.0
        start_xy, lift = centre + self.spread(rng, self.start_spread()), rng.uniform(0.035, 0.045)
        self.socket_yaw = float(np.radians(rng.uniform(-1.0, 1.0) * self.config.socket_yaw_deg))
        if self.config.socket_view == "mark":
            # The mark (the estimate) takes the target's place and the socket lies off it, so
            # where the mark is says nothing about the direction of the offset.
            centre = centre - radius * np.array([np.cos(angle), np.sin(angle)])
        self.socket = self._make_socket(centre, yaw_quaternion(self.socket_yaw))
        self.coarse_estimate = np.array([*centre, self.socket_top_z]) + radius * np.array(
            [np.cos(angle), np.sin(angle), 0]
        )
        if self.config.socket_view == "mark":
            self._print_mark(self.coarse_estimate[:2])
        shapes = self._plug_shapes()
        plug = self.add_body(shapes, (0, 0, 1), mass=self.plug_mass, rgba=self.plug_rgba, friction=1.0)
        start = np.array([*start_xy, self.socket_top_z + lift + self.grip_z])
        low = np.array([*(centre - 0.08), 0.0])
        width = self._grip_width(shapes)
        return Scene(
            plug,
            (0, 0, self.grip_z),
            width,
            start,
            (self.socket.uid,),
            (low, low + np.array([0.16, 0.16, 0.3])),
            self.ee_orn,
        )

    def _grip_width(self, shapes: tuple[Shape, ...]) -> float:
        """Width (m, along world y) of the plug's boxes at the grip height: what the pads close on."""
        boxes = plug_boxes(shapes, self.name)
        at_grip = [b for b in boxes if abs(b.centre[2] - self.grip_z) <= b.half[2]]
        return 2 * max(abs(b.centre[1]) + b.half[1] for b in at_grip)

    def socket_footprint(self) -> tuple[float, float]:
        """Sides (x, y) m of the socket's block: task.socket_width_mm on both, or the task's own."""
        width = self.config.socket_width_mm
        return self.socket_size if width is None else (width / 1000.0, width / 1000.0)

    @property
    def socket_top_z(self) -> float:
        return self.hole_depth + self.socket_floor

    @property
    def required_depth(self) -> float:
        """Tip depth (m) below the socket top that success asks for: each task's own constant
        (a class attribute), or what its thread advances (ThreadTask)."""
        raise NotImplementedError(f"{type(self).__name__} does not say its required_depth")

    def plug_prongs(self) -> tuple[Prong, ...]:
        """This episode's prongs: the task's own (a task whose prongs depend on its config says so)."""
        return self.prongs

    def _plug_shapes(self) -> tuple[Shape, ...]:
        prongs = tuple(
            Box((p.wx / 2, p.wy / 2, p.length / 2), (p.cx, p.cy, p.bottom + p.length / 2)) for p in self.plug_prongs()
        )
        return prongs + self.housing

    def _hole_widths(self, prong: Prong) -> tuple[float, float]:
        """Width (x, y) m of the hole a prong enters: its own, the clearance and its slack."""
        extra = self.clearance + prong.slack
        return prong.wx + extra, prong.wy + extra

    def _make_socket(self, centre: np.ndarray, orientation: tuple[float, float, float, float]) -> Body:
        """The socket body, its top-face centre at (centre, socket_top_z), turned by `orientation`."""
        holes = [(p.cx, p.cy, *self._hole_widths(p)) for p in self.plug_prongs()]
        size = self.socket_footprint()
        boxes = plate_with_holes(size, self.hole_depth, holes, -self.hole_depth)
        floor = Box(
            (size[0] / 2, size[1] / 2, self.socket_floor / 2),
            (0, 0, -self.hole_depth - self.socket_floor / 2),
        )
        return self.add_body(
            (*boxes, floor),
            (*centre, self.socket_top_z),
            rgba=SOCKET_RGBA,
            orientation=orientation,
            drawn=self._drawn_socket(self._plain_socket()),
        )

    def _plain_socket(self) -> tuple[Box, ...]:
        """What the camera sees of the socket under task.socket_view=mark (socket frame): a block
        of its height with no hole, PLAIN_SIDE wide so that no edge is in view either."""
        return (plain_block(self.hole_depth + self.socket_floor),)

    def _drawn_socket(self, plain: tuple[Box, ...]) -> tuple[Box, ...] | None:
        """The socket shapes the camera sees: None (the body's own) unless task.socket_view=mark."""
        return plain if self.config.socket_view == "mark" else None

    def _mark_z(self) -> float:
        """Height (m, world) of the surface the mark is printed on: the socket's top face."""
        return self.socket_top_z

    def _print_mark(self, xy: np.ndarray) -> None:
        """task.socket_view=mark: a dark square frame (MARK_SIDE outside, MARK_LINE lines) printed
        on the socket's visible surface around `xy` (world m), the coarse estimate: all the camera
        shows of where the hole is. A frame rather than a spot, so that it stays in view around
        the held part down to the contact. Nothing touches it."""
        half, line, thick = MARK_SIDE / 2, MARK_LINE / 2, 0.0001
        middle = half - line
        bars = (
            Box((half, line, thick), (0.0, middle, 0.0)),
            Box((half, line, thick), (0.0, -middle, 0.0)),
            Box((line, half, thick), (middle, 0.0, 0.0)),
            Box((line, half, thick), (-middle, 0.0, 0.0)),
        )
        create_mark(self.client, bars, (*xy, self._mark_z() + thick), rgba=MARK_RGBA)

    def tip_in_socket(self) -> tuple[np.ndarray, float]:
        """Plug tip in the socket frame (3,) m, and cos of the angle between their axes."""
        tip, rot = self.held_pose()
        origin, srot = body_pose(self.client, self.socket.uid)
        return (tip - origin) @ srot, float(rot[:, 2] @ srot[:, 2])

    def socket_position(self) -> np.ndarray:
        """True world position (3,) m of the socket's top-face centre (privileged)."""
        return body_pose(self.client, self.socket.uid)[0]

    def view_targets(self) -> tuple[Body, np.ndarray]:
        """The socket and its holes' mouths (K, 3) world m: corners inset 0.5 mm + centre, 1 mm deep."""
        origin, rot = body_pose(self.client, self.socket.uid)
        local = []
        for prong in self.plug_prongs():
            hx, hy = (w / 2 - 0.0005 for w in self._hole_widths(prong))
            corners = ((-1, -1), (-1, 1), (1, -1), (1, 1), (0, 0))
            local += [(prong.cx + sx * hx, prong.cy + sy * hy, -0.001) for sx, sy in corners]
        return self.socket, origin + np.asarray(local) @ rot.T

    def _success(self, penetration: float) -> bool:
        rel, cos_tilt = self.tip_in_socket()
        lateral_ok = np.all(np.abs(rel[:2]) <= self.clearance / 2 + LATERAL_SLACK)
        return bool(
            -rel[2] >= self.required_depth
            and lateral_ok
            and cos_tilt >= MAX_TILT_COS
            and penetration <= MAX_PENETRATION
        )


def plug_boxes(shapes: tuple[Shape, ...], task: str) -> tuple[Box, ...]:
    """A plug's shapes as the boxes that the insertion task's own grip width is measured on; a
    TypeError for a plug of other shapes (a bulb), whose task has to measure its own."""
    boxes = tuple(shape for shape in shapes if isinstance(shape, Box))
    if len(boxes) != len(shapes):
        kinds = ", ".join(sorted({type(shape).__name__ for shape in shapes}))
        raise TypeError(f"{task}: a plug of {kinds} shapes, not boxes alone, needs the task's own _grip_width")
    return boxes
