"""Bodies: the signed distance field and the plate-with-holes tiling (pure numpy)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from wam.sim.bodies import Body, Box, Cylinder, Sphere, plate_with_holes, shapes_sdf, tray, walls


def test_box_sdf_outside_inside_and_union():
    box = Box((0.01, 0.02, 0.03), (0.1, 0.0, 0.0))
    points = np.array([[0.1, 0.0, 0.0], [0.13, 0.0, 0.0], [0.1, 0.0, 0.04], [0.12, 0.03, 0.0]])
    np.testing.assert_allclose(shapes_sdf(points, [box]), [-0.01, 0.02, 0.01, np.hypot(0.01, 0.01)], atol=1e-12)
    other = Box((0.01, 0.01, 0.01), (0.15, 0.0, 0.0))
    np.testing.assert_allclose(shapes_sdf(points[1:2], [box, other]), [0.01], atol=1e-12)  # nearer box wins


def test_shapes_are_centred_on_the_body_origin_unless_placed():
    origin = np.zeros((1, 3))
    np.testing.assert_allclose(Box((0.01, 0.02, 0.03)).sdf(origin), [-0.01], atol=1e-12)
    np.testing.assert_allclose(Sphere(0.01).sdf(origin), [-0.01], atol=1e-12)
    np.testing.assert_allclose(Cylinder(0.01, 0.02).sdf(origin), [-0.01], atol=1e-12)
    np.testing.assert_allclose(Cylinder(0.03, 0.02).sdf(origin), [-0.02], atol=1e-12)


@pytest.mark.parametrize(
    "value, field",
    [
        (Box((0.01, 0.01, 0.01)), "half"),
        (Sphere(0.01), "radius"),
        (Cylinder(0.01, 0.02), "radius"),
        (Body(0, (), 0.0), "skin"),
    ],
)
def test_shapes_and_bodies_are_immutable_values(value, field):
    """Shape tuples are module constants every env of a process shares (the floor, a task's
    parts): none can be changed in place, and equal values hash equal."""
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(value, field, 0.02)
    assert hash(value) == hash(dataclasses.replace(value))


def test_cylinder_sdf_inside_beside_above_and_past_the_rim():
    cylinder = Cylinder(0.01, 0.02, (0.0, 0.0, 0.1))
    points = np.array([[0.0, 0.0, 0.1], [0.03, 0.0, 0.1], [0.0, 0.0, 0.15], [0.0, 0.02, 0.13], [0.0, 0.005, 0.1]])
    expected = [-0.01, 0.02, 0.03, np.hypot(0.01, 0.01), -0.005]
    np.testing.assert_allclose(cylinder.sdf(points), expected, atol=1e-12)


@pytest.mark.parametrize(
    "holes",
    [
        [(-0.006, 0.0, 0.002, 0.006), (0.006, 0.0, 0.002, 0.006)],
        [(0.01, -0.005, 0.004, 0.008)],
        # the edges of each of the last two holes cut the first's span (in x, in y) off its centre
        [(0.0, 0.0, 0.004, 0.004), (0.002, 0.008, 0.002, 0.006), (-0.01, 0.001, 0.004, 0.004)],
    ],
    ids=["two-symmetric", "one-off-centre", "three-staggered"],
)
def test_plate_tiles_everything_but_the_holes(holes):
    boxes = plate_with_holes((0.06, 0.05), 0.01, holes, -0.01)
    area = sum(4 * b.half[0] * b.half[1] for b in boxes)
    np.testing.assert_allclose(area, 0.06 * 0.05 - sum(wx * wy for _, _, wx, wy in holes), rtol=1e-9)
    grid = np.stack(np.meshgrid(np.linspace(-0.029, 0.029, 59), np.linspace(-0.024, 0.024, 49), [-0.005]), -1).reshape(
        -1, 3
    )
    inside = shapes_sdf(grid, boxes) < 0
    in_hole = np.zeros(len(grid), bool)
    for cx, cy, wx, wy in holes:
        in_hole |= (np.abs(grid[:, 0] - cx) < wx / 2) & (np.abs(grid[:, 1] - cy) < wy / 2)
    on_edge = np.isclose(shapes_sdf(grid, boxes), 0, atol=1e-9)
    assert np.all(inside[~in_hole & ~on_edge]) and not np.any(inside[in_hole])


def _solid(points: np.ndarray, boxes) -> np.ndarray:
    """(N,) bool: points strictly inside the union (off the surfaces by more than 1e-9 m)."""
    return shapes_sdf(points, boxes) < -1e-9


def test_walls_fill_the_ring_around_the_rectangle_and_nothing_else():
    """walls((0.1, 0.06), 0.005, 0.01, 0.04): the four walls cover exactly the 5 mm ring inside
    the 100 x 60 mm outline from z 10 to 40 mm, each once (they do not overlap at the corners)."""
    boxes = walls((0.1, 0.06), 0.005, 0.01, 0.04)
    volume = sum(8 * np.prod(b.half) for b in boxes)
    np.testing.assert_allclose(volume, (0.1 * 0.06 - 0.09 * 0.05) * 0.03, rtol=1e-9)
    xs, ys = np.linspace(-0.0498, 0.0498, 250), np.linspace(-0.0298, 0.0298, 150)
    grid = np.stack(np.meshgrid(xs, ys, [0.011, 0.025, 0.039]), -1).reshape(-1, 3)
    in_ring = (np.abs(grid[:, 0]) > 0.045) | (np.abs(grid[:, 1]) > 0.025)
    off_edge = (np.abs(np.abs(grid[:, 0]) - 0.045) > 1e-6) & (np.abs(np.abs(grid[:, 1]) - 0.025) > 1e-6)
    np.testing.assert_array_equal(_solid(grid, boxes)[off_edge], in_ring[off_edge])
    outside = np.array(
        [[0.0, 0.0, 0.025], [0.051, 0.0, 0.025], [0.0, 0.031, 0.025], [0.048, 0.0, 0.009], [0.048, 0.0, 0.041]]
    )
    assert not _solid(outside, boxes).any()  # the middle, beyond the outline, under and over the walls


def test_a_tray_is_a_floor_and_walls_round_its_inner_size():
    """tray((0.08, 0.05), 0.004, 0.03): outer 88 x 58 mm, a 4 mm floor under the whole footprint,
    walls up to 30 mm, the inside open from the floor up."""
    boxes = tray((0.08, 0.05), 0.004, 0.03)
    volume = sum(8 * np.prod(b.half) for b in boxes)
    np.testing.assert_allclose(volume, 0.088 * 0.058 * 0.004 + (0.088 * 0.058 - 0.08 * 0.05) * 0.026, rtol=1e-9)
    solid = [[0.0, 0.0, 0.002], [0.0, 0.0, 0.0038], [0.043, 0.028, 0.002], [0.042, 0.0, 0.029], [0.0, -0.027, 0.015]]
    empty = [
        [0.0, 0.0, 0.0045],
        [0.0, 0.0, -0.0003],
        [0.039, 0.024, 0.02],
        [0.0, 0.0, 0.031],
        [0.045, 0.0, 0.015],
        [0.0, 0.0, -0.001],
    ]
    assert _solid(np.array(solid), boxes).all() and not _solid(np.array(empty), boxes).any()
