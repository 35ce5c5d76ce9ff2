"""Object search: the scene its docstring describes, read back from pybullet, and what success
asks of a stop next to the hidden block (touched, still, near, the block hardly moved)."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from wam.sim import make_expert
from wam.sim.bodies import body_pose, world_sdf
from wam.sim.robot import FINGERS

from .simtools import env_factory, push_to_the_workspace_edge  # noqa: F401  (fixture)
from .test_task_geometry import MM, SEEDS, extent, gap, parts, spans, surface_under


@pytest.fixture
def search_env(env_factory):  # noqa: F811
    return env_factory("object_search")


def _cover_centre(env) -> np.ndarray:
    return body_pose(env.client, env.cover.uid)[0]


def test_the_scene_is_the_one_the_task_documents(search_env):
    """In mm: a hollow 200 x 80 x 60 mm cover standing on the table, 5 mm walls, a 160 x 16 mm
    slot along x in its 5 mm top; a 12 x 12 x 16 mm, 0.3 kg block with friction 2.0 standing on
    the table under the slot at x +-50 mm, y +-3 mm; a 10 x 10 x 90 mm, 50 g probe."""
    env = search_env
    along, across = [], []
    for seed in SEEDS:
        env.reset(seed)
        centre = _cover_centre(env)
        along.append((env.block_start[0] - centre[0]) * MM)
        across.append((env.block_start[1] - centre[1]) * MM)
        assert env.block_start[2] * MM == pytest.approx(8.0)  # on the table
    spans(along, -50.0, 50.0)
    spans(across, -3.0, 3.0)
    assert _cover_centre(env)[2] == 0.0
    cover = parts(env, env.cover.uid)
    np.testing.assert_allclose(extent(cover), (200.0, 80.0, 60.0), atol=1e-6)
    assert min(s.bottom for s in cover) == pytest.approx(0.0)
    assert gap(cover, 0, (0.0, 0.0, 57.5)) == pytest.approx(160.0)  # the slot, in the top plate
    assert gap(cover, 1, (0.0, 0.0, 57.5)) == pytest.approx(16.0)
    assert gap(cover, 0, (0.0, 0.0, 30.0)) == pytest.approx(190.0)  # inside the walls
    assert gap(cover, 1, (0.0, 0.0, 30.0)) == pytest.approx(70.0)
    assert surface_under(cover, 0.0, 30.0) == pytest.approx(60.0)  # the top beside the slot
    assert min(s.bottom for s in cover if s.covers(0.0, 30.0)) == pytest.approx(55.0)  # 5 mm thick
    (block,) = parts(env, env.block.uid)
    np.testing.assert_allclose(block.size, (12.0, 12.0, 16.0), atol=1e-6)
    mass, friction = p.getDynamicsInfo(env.block.uid, -1, physicsClientId=env.client)[:2]
    assert (mass, friction) == pytest.approx((0.3, 2.0))
    probe = parts(env, env.scene.held.uid)
    np.testing.assert_allclose(extent(probe), (10.0, 10.0, 90.0), atol=1e-6)
    assert p.getDynamicsInfo(env.scene.held.uid, -1, physicsClientId=env.client)[0] == pytest.approx(0.05)


def test_the_probe_starts_over_the_slots_minus_x_end_held_upright_with_the_pads_facing_the_sweep(search_env):
    """At reset the probe's tip is within the start spread (10 mm along x and y) of the sweep's
    -x end and 15 mm above the cover's top; the probe hangs vertical, the hand points straight
    down and is yawed 90 deg: its fingers close along x, the sweep direction."""
    env = search_env
    offsets = []
    for seed in SEEDS:
        env.reset(seed)
        tip, rot = env.held_pose()
        start, _ = env.slot_ends()
        offsets.append((tip[:2] - start[:2]) * MM)
        assert tip[2] * MM == pytest.approx(60.0 + 15.0, abs=0.5)  # the grasp settles at reset
        hand = np.asarray(p.getMatrixFromQuaternion(env.robot.ee_pose()[1])).reshape(3, 3)
        assert rot[2, 2] > np.cos(np.radians(1.0)) and -hand[2, 2] > np.cos(np.radians(1.0)), seed
        left, right = (np.array(p.getLinkState(env.robot.uid, f, physicsClientId=env.client)[0]) for f in FINGERS)
        across = (right - left) / np.linalg.norm(right - left)
        assert abs(across[0]) > np.cos(np.radians(1.0)), (seed, across)
    for axis in (0, 1):
        spans([o[axis] for o in offsets], -10.0, 10.0, slack=0.5)


def test_the_sweep_runs_the_slots_centre_line_6_mm_above_the_table_with_5_mm_to_spare_at_each_end(search_env):
    """slot_ends: 70 mm either side of the cover's centre along x, on the slot's centre line,
    the tip 6 mm above the table (below the block's 16 mm top): the 10 mm probe stops 5 mm short
    of the 160 mm slot's ends."""
    env = search_env
    for seed in (3, 11):
        env.reset(seed)
        centre = _cover_centre(env)
        for sign, end in zip((-1, 1), env.slot_ends()):
            np.testing.assert_allclose((end - centre) * MM, (sign * 70.0, 0.0, 6.0), atol=1e-9)


@pytest.mark.parametrize(("axis", "sign", "reach_mm"), [(0, 1, 100.0), (0, -1, 100.0), (1, 1, 40.0), (1, -1, 40.0)])
def test_the_hand_stays_over_the_cover(search_env, axis, sign, reach_mm):
    """The EE target is kept over the cover's footprint (100 mm either side of its centre along
    x, 40 mm along y) and between the table and 300 mm above it."""
    env = search_env
    env.reset(2)
    centre = _cover_centre(env)
    push_to_the_workspace_edge(env, axis, sign, reach_mm)
    assert sign * (env.target[axis] - centre[axis]) * MM == pytest.approx(reach_mm)


def test_the_view_targets_are_the_blocks_top_corners_inset_half_a_millimetre(search_env):
    """wam/sim/occlusion.py watches the block's top face: its corners 0.5 mm in from both edges
    and its centre, all 0.5 mm above it, turning with the block."""
    env = search_env
    env.reset(4)
    turned = p.getQuaternionFromEuler((0.0, 0.0, np.radians(30.0)))
    p.resetBasePositionAndOrientation(env.block.uid, env.block_start.tolist(), turned, physicsClientId=env.client)
    body, points = env.view_targets()
    assert body is env.block
    origin, rot = body_pose(env.client, env.block.uid)
    local = (points - origin) @ rot * MM
    np.testing.assert_allclose(local[:, 2], 8.5, atol=1e-6)
    np.testing.assert_allclose(np.abs(local[:4, :2]), 5.5, atol=1e-6)
    np.testing.assert_allclose(local[4, :2], 0.0, atol=1e-6)
    assert len({tuple(np.sign(c[:2])) for c in local[:4]}) == 4
    np.testing.assert_allclose(world_sdf(env.client, body, points), 0.0005, atol=1e-6)


def _found(env, seed: int) -> dict:
    """Run the search expert at `seed` until it succeeds: the probe touched the block and holds
    still next to it (its tip ~5 mm from the block: the probe's face at the block's)."""
    obs, expert = env.reset(seed), make_expert(env)
    for _ in range(env.time_limit):
        obs, info = env.step(expert.act(obs))
        if info["success"]:
            return info
    raise AssertionError(f"the expert did not find the block at seed {seed}")


def _hold(env, steps: int, action=None) -> list[bool]:
    """Step `steps` times (zero action unless given); the success of each step."""
    return [env.step(np.zeros(7) if action is None else action)[1]["success"] for _ in range(steps)]


def _tip_to_block_mm(env) -> float:
    return float(world_sdf(env.client, env.block, env.held_pose()[0][None])[0] * MM)


@pytest.mark.parametrize(("back_mm", "near"), [(3, True), (8, False)])
def test_a_stop_counts_only_within_10_mm_of_the_block(search_env, back_mm, near):
    """Backed off from the found block by 3 mm (the tip ~7 mm from it) and still: success; by
    8 mm (~12 mm): not near enough, however long it holds."""
    env = search_env
    _found(env, 11)
    _hold(env, back_mm, np.r_[-0.001, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    held = _hold(env, 6)
    assert (7.0 if near else 12.0) == pytest.approx(_tip_to_block_mm(env), abs=1.0)
    assert held[-1] == near and any(held) == near, held


def test_a_probe_moving_more_than_a_millimetre_a_step_is_not_stopped(search_env):
    """Next to the found block (3 mm back from it, clear of it) the probe rocks 1.5 mm across
    the slot each step: the EE moves ~1.3 mm per step, more than the 1 mm a stop allows."""
    env = search_env
    _found(env, 11)
    _hold(env, 3, np.r_[-0.001, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    rocking = []
    for k in range(8):
        rocking += _hold(env, 1, np.r_[0.0, 0.0015 * (-1) ** k, 0.0, 0.0, 0.0, 0.0, 0.0])
        move = np.linalg.norm(env.ee_history[-1] - env.ee_history[-2]) * MM
        assert 1.1 < move < 1.5 and env.step_forces[env.block.uid] == 0.0, (k, move)  # the case this test is about
    assert not any(rocking), rocking
    # held still again (it settles within 0.1 mm in the first step): a stop from the third step on,
    # when each of the last 3 moves is under 1 mm
    assert _hold(env, 5) == [False, False, True, True, True]


@pytest.mark.parametrize(("shift_mm", "counts"), [(4.0, True), (6.0, False)])
def test_a_block_pushed_more_than_5_mm_from_where_it_stood_is_a_failure(search_env, shift_mm, counts):
    """The found block moved across the slot (the tip stays within 10 mm of it): by 4 mm the
    stop still counts, by 6 mm it does not."""
    env = search_env
    _found(env, 11)
    moved = env.block_start + [0.0, -shift_mm / MM, 0.0]  # the touch itself moved it a little
    p.resetBasePositionAndOrientation(env.block.uid, moved.tolist(), (0, 0, 0, 1), physicsClientId=env.client)
    held = _hold(env, 4)
    assert np.linalg.norm(env.block_position() - env.block_start) * MM == pytest.approx(shift_mm, abs=0.5)
    assert _tip_to_block_mm(env) < 9.0
    assert held == [counts] * 4, held


def test_a_probe_that_stops_next_to_the_block_without_touching_it_has_not_found_it(search_env):
    """Swept to ~8 mm from the block (its face ~3 mm short) and stopped: no contact, no success;
    once it has touched the block and come back to the same spot, the stop counts."""
    env = search_env
    obs, expert = env.reset(11), make_expert(env)
    while expert.phase != "sweep":
        obs, _ = env.step(expert.act(obs))
    sweep = np.r_[0.002, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    while _tip_to_block_mm(env) > 9.0:
        env.step(sweep)
    untouched = _hold(env, 6)
    assert env.step_forces[env.block.uid] == 0.0 and not any(untouched), untouched
    _hold(env, 4, sweep)  # on into the block
    assert env.step_forces[env.block.uid] > 0.5
    _hold(env, 4, -sweep)
    assert _hold(env, 6)[-1]


@pytest.mark.parametrize(("force_n", "touched"), [(0.4, False), (0.6, True)])
def test_a_touch_counts_from_a_normal_force_of_0_5_n_in_a_step(search_env, force_n, touched):
    """The step's largest contact normal force on the block decides whether it was touched."""
    env = search_env
    env.reset(11)
    env.step(np.zeros(7))  # a step away from the block: nothing touched
    assert not env.touched
    env.step_forces[env.block.uid] = force_n
    env._success(0.0)
    assert env.touched == touched
