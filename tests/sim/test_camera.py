"""The wrist camera and what it can see (wam/sim/camera.py, wam/sim/occlusion.py), on real
pybullet: the camera rides on the hand and looks past the fingertips at the work point, a
body between the eye and the target hides the target, and "near contact" means near it."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from wam.sim.bodies import body_pose, world_sdf
from wam.sim.camera import LOOK_AT, WristCamera
from wam.sim.occlusion import near_contact, occluded, visible_fraction
from wam.sim.robot import HAND
from wam.sim.signals import MIN_IMAGE_PX
from wam.sim.tasks import TASKS
from wam.sim.tasks.threading import ThreadTask

from .simtools import env_factory, move_tip  # noqa: F401  (fixture)


def test_the_camera_rides_on_the_hand_and_looks_past_the_held_tip(env_factory):
    """Hand frame: z is the approach direction. The eye sits ahead of the hand's origin, on
    the side away from the fingers' opening axis, and looks at a point beyond the held
    object's tip; when the hand moves, the eye moves with it."""
    env = env_factory("peg_insertion")
    env.reset(0)
    eye, target, _ = env.camera.pose()
    origin, rot = env.robot.link_frame(HAND)
    tip = env.held_pose()[0]
    eye_in_hand, target_in_hand, tip_in_hand = ((x - origin) @ rot for x in (eye, target, tip))
    assert 0.0 < eye_in_hand[2] < tip_in_hand[2] < target_in_hand[2]
    assert eye_in_hand[0] > 0.03 and abs(eye_in_hand[1]) < 1e-6
    assert eye[2] > tip[2] > target[2]  # the hand points down: the camera looks down past the tip
    move_tip(env, tip + np.array([0.02, 0.0, 0.0]), steps=10)
    moved_eye = env.camera.pose()[0]
    assert moved_eye[0] - eye[0] == pytest.approx(env.held_pose()[0][0] - tip[0], abs=2e-3)


def _marker_pixels(env, camera: WristCamera, point: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns of the pixels that a 1 cm magenta sphere (visual only) at `point`
    (world, m) changes in camera's image."""
    before = camera.render().astype(int)
    shape = p.createVisualShape(p.GEOM_SPHERE, radius=0.005, rgbaColor=[1, 0, 1, 1], physicsClientId=env.client)
    marker = p.createMultiBody(0, -1, shape, basePosition=point.tolist(), physicsClientId=env.client)
    after = camera.render().astype(int)
    p.removeBody(marker, physicsClientId=env.client)
    return np.nonzero(np.abs(after - before).sum(axis=0) > 30)


def test_the_image_is_centred_on_the_look_at_point_with_the_hand_s_x_axis_up(env_factory):
    """A marker at LOOK_AT (on the hand's approach axis) is imaged round at the image centre;
    one 2 cm along the hand's x axis from it lies straight above the centre."""
    env = env_factory("peg_insertion")
    env.reset(0)
    camera = WristCamera(env.robot, 128)
    origin, rot = env.robot.link_frame(HAND)
    centre = (128 - 1) / 2
    rows, cols = _marker_pixels(env, camera, origin + rot @ np.array([0.0, 0.0, LOOK_AT[2]]))
    assert abs(rows.mean() - centre) < 1.0 and abs(cols.mean() - centre) < 1.0, (rows.mean(), cols.mean())
    assert abs(np.ptp(rows) - np.ptp(cols)) <= 1 and np.ptp(rows) >= 6  # round: square pixels
    rows, cols = _marker_pixels(env, camera, origin + rot @ np.array([0.02, 0.0, LOOK_AT[2]]))
    assert rows.mean() < centre - 5 and abs(cols.mean() - centre) < 1.0, (rows.mean(), cols.mean())


def test_the_camera_sees_the_target_from_above_and_a_body_in_between_hides_it(env_factory):
    env = env_factory("peg_insertion")
    env.reset(0)
    assert visible_fraction(env) >= 0.8 and not occluded(env)  # at most the held peg hides a point
    assert not near_contact(env)  # the peg starts centimetres above the socket
    eye = env.camera.pose()[0]
    _, points = env.view_targets()
    midway = (eye + points.mean(axis=0)) / 2
    shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=[0.05, 0.05, 0.002], physicsClientId=env.client)
    p.createMultiBody(0, shape, basePosition=midway.tolist(), physicsClientId=env.client)
    assert visible_fraction(env) == 0.0 and occluded(env)


def test_near_contact_once_the_held_object_is_within_a_centimetre_of_the_target(env_factory):
    env = env_factory("peg_insertion")
    env.reset(0)
    mouth = env.view_targets()[1][-1]  # the hole's centre, 1 mm below the socket top
    move_tip(env, mouth + np.array([0.0, 0.0, 0.02]), steps=20)
    assert not near_contact(env)
    move_tip(env, mouth + np.array([0.0, 0.0, 0.006]), steps=20)
    assert near_contact(env)


def test_the_camera_renders_no_shadows(env_factory):
    """In object search the TinyRenderer's shadows would darken some pixels by up to 6 grey
    levels (measured at seed 3); the images are the shadow-less render of the same view."""
    env = env_factory("object_search")
    env.reset(3)
    eye, target, up = env.camera.pose()
    view = p.computeViewMatrix(eye.tolist(), target.tolist(), up.tolist())

    def rendered(shadow: int) -> np.ndarray:
        size = env.camera.size
        _, _, rgba, _, _ = p.getCameraImage(
            size, size, view, env.camera._proj, renderer=p.ER_TINY_RENDERER, shadow=shadow, physicsClientId=env.client
        )
        return np.asarray(rgba, np.uint8).reshape(size, size, 4)[:, :, :3].transpose(2, 0, 1)

    image = env.camera.render()
    assert np.array_equal(image, rendered(0)) and not np.array_equal(image, rendered(1))


@pytest.mark.parametrize("size, ok", [(MIN_IMAGE_PX - 1, False), (MIN_IMAGE_PX, True)])
def test_the_smallest_image_is_min_image_px(env_factory, size, ok):
    env = env_factory("peg_insertion")
    env.reset(0)
    if ok:
        assert WristCamera(env.robot, size).render().shape == (3, size, size)
    else:
        with pytest.raises(ValueError, match=f">= {MIN_IMAGE_PX} px"):
            WristCamera(env.robot, size)


def test_a_point_on_the_target_s_own_surface_is_seen_one_behind_it_is_not():
    """visible_fraction on a bare pybullet scene: a 2 cm slab as the target, the eye 30 cm
    above. Rays to points 0.5 mm under its top face end on the target within 1 mm of them:
    seen; a ray to a point 1.5 mm under it ends on the top face 1.5 mm short, and one to a point
    on its bottom face 2 cm short: hidden by the target itself. Half the points seen is not yet
    occluded (that is fewer than half)."""
    from types import SimpleNamespace

    client = p.connect(p.DIRECT)
    try:
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=[0.05, 0.05, 0.01], physicsClientId=client)
        slab = SimpleNamespace(uid=p.createMultiBody(0, shape, basePosition=[0, 0, 0.01], physicsClientId=client))
        eye = np.array([0.0, 0.0, 0.3])
        points = np.array([[0.02, 0.0, 0.0195], [-0.02, 0.01, 0.0195], [0.0, -0.02, 0.0185], [0.0, 0.0, 0.0]])
        env = SimpleNamespace(
            client=client,
            camera=SimpleNamespace(pose=lambda: (eye, None, None)),
            view_targets=lambda: (slab, points),
        )
        assert visible_fraction(env) == pytest.approx(2 / 4)
        assert not occluded(env)
    finally:
        p.disconnect(client)


HOLE_MOUTHS = ("peg_insertion", "usb_insertion", "power_plug_insertion", "peg_reorientation")


@pytest.mark.parametrize("name", sorted(TASKS))
def test_each_tasks_view_targets_are_its_documented_feature_points(env_factory, name):
    """wam/sim/occlusion.py's feature points, per target feature: four corners of a level
    rectangle and its centre, in the target body's frame. Each corner lies 0.5 mm off the
    body's surface (inset from a hole's walls, or above a top face or a bin's floor) and, but
    for a bin's floor (5 mm: tests/sim/test_ball_sorting.py), 0.5 mm in from the hole's walls
    or the face's edges, except a thread start: 4 mm from the socket's axis in x and y, 0.5 mm
    above the socket's top (the lamp socket's thread start lies in its mouth)."""
    env = env_factory(name)
    env.reset(3)
    body, points = env.view_targets()
    origin, rot = body_pose(env.client, body.uid)
    features = ((points - origin) @ rot).reshape(-1, 5, 3)
    for feature in features:
        corners, centre = feature[:4], feature[4]
        np.testing.assert_allclose(corners.mean(axis=0), centre, atol=1e-9)
        np.testing.assert_allclose(feature[:, 2], centre[2], atol=1e-9)  # level
        offsets = corners[:, :2] - centre[:2]
        np.testing.assert_allclose(np.abs(offsets), np.tile(np.abs(offsets[0]), (4, 1)), atol=1e-9)
        assert sorted(map(tuple, np.sign(offsets))) == [(-1, -1), (-1, 1), (1, -1), (1, 1)]
    corners = points.reshape(-1, 5, 3)[:, :4].reshape(-1, 3)  # world m
    if name in HOLE_MOUTHS:  # a hole's mouth: 1 mm below the socket's top face
        np.testing.assert_allclose(features[:, :, 2], -0.001, atol=1e-9)
    if isinstance(env, ThreadTask):
        (feature,) = features
        np.testing.assert_allclose(np.abs(feature[:4, :2]), np.full((4, 2), 0.004), atol=1e-9)
        np.testing.assert_allclose(feature[4, :2], 0.0, atol=1e-9)  # on the socket's axis
        top = p.getAABB(body.uid, physicsClientId=env.client)[1][2]
        np.testing.assert_allclose(corners[:, 2] - top, 0.0005, atol=1e-6)
    else:
        np.testing.assert_allclose(world_sdf(env.client, body, corners), 0.0005, atol=1e-6)
        if name != "ball_sorting":  # 2 mm lower, still 0.5 mm from a wall or inside a face's edges
            lowered = corners - [0.0, 0.0, 0.002]
            np.testing.assert_allclose(np.abs(world_sdf(env.client, body, lowered)), 0.0005, atol=2e-6)
            # ... and 0.5 mm from each of the two: moved 0.5 mm out along x or y it is on one
            signs = np.sign(features[:, :4, :2] - features[:, 4:, :2]).reshape(-1, 2)
            for axis in (0, 1):
                out = np.zeros((len(signs), 3))
                out[:, axis] = 0.0005 * signs[:, axis]
                np.testing.assert_allclose(world_sdf(env.client, body, lowered + out @ rot.T), 0.0, atol=2e-6)
