"""Each task's bodies, measured in pybullet, against the task table of docs/simulation.md and the task
modules' docstrings: part sizes, hole depths, what stands on the table, the fit drawn per seed
and the start pose. The sizes are read back from pybullet's collision shapes (what the physics
simulates), not from the task classes; a geometry constant edited by mistake changes what every
demonstration and evaluation means."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p
import pytest

from wam.sim.bodies import body_pose
from wam.sim.env import WORK_POINT

from .simtools import env_factory  # noqa: F401  (fixture)

SEEDS = range(12)
MM = 1000.0


@dataclass(frozen=True)
class Part:
    """One collision shape of a body, in the body frame, mm: full size (x, y, z) and centre."""

    round: bool  # a cylinder or sphere: its footprint is the disc inside size x
    size: np.ndarray
    centre: np.ndarray

    def covers(self, x: float, y: float) -> bool:
        d = np.array([x, y]) - self.centre[:2]
        if self.round:
            return float(np.hypot(*d)) < self.size[0] / 2
        return bool(np.all(np.abs(d) < self.size[:2] / 2))

    @property
    def top(self) -> float:
        return float(self.centre[2] + self.size[2] / 2)

    @property
    def bottom(self) -> float:
        return float(self.centre[2] - self.size[2] / 2)


def parts(env, uid: int) -> list[Part]:
    """The body's collision shapes as pybullet holds them (boxes, cylinders, spheres)."""
    out = []
    for shape in p.getCollisionShapeData(uid, -1, physicsClientId=env.client):
        kind, dims, centre = shape[2], np.asarray(shape[3]) * MM, np.asarray(shape[5]) * MM
        if kind == p.GEOM_BOX:
            out.append(Part(False, dims, centre))
        elif kind == p.GEOM_CYLINDER:  # dims: length, radius
            out.append(Part(True, np.array([2 * dims[1], 2 * dims[1], dims[0]]), centre))
        elif kind == p.GEOM_SPHERE:  # dims: radius
            out.append(Part(True, np.full(3, 2 * dims[0]), centre))
    return out


def surface_under(shapes: list[Part], x: float, y: float, below: float = np.inf) -> float:
    """Height (mm) of the highest top face at (x, y) that is not above `below`."""
    return max(s.top for s in shapes if s.covers(x, y) and s.top <= below + 1e-6)


def gap(shapes: list[Part], axis: int, at: tuple[float, float, float]) -> float:
    """Width (mm) of the free space around the point `at` (x, y, z) along `axis` (0: x, 1: y),
    between the nearest faces of the shapes on either side of it at that height."""
    other, point = 1 - axis, np.asarray(at)
    level = [s for s in shapes if abs(s.centre[2] - point[2]) < s.size[2] / 2]
    across = [s for s in level if abs(s.centre[other] - point[other]) < s.size[other] / 2]
    right = min(s.centre[axis] - s.size[axis] / 2 for s in across if s.centre[axis] > point[axis])
    left = max(s.centre[axis] + s.size[axis] / 2 for s in across if s.centre[axis] < point[axis])
    return right - left


def extent(shapes: list[Part]) -> np.ndarray:
    """Size (3,) mm of the body-frame box around every shape."""
    return np.max([s.centre + s.size / 2 for s in shapes], 0) - np.min([s.centre - s.size / 2 for s in shapes], 0)


def socket_top(env) -> float:
    """World height (mm) of the socket frame: its top face, the shaft's or the bolt's end."""
    return float(body_pose(env.client, env.socket.uid)[0][2] * MM)


def aabb_mm(env, uid: int) -> np.ndarray:
    return np.asarray(p.getAABB(uid, physicsClientId=env.client)) * MM


def spans(values: list[float], lo: float, hi: float, slack: float = 1e-6) -> None:
    """Every value within [lo, hi] (+- slack), and the seeds reach into both ends of it."""
    assert lo - slack <= min(values) and max(values) <= hi + slack, (lo, hi, values)
    assert min(values) < lo + 0.35 * (hi - lo) and max(values) > hi - 0.35 * (hi - lo), (lo, hi, values)


# task -> the held part's prongs at its tip (width x, width y, centre x, length; centre y is 0), mm; hole depth, mm
PRONGS = {
    "peg_insertion": ([(12.0, 12.0, 0.0, 55.0)], 25.0),
    "usb_insertion": ([(12.0, 4.5, 0.0, 14.0)], 12.0),
    "power_plug_insertion": ([(1.5, 6.0, -6.35, 16.0), (1.5, 6.0, 6.35, 16.0)], 16.0),
    "peg_reorientation": ([(12.0, 12.0, 0.0, 60.0)], 15.0),
}
FIT_MM = {
    "peg_insertion": (0.5, 2.0),
    "usb_insertion": (0.4, 1.2),
    "power_plug_insertion": (0.6, 1.5),
    "peg_reorientation": (1.5, 3.0),
    "gear_assembly": (0.5, 1.5),
}


@pytest.mark.parametrize("name", sorted(PRONGS))
def test_plugs_and_sockets_have_the_documented_sizes_fits_and_depths(env_factory, name):  # noqa: F811
    prongs, depth = PRONGS[name]
    env = env_factory(name)
    fits = []
    for seed in SEEDS:
        env.reset(seed)
        plug = parts(env, env.scene.held.uid)
        tips = sorted((s for s in plug if s.bottom < 0.01), key=lambda s: s.centre[0])  # at the plug's tip
        found = [(s.size[0], s.size[1], s.centre[0], s.size[2], s.centre[1]) for s in tips]
        np.testing.assert_allclose(found, [(*prong, 0.0) for prong in prongs], atol=1e-3)  # on the plug's axis
        socket = parts(env, env.socket.uid)
        assert aabb_mm(env, env.socket.uid)[0][2] == pytest.approx(0.0, abs=0.05)  # stands on the table
        for wx, wy, cx, _ in prongs:
            assert -surface_under(socket, cx, 0.0, below=-0.01) == pytest.approx(depth, abs=1e-3)  # blind hole
            hole = gap(socket, 0, (cx, 0.0, -1.0)), gap(socket, 1, (cx, 0.0, -1.0))
            assert hole[0] - wx == pytest.approx(hole[1] - wy, abs=1e-3)  # one clearance on both axes
            fits.append(hole[0] - wx)
    spans(fits, *FIT_MM[name])


def test_a_grounded_plug_leads_with_its_pin_and_its_blades_slots_are_wider_than_the_pins_hole(env_factory):  # noqa: F811
    """task.ground_pin: a 6 mm square pin on the axis reaches 3 mm below the blades (13 mm
    long now, their tops where they were), into a hole of the clearance; the blades' slots have
    0.6 mm more, so that the pin in its hole brings them in."""
    env = env_factory("power_plug_insertion", ground_pin=True, clearance_mm=0.6)
    env.reset(0)
    plug = sorted((s for s in parts(env, env.scene.held.uid) if s.bottom < 10.0), key=lambda s: s.centre[0])
    found = [(s.size[0], s.size[1], s.centre[0], s.bottom, s.top) for s in plug]
    expected = [(1.5, 6.0, -6.35, 3.0, 16.0), (6.0, 6.0, 0.0, 0.0, 16.0), (1.5, 6.0, 6.35, 3.0, 16.0)]
    np.testing.assert_allclose(found, expected, atol=1e-3)
    socket = parts(env, env.socket.uid)
    for (wx, wy, cx, _, _), fit in zip(expected, (1.2, 0.6, 1.2)):
        assert gap(socket, 0, (cx, 0.0, -1.0)) - wx == pytest.approx(fit, abs=1e-3)
        assert gap(socket, 1, (cx, 0.0, -1.0)) - wy == pytest.approx(fit, abs=1e-3)


# task -> the whole plug (x, y, z) and its mass, mm and g; the socket block (x, y, z), mm
PLUG_AND_SOCKET = {
    "peg_insertion": ((12.0, 12.0, 55.0), 50.0, (60.0, 60.0, 25.0 + 10.0)),
    "usb_insertion": ((16.0, 8.0, 14.0 + 30.0), 50.0, (50.0, 40.0, 12.0 + 10.0)),
    "power_plug_insertion": ((34.0, 18.0, 16.0 + 24.0), 80.0, (60.0, 50.0, 16.0 + 10.0)),
    "peg_reorientation": ((12.0, 12.0, 60.0), 50.0, (50.0, 50.0, 15.0 + 5.0)),
}


@pytest.mark.parametrize("name", sorted(PLUG_AND_SOCKET))
def test_the_whole_plug_and_its_socket_block_have_the_documented_sizes_and_mass(env_factory, name):  # noqa: F811
    """Beyond the prongs: the housing above them, the plug's mass and the socket block (its
    holes' depth over a floor that spans the whole block), from the task modules' docstrings."""
    plug_mm, plug_g, socket_mm = PLUG_AND_SOCKET[name]
    env = env_factory(name)
    env.reset(0)
    np.testing.assert_allclose(extent(parts(env, env.scene.held.uid)), plug_mm, atol=1e-3)
    assert p.getDynamicsInfo(env.scene.held.uid, -1, physicsClientId=env.client)[0] * 1000.0 == pytest.approx(plug_g)
    socket = parts(env, env.socket.uid)
    np.testing.assert_allclose(extent(socket), socket_mm, atol=1e-3)
    bottom, (hx, hy) = min(s.bottom for s in socket), np.asarray(socket_mm[:2]) / 2 - 0.5
    for x, y in ((hx, hy), (-hx, hy), (hx, -hy), (-hx, -hy)):  # each corner stands on the floor
        assert any(s.covers(x, y) and s.bottom == pytest.approx(bottom) for s in socket), (x, y)


def symmetry_deg(shapes: list[Part]) -> float:
    """The smallest turn about the body's z axis (90, 180 or 360 deg) that maps the union of
    its boxes onto itself, tested on a 0.5 mm grid at every box's mid-height (boxes only:
    the plugs are made of boxes)."""
    grid = np.stack(np.meshgrid(*[np.arange(-30.0, 30.0, 0.5) + 0.13] * 2), -1).reshape(-1, 2)

    def inside(points: np.ndarray, z: float) -> np.ndarray:
        level = [s for s in shapes if s.bottom <= z <= s.top and not s.round]
        return np.any([np.all(np.abs(points - s.centre[:2]) < s.size[:2] / 2, axis=1) for s in level], axis=0)

    for degrees in (90.0, 180.0):
        c, s_ = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
        turned = grid @ np.array([[c, s_], [-s_, c]])
        if all(np.array_equal(inside(grid, part.centre[2]), inside(turned, part.centre[2])) for part in shapes):
            return degrees
    return 360.0


@pytest.mark.parametrize("name", [*sorted(PRONGS), "gear_assembly"])
def test_the_plug_turn_the_expert_aims_for_is_the_plugs_own_symmetry(env_factory, name):  # noqa: F811
    """The expert turns a plug to the socket's yaw modulo yaw_period_deg: that must be the turn
    that maps the plug's shape onto itself (square peg 90, USB and the two-blade plug 180)."""
    env = env_factory(name)
    env.reset(0)
    assert symmetry_deg(parts(env, env.scene.held.uid)) == env.yaw_period_deg


def test_the_usb_tongue_sits_under_a_16_by_8_by_30_mm_housing_held_across_its_8_mm(env_factory):  # noqa: F811
    env = env_factory("usb_insertion")
    env.reset(0)
    housing = [s for s in parts(env, env.scene.held.uid) if s.bottom >= 14.0 - 1e-3]
    assert [tuple(s.size) for s in housing] == [pytest.approx((16.0, 8.0, 30.0), abs=1e-3)]
    assert housing[0].bottom == pytest.approx(14.0, abs=1e-3)  # on top of the 14 mm tongue
    assert env.scene.grip_width * MM == pytest.approx(8.0, abs=1e-3)


def test_the_gear_is_a_30_mm_square_ring_for_a_10_mm_shaft_standing_25_mm_on_its_base(env_factory):  # noqa: F811
    env = env_factory("gear_assembly")
    fits = []
    for seed in SEEDS:
        env.reset(seed)
        ring, stand = parts(env, env.scene.held.uid), parts(env, env.socket.uid)
        np.testing.assert_allclose(extent(ring), (30.0, 30.0, 10.0), atol=1e-3)
        shaft = [s for s in stand if s.covers(0.0, 0.0) and s.top == pytest.approx(0.0, abs=1e-3)]
        assert [tuple(s.size[:2]) for s in shaft] == [pytest.approx((10.0, 10.0), abs=1e-3)]
        assert -surface_under(stand, 8.0, 0.0) == pytest.approx(25.0, abs=1e-3)  # the base's top
        assert aabb_mm(env, env.socket.uid)[0][2] == pytest.approx(0.0, abs=0.05)
        bore = gap(ring, 0, (0.0, 0.0, 5.0)), gap(ring, 1, (0.0, 0.0, 5.0))
        assert bore[0] == pytest.approx(bore[1], abs=1e-3)
        fits.append(bore[0] - 10.0)
    spans(fits, *FIT_MM["gear_assembly"])
    np.testing.assert_allclose(extent(stand), (60.0, 60.0, 25.0 + 10.0), atol=1e-3)  # the base, 10 mm high
    assert p.getDynamicsInfo(env.scene.held.uid, -1, physicsClientId=env.client)[0] == pytest.approx(0.06)


def test_the_bulb_rests_on_a_mouth_narrower_than_its_e26_base(env_factory):  # noqa: F811
    env = env_factory("bulb_screw")
    env.reset(0)
    bulb, socket = parts(env, env.scene.held.uid), parts(env, env.socket.uid)
    spheres = [s for s in bulb if np.ptp(s.size) < 1e-6 and s.size[0] > 40]
    assert [s.size[0] for s in spheres] == [pytest.approx(48.0, abs=1e-3)]  # the glass
    base = next(s for s in bulb if s.bottom == pytest.approx(0.0, abs=1e-3))
    assert tuple(base.size) == pytest.approx((26.0, 26.0, 22.0), abs=1e-3)
    assert spheres[0].centre[2] - base.top == pytest.approx(20.0, abs=1e-3)
    mouth = gap(socket, 0, (0.0, 0.0, -1.0))
    assert mouth == pytest.approx(23.0, abs=1e-3) and mouth < base.size[0]
    assert -surface_under(socket, 0.0, 0.0) == pytest.approx(20.0, abs=1e-3)  # the mouth's floor
    assert surface_under(socket, 21.0, 21.0, below=-20.0) == pytest.approx(-20.0, abs=1e-3)  # a floor under it all
    np.testing.assert_allclose(extent(socket), (44.0, 44.0, 26.0), atol=1e-3)
    assert env.thread.max_turn * env.pitch / (2 * np.pi) * MM == pytest.approx(20.0 - 2.0)
    assert p.getDynamicsInfo(env.scene.held.uid, -1, physicsClientId=env.client)[0] == pytest.approx(0.05)
    assert aabb_mm(env, env.socket.uid)[0][2] == pytest.approx(0.0, abs=0.05)
    spinning = 7  # getDynamicsInfo: the torsional friction of the glass on the pads (pybullet multiplies both)
    assert p.getDynamicsInfo(env.scene.held.uid, -1, physicsClientId=env.client)[spinning] == pytest.approx(0.1)


def test_the_nut_bore_is_narrower_than_the_m16_bolt_that_stands_40_mm_on_its_base(env_factory):  # noqa: F811
    env = env_factory("nut_bolt_threading")
    env.reset(0)
    nut, bolt = parts(env, env.scene.held.uid), parts(env, env.socket.uid)
    np.testing.assert_allclose(extent(nut), (24.0, 24.0, 13.0), atol=1e-3)
    bore = gap(nut, 0, (0.0, 0.0, 6.5)), gap(nut, 1, (0.0, 0.0, 6.5))
    assert bore == pytest.approx((14.0, 14.0), abs=1e-3)
    rod = next(s for s in bolt if s.round)
    assert (rod.size[0], rod.top, -surface_under(bolt, 12.0, 0.0)) == pytest.approx((16.0, 0.0, 40.0), abs=1e-3)
    assert aabb_mm(env, env.socket.uid)[0][2] == pytest.approx(0.0, abs=0.05)
    np.testing.assert_allclose(extent(bolt), (60.0, 60.0, 40.0 + 10.0), atol=1e-3)  # the base, 10 mm high
    assert env.thread.max_turn * env.pitch / (2 * np.pi) * MM == pytest.approx(40.0 - 13.0)
    assert p.getDynamicsInfo(env.scene.held.uid, -1, physicsClientId=env.client)[0] == pytest.approx(0.05)


# task -> where its docstring says the part is held: the grip's height above the part's tip (its frame), mm
GRIP_MM = {
    "peg_insertion": 55.0 - 10.0,
    "peg_reorientation": 45.0,
    "gear_assembly": 10.0 / 2,
    "nut_bolt_threading": 13.0 / 2,
    "bulb_screw": 22.0 + 20.0,
}


@pytest.mark.parametrize("name", sorted(GRIP_MM))
def test_each_part_is_held_where_its_task_says(env_factory, name):  # noqa: F811
    """At reset, once the grasp has settled, the EE (the grip centre) sits on the part's axis
    at the documented height in the part's frame."""
    env = env_factory(name)
    for seed in (0, 5):
        env.reset(seed)
        tip, rot = env.held_pose()
        grip = (env.robot.ee_pose()[0] - tip) @ rot * MM
        np.testing.assert_allclose(grip, (0.0, 0.0, GRIP_MM[name]), atol=0.5)


@pytest.mark.parametrize("name, tolerance", [("bulb_screw", (0.7, 1.1)), ("nut_bolt_threading", (0.5, 0.7))])
def test_threads_engage_within_the_documented_distance_of_the_axis(env_factory, name, tolerance):  # noqa: F811
    env = env_factory(name)
    found = []
    for seed in SEEDS:
        env.reset(seed)
        found.append(env.thread.tolerance * MM)
    spans(found, *tolerance)


@pytest.mark.parametrize("name", ["peg_insertion", "power_plug_insertion", "gear_assembly", "bulb_screw"])
def test_the_held_part_starts_35_to_45_mm_above_its_target(env_factory, name):  # noqa: F811
    env = env_factory(name)
    lifts = []
    for seed in SEEDS:
        env.reset(seed)
        lifts.append(env.held_pose()[0][2] * MM - socket_top(env))
    spans(lifts, 35.0, 45.0, slack=0.5)  # the grasp settles at reset


@pytest.mark.parametrize("name", ["peg_insertion", "gear_assembly", "nut_bolt_threading"])
def test_the_socket_lies_20_mm_about_the_work_point_and_the_part_starts_15_mm_about_it(env_factory, name):  # noqa: F811
    """insertion.py's draws per seed: the socket within +-20 mm (x, y) of the work point, the
    held part's tip within +-15 mm of over the socket's centre; both reach their range's ends."""
    env = env_factory(name)
    socket, start = [], []
    for seed in SEEDS:
        env.reset(seed)
        centre = env.socket_position()[:2]
        socket.append((centre - WORK_POINT) * MM)
        start.append((env.held_pose()[0][:2] - centre) * MM)
    for axis in (0, 1):
        spans([s[axis] for s in socket], -20.0, 20.0)
        spans([s[axis] for s in start], -15.0, 15.0, slack=0.5)  # the grasp settles at reset


def test_peg_reorientation_starts_tilted_towards_a_wall_70_mm_beyond_the_holder(env_factory):  # noqa: F811
    env = env_factory("peg_reorientation")
    tilts, heights = [], []
    for seed in SEEDS:
        env.reset(seed)
        holder = body_pose(env.client, env.socket.uid)[0] * MM
        wall = aabb_mm(env, env.wall.uid)
        assert wall[1] - wall[0] == pytest.approx((30.0, 80.0, 35.0), abs=0.05)
        assert wall[0][0] - holder[0] == pytest.approx(70.0, abs=0.05)  # its face, from the holder's centre
        assert (wall[0][2], (wall[0][1] + wall[1][1]) / 2) == pytest.approx((0.0, holder[1]), abs=0.05)
        tip, rot = env.held_pose()
        tilts.append(float(np.degrees(np.arccos(rot[2, 2]))))
        assert rot[0, 2] < 0  # the axis leans away from the wall: its lower end, the tip, is nearest it
        heights.append(tip[2] * MM)
        assert wall[0][0] - tip[0] * MM == pytest.approx(20.0, abs=8.0 + 1.0)  # 20 mm short of the face
    spans(tilts, 40.0, 60.0, slack=1.0)
    spans(heights, 55.0, 65.0, slack=0.5)


TABLE, STONE, BLUE = (0.35, 0.3, 0.25), (0.75, 0.72, 0.65), (0.2, 0.4, 0.8)
APPEARANCE = {  # RGB of every body but the robot, in the order the scene makes them (the table first)
    "peg_insertion": [TABLE, STONE, BLUE],  # table, socket block, peg
    "usb_insertion": [TABLE, STONE, BLUE],
    "power_plug_insertion": [TABLE, STONE, BLUE],
    "gear_assembly": [TABLE, STONE, BLUE],  # table, shaft on its base, gear
    "nut_bolt_threading": [TABLE, (0.7, 0.7, 0.72), BLUE],  # table, steel bolt, nut
    "bulb_screw": [TABLE, (0.3, 0.3, 0.32), (0.95, 0.93, 0.8)],  # table, dark lamp socket, pale bulb
    "peg_reorientation": [TABLE, STONE, BLUE, (0.55, 0.5, 0.45)],  # table, holder, peg, wall
    "object_search": [TABLE, (0.45, 0.5, 0.55), (0.8, 0.3, 0.2), BLUE],  # table, grey cover, red block, probe
    "ball_sorting": [TABLE, (0.45, 0.5, 0.55), STONE, STONE, (0.85, 0.45, 0.15)],  # table, stand, bins, ball
}


@pytest.mark.parametrize("name", sorted(APPEARANCE))
def test_each_scene_looks_as_listed(env_factory, name):  # noqa: F811
    """What the wrist camera sees: each body's colour (its shapes all one colour). A colour is part
    of every demonstration's images: changing one is a DEMO_FORMAT bump (wam/sim/demos.py), or
    cached stores would mix two looks of one task; update this table with it. Alpha is not
    listed: pybullet's TinyRenderer draws every body opaque."""
    env = env_factory(name)
    env.reset(0)
    seen = []
    for i in range(p.getNumBodies(physicsClientId=env.client)):
        uid = p.getBodyUniqueId(i, physicsClientId=env.client)
        if uid != env.robot.uid:
            colours = {tuple(np.round(v[7][:3], 4)) for v in p.getVisualShapeData(uid, physicsClientId=env.client)}
            seen.append(colours)
    assert seen == [{c} for c in APPEARANCE[name]]


# task -> the held part's width across the pads (y) at the grip height, mm: a ring is held from outside
GRIP_WIDTHS = {
    "bulb_screw": 48.0,
    "gear_assembly": 30.0,
    "nut_bolt_threading": 24.0,
    "peg_insertion": 12.0,
    "peg_reorientation": 12.0,
    "power_plug_insertion": 18.0,
    "usb_insertion": 8.0,
}


@pytest.mark.parametrize("name", sorted(GRIP_WIDTHS))
def test_the_pads_close_on_the_held_parts_outer_width_at_the_grip_height(env_factory, name):  # noqa: F811
    env = env_factory(name)
    env.reset(0)
    height = env.scene.grip[2] * MM
    cut = [s for s in parts(env, env.scene.held.uid) if abs(s.centre[2] - height) <= s.size[2] / 2]
    outer = 2 * max(abs(s.centre[1]) + s.size[1] / 2 for s in cut)
    assert outer == pytest.approx(GRIP_WIDTHS[name], abs=1e-3)
    assert env.scene.grip_width * MM == pytest.approx(outer, abs=1e-3)
