"""Ball sorting: the two classes look identical to the camera and are told apart by touch;
a ball in the other class's bin ends the episode as a failure."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from wam.sim import make_expert
from wam.sim.bodies import body_pose, world_sdf
from wam.sim.robot import FINGERS
from wam.sim.tasks.ball_sorting import BALL_R, BallSorting

from .simtools import env_factory, push_to_the_workspace_edge  # noqa: F401  (fixture)
from .test_task_geometry import MM, extent, gap, parts, surface_under

HARD, SOFT = 0, 1


@pytest.fixture
def sorting_env(env_factory, monkeypatch):
    """reset(seed, ball_class) -> a ball_sorting env at that seed with the class forced."""
    env = env_factory("ball_sorting")

    def reset(seed: int, ball_class: int):
        monkeypatch.setattr(BallSorting, "_draw_class", staticmethod(lambda rng: ball_class))
        return env.reset(seed)

    return env, reset


def _loaded_taxels(obs) -> int:
    """Taxels of both pads that carry normal force: the footprint of the grasp."""
    return int(sum((obs[pad][0] > 1e-4).sum() for pad in ("tactile_left", "tactile_right")))


def test_the_classes_render_identically_and_feel_different(env_factory, sorting_env):
    hard_env, reset_hard = sorting_env
    soft_env = env_factory("ball_sorting")
    for seed in (3, 4):
        obs_hard = reset_hard(seed, HARD)
        BallSorting._draw_class = staticmethod(lambda rng: SOFT)  # restored by monkeypatch
        obs_soft = soft_env.reset(seed)
        assert (hard_env.ball_class, soft_env.ball_class) == (HARD, SOFT)
        expert, felt = make_expert(hard_env), []
        for _ in range(hard_env.time_limit):  # the hard ball's episode, replayed on the soft ball
            action = expert.act(obs_hard)
            (obs_hard, info), (obs_soft, _) = hard_env.step(action), soft_env.step(action)
            np.testing.assert_array_equal(obs_hard["image"], obs_soft["image"])
            np.testing.assert_array_equal(obs_hard["proprio"], obs_soft["proprio"])
            felt.append((_loaded_taxels(obs_hard), _loaded_taxels(obs_soft)))
            if info["done"]:
                break
        assert info["success"]
        grasped = [f for f in felt if f[0] > 0]
        assert grasped and all(soft > hard + 20 for hard, soft in grasped)  # the soft ball's patch is wider


def test_touch_tells_the_class_on_every_seed(sorting_env):
    env, reset = sorting_env
    footprints = {HARD: [], SOFT: []}
    for seed in range(6):
        for ball_class in (HARD, SOFT):
            reset(seed, ball_class)
            for _ in range(3):  # close the hand
                obs, _ = env.step(np.zeros(7))
            footprints[ball_class].append(_loaded_taxels(obs))
    assert max(footprints[HARD]) < min(footprints[SOFT]), footprints  # one threshold separates them


class _WrongBin(BallSorting):
    """The env as an expert sees it (the same state: it shares the env's attributes), except
    that it names the other class's bin; the env itself still judges by the true one."""

    def __init__(self, env: BallSorting):
        self.__dict__ = env.__dict__

    def target_bin(self):
        return self.bins[1 - self.ball_class]


def test_the_other_bin_is_a_failure(sorting_env):
    env, reset = sorting_env
    obs = reset(5, HARD)
    expert = make_expert(_WrongBin(env))
    for _ in range(env.time_limit):
        obs, info = env.step(expert.act(obs))
        if info["done"]:
            break
    assert not info["success"] and "other class's bin" in info["failure"]
    assert info["step"] < env.time_limit


def _roll_in_target_bin(env, speed: float) -> None:
    """Put the ball on the target bin's floor, rolling along x at `speed` m/s (no slip)."""
    ball, floor = env.scene.held.uid, env.bin_drop_point(env.target_bin())
    p.resetBasePositionAndOrientation(
        ball, floor + np.array([-0.015, 0.0, BALL_R]), (0, 0, 0, 1), physicsClientId=env.client
    )
    p.resetBaseVelocity(ball, (speed, 0.0, 0.0), (0.0, speed / BALL_R, 0.0), physicsClientId=env.client)


def test_a_ball_still_rolling_in_its_bin_is_not_yet_sorted(sorting_env):
    """Success asks the released ball to rest in its bin: one rolling across the floor at a few
    cm/s may still bounce out, so it does not count until it has settled."""
    env, reset = sorting_env
    reset(2, HARD)
    _roll_in_target_bin(env, 0.08)
    _, info = env.step(np.zeros(7))
    speed = np.linalg.norm(p.getBaseVelocity(env.scene.held.uid, physicsClientId=env.client)[0])
    assert 0.05 < speed < 0.1, speed  # still rolling after the step: the case this test is about
    assert not info["success"]
    for _ in range(20):
        _, info = env.step(np.zeros(7))
        if info["success"]:
            break
    assert info["success"]  # the same ball, once it has settled in the bin


def test_the_scene_is_the_one_the_task_documents(sorting_env):
    """Read back from pybullet's collision shapes (mm): a 40 x 40 x 30 mm stand, solid under a
    28 mm square cup 8 mm deep; two open bins, 90 x 120 mm inside, 40 mm high, 140 mm to either
    side (+-y) of the stand; a 40 mm, 60 g ball of friction 1.0 resting on the cup's rim; both
    classes drawn, the soft one's skin 3 mm, the hard one's none."""
    env, _ = sorting_env
    skins = {}
    for seed in range(8):
        env.reset(seed)
        skins[env.ball_class] = env.scene.held.skin
    assert skins == {HARD: 0.0, SOFT: 0.003}
    stand = parts(env, env.stand.uid)
    np.testing.assert_allclose(extent(stand), (40.0, 40.0, 30.0), atol=1e-6)
    for x, y in ((0.0, 0.0), (13.5, 13.5), (-13.5, -13.5), (13.5, -13.5), (-13.5, 13.5)):
        assert surface_under(stand, x, y) == pytest.approx(22.0)  # the cup's floor
    for x, y in ((17.0, 0.0), (-17.0, 0.0), (0.0, 17.0), (0.0, -17.0)):
        assert surface_under(stand, x, y) == pytest.approx(30.0)  # its rim
    origin = body_pose(env.client, env.stand.uid)[0] * MM
    for side, bin_body in zip((1.0, -1.0), env.bins):
        walls = parts(env, bin_body.uid)
        np.testing.assert_allclose(extent(walls), (100.0, 130.0, 40.0), atol=1e-6)
        assert surface_under(walls, 0.0, 0.0) == pytest.approx(5.0)  # the floor
        assert gap(walls, 0, (0.0, 0.0, 20.0)) == pytest.approx(90.0)
        assert gap(walls, 1, (0.0, 0.0, 20.0)) == pytest.approx(120.0)
        np.testing.assert_allclose(body_pose(env.client, bin_body.uid)[0] * MM - origin, (0.0, side * 140.0, 0.0))
    (ball,) = parts(env, env.scene.held.uid)
    assert ball.size[0] == pytest.approx(40.0)
    mass, friction = p.getDynamicsInfo(env.scene.held.uid, -1, physicsClientId=env.client)[:2]
    assert (mass, friction) == (pytest.approx(0.06), 1.0)
    rest = body_pose(env.client, env.scene.held.uid)[0] * MM - origin
    assert rest[2] == pytest.approx(30.0 + np.sqrt(20.0**2 - 14.0**2), abs=1.0)  # settled 0.6 mm into it


@pytest.mark.parametrize("offset_mm, inside", [((20.0, 35.0), True), ((0.0, 90.0), False), ((75.0, 0.0), False)])
def test_a_ball_at_rest_counts_only_inside_its_bin(sorting_env, offset_mm, inside):
    """Put the ball down on the floor of its bin (clear of its inner walls, 45 and 60 mm from
    its centre), or on the ground just outside it (90 mm from its centre across y, 75 mm across
    x: the ball's 20 mm radius clear of the outer walls at 65 and 50 mm, so it rests where it is
    put); once it has settled it is sorted only in the bin."""
    env, reset = sorting_env
    reset(2, HARD)
    floor = env.bin_drop_point(env.target_bin())
    spot = floor + np.array([*offset_mm, 0.0]) / MM
    spot[2] = (floor[2] if inside else 0.0) + BALL_R
    p.resetBasePositionAndOrientation(env.scene.held.uid, spot.tolist(), (0, 0, 0, 1), physicsClientId=env.client)
    p.resetBaseVelocity(env.scene.held.uid, (0, 0, 0), (0, 0, 0), physicsClientId=env.client)
    successes = []
    for _ in range(20):
        _, info = env.step(np.zeros(7))
        successes.append(info["success"])
        if info["success"]:
            break
    assert any(successes) == inside


def test_the_hand_starts_open_around_the_ball_at_its_centre_off_only_along_the_pads(sorting_env):
    """At reset (the ball settled in its cup) the hand's centre is at the ball's centre height,
    off by at most the start spread (3 mm) along the pads and not at all across them, and each
    finger stands half the open hand's margin (OPEN_MARGIN, 10 mm) clear of the ball."""
    env, reset = sorting_env
    offsets = []
    for seed in range(4):
        reset(seed, HARD)
        off = (env.robot.ee_pose()[0] - env.held_pose()[0]) * MM
        gaps = [
            min(
                c[8]
                for c in p.getClosestPoints(env.robot.uid, env.scene.held.uid, 0.05, f, -1, physicsClientId=env.client)
            )
            * MM
            for f in FINGERS
        ]
        assert abs(off[2]) < 1.0 and abs(off[1]) < 0.5 and abs(off[0]) <= 3.0, (seed, off)
        assert gaps == pytest.approx([5.0, 5.0], abs=1.0), (seed, gaps)  # half of the 10 mm margin each
        offsets.append(off[0])
    assert np.ptp(offsets) > 1.0  # the spread is drawn per seed


def test_the_view_targets_are_the_target_bins_floor_corners_5_mm_from_its_walls(sorting_env):
    """wam/sim/occlusion.py watches the class's bin: its floor's corners, each 5 mm from both
    inner walls it faces, and the floor's centre, all 0.5 mm above the floor."""
    env, reset = sorting_env
    for ball_class in (HARD, SOFT):
        reset(4, ball_class)
        body, points = env.view_targets()
        assert body is env.target_bin()
        floor = env.bin_drop_point(body)
        np.testing.assert_allclose(points[:, 2] - floor[2], 0.0005, atol=1e-9)
        np.testing.assert_allclose(points[4], floor + [0.0, 0.0, 0.0005], atol=1e-9)
        raised = points[:4] + [0.0, 0.0, 0.01]  # 10.5 mm above the floor: the nearest surfaces are walls
        np.testing.assert_allclose(world_sdf(env.client, body, raised), 0.005, atol=1e-6)
        walls = parts(env, body.uid)
        inner = [gap(walls, axis, (0.0, 0.0, 20.0)) / 2 for axis in (0, 1)]  # half-widths inside, mm
        reach = np.abs(points[:4, :2] - floor[:2]) * MM
        np.testing.assert_allclose(reach, np.tile(np.subtract(inner, 5.0), (4, 1)), atol=1e-6)


def _drive(env, goal: np.ndarray, opening: float, steps: int) -> dict:
    """Move the EE toward goal (world, m) at most max_delta_m per step, the gripper at `opening`."""
    info = {}
    for _ in range(steps):
        delta = np.clip(goal - env.robot.ee_pose()[0], -env.config.max_delta_m, env.config.max_delta_m)
        _, info = env.step(np.r_[delta, 0.0, 0.0, 0.0, opening])
    return info


def test_a_ball_a_finger_still_presses_against_the_bin_wall_is_not_yet_sorted(sorting_env):
    """Success asks that the ball touch neither finger: one pinned against the inner wall by a
    single finger rests in its bin but is not sorted; once the hand has moved off, it is."""
    env, reset = sorting_env
    reset(2, HARD)
    floor, ball, closed = env.bin_drop_point(env.target_bin()), env.scene.held.uid, 0.02
    _drive(env, env.robot.ee_pose()[0] + [0.0, 0.0, 0.06], closed, 10)
    _drive(env, floor + [0.0, -0.01, BALL_R + 0.06], closed, 40)
    _drive(env, floor + [0.0, -0.01, BALL_R], closed, 20)  # the pads at the ball's height, 50 mm from it
    against_wall = floor + [0.0, 0.06 - BALL_R, BALL_R]  # the +y inner wall is 60 mm from the floor's centre
    p.resetBasePositionAndOrientation(ball, against_wall.tolist(), (0, 0, 0, 1), physicsClientId=env.client)
    pinned = []
    for _ in range(40):
        _, info = env.step(np.r_[0.0, 0.001, 0.0, 0.0, 0.0, 0.0, closed])  # 1 mm/step towards the wall
        touching = [bool(p.getContactPoints(env.robot.uid, ball, f, -1, physicsClientId=env.client)) for f in FINGERS]
        speed = np.linalg.norm(p.getBaseVelocity(ball, physicsClientId=env.client)[0])
        if sum(touching) == 1 and speed < 0.05:
            pinned.append(info["success"])
        if len(pinned) == 5:
            break
    assert pinned == [False] * 5, pinned
    info = _drive(env, env.robot.ee_pose()[0] + [0.0, -0.03, 0.06], closed, 10)
    assert info["success"]


@pytest.mark.parametrize(("axis", "sign", "reach_mm"), [(0, 1, 80.0), (0, -1, 80.0), (1, 1, 200.0), (1, -1, 200.0)])
def test_the_hand_reaches_over_both_bins_and_no_further(sorting_env, axis, sign, reach_mm):
    """The EE target is kept within 80 mm of the stand along x and 200 mm along y (both bins,
    140 mm to either side and 120 mm long, lie inside), and between the table and 300 mm above it."""
    env, reset = sorting_env
    reset(2, HARD)
    stand = body_pose(env.client, env.stand.uid)[0]
    push_to_the_workspace_edge(env, axis, sign, reach_mm)
    assert sign * (env.target[axis] - stand[axis]) * MM == pytest.approx(reach_mm)
