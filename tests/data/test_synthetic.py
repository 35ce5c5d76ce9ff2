"""Synthetic episodes: shapes, and the temporal structure a model can learn."""

from __future__ import annotations

import multiprocessing
from pathlib import Path

import numpy as np
import pytest

from wam.configure import load_config
from wam.data.store import EpisodeStore
from wam.data.synthetic import (
    CONTACT_HEIGHT,
    GRIPPER_OPEN,
    MAX_FORCE,
    MAX_STEP,
    ensure_synthetic_store,
    expert_action,
    initial_state,
    render_image,
    synthetic_episode,
    tactile_field,
)


@pytest.fixture(scope="module")
def episode():
    return synthetic_episode(np.random.default_rng(3), steps=40, image_size=32)


def test_shapes_and_dtypes(episode):
    assert episode["image"].shape == (40, 3, 32, 32) and episode["image"].dtype == np.uint8
    for pad in ("tactile_left", "tactile_right"):
        assert episode[pad].shape == (40, 3, 10, 14) and episode[pad].dtype == np.float32
    assert episode["proprio"].shape == (40, 10) and episode["action"].shape == (40, 7)


def test_proprio_integrates_the_actions(episode):
    moved = np.diff(episode["proprio"][:, :3], axis=0)
    commanded = episode["action"][:-1, :3]
    free = episode["proprio"][1:, 2] > -0.005 + 1e-6  # where the surface did not stop the EE
    np.testing.assert_allclose(moved[free], commanded[free], atol=1e-6)
    assert np.abs(commanded).max() <= 0.01 + 1e-7


def test_contact_force_rises_and_gripper_closes(episode):
    normal = episode["tactile_left"][:, 0].sum(axis=(1, 2))
    contact = np.flatnonzero(normal > 0)
    assert 3 < contact[0] < 30, "the EE first descends in free space, then touches"
    assert np.all(normal[: contact[0]] == 0) and np.all(normal[contact[0] :] > 0)
    assert normal[-1] > normal[contact[0]]
    assert episode["action"][0, 6] == GRIPPER_OPEN and episode["action"][-1, 6] == 0.0
    np.testing.assert_allclose(episode["tactile_left"][:, 1], -episode["tactile_right"][:, 1])  # mirrored shear x


def test_image_follows_the_motion(episode):
    frames = episode["image"].astype(np.float64)
    red = frames[:, 0].mean(axis=(1, 2))
    assert red[-1] > red[0]  # the marker grows as the EE approaches
    assert np.abs(np.diff(frames, axis=0)).mean() > 0.5


def test_store_is_cached_and_valid(tmp_path):
    config = load_config(
        overrides=["task.name=synthetic", "obs.image_size=16", "data.synthetic_episodes=3", "data.synthetic_steps=5"]
    )
    store = ensure_synthetic_store(config, tmp_path)
    store.validate_for(config)
    assert store.n_episodes == 3 and store.n_steps == 15 and store.seeds.tolist() == [0, 1, 2]
    again = ensure_synthetic_store(config, tmp_path)
    np.testing.assert_array_equal(again.episode(2)["image"], store.episode(2)["image"])
    with pytest.raises(ValueError, match="obs.proprio_dim=10"):
        ensure_synthetic_store(load_config(overrides=["task.name=synthetic", "obs.proprio_dim=9"]), tmp_path)


def _store_path(cache: str, _: int) -> str:
    config = load_config(
        overrides=["task.name=synthetic", "obs.image_size=16", "data.synthetic_episodes=6", "data.synthetic_steps=8"]
    )
    return str(ensure_synthetic_store(config, cache).path)


def test_parallel_trials_share_one_store(tmp_path):
    """Four processes asking for the same store at once (a sweep's parallel trials): one store,
    complete, in the shared cache; no half-written or temporary folder left."""
    with multiprocessing.get_context("spawn").Pool(4) as pool:
        paths = pool.starmap(_store_path, [(str(tmp_path), i) for i in range(4)])
    assert len(set(paths)) == 1
    store = EpisodeStore.open(paths[0], mode="r")
    assert store.n_episodes == 6 and store.seeds.tolist() == list(range(6))
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.endswith(".lock")) == [Path(paths[0]).name]


def test_the_default_cache_is_the_demo_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("WAM_DEMO_CACHE", str(tmp_path / "cache"))
    assert Path(_store_path(None, 0)).parent == tmp_path / "cache"


# ---- the contract of the generator's parts (module docstring of wam.data.synthetic) ----
GOAL = np.array([0.01, -0.01, 0.0])


def red_centre(image: np.ndarray) -> tuple[int, int]:
    """(u, v) pixel of the marker's brightest red."""
    v, u = np.unravel_index(np.argmax(image[0]), image[0].shape)
    return int(u), int(v)


def spread(image: np.ndarray) -> tuple[float, float]:
    """Std (px) of the marker's red excess along u and along v."""
    weight = np.clip(image[0].astype(np.float64) - 52, 0, None)
    v, u = np.mgrid[0 : image.shape[1], 0 : image.shape[2]]
    mean_u, mean_v = (weight * u).sum() / weight.sum(), (weight * v).sum() / weight.sum()
    return (
        float(np.sqrt((weight * (u - mean_u) ** 2).sum() / weight.sum())),
        float(np.sqrt((weight * (v - mean_v) ** 2).sum() / weight.sum())),
    )


@pytest.mark.parametrize("offset, height", [((0.0, 0.0), 0.06), ((-0.01, 0.005), 0.06), ((0.004, -0.006), 0.03)])
def test_the_marker_sits_at_the_goals_offset_scaled_by_one_over_height(offset, height):
    p = GOAL + np.array([*offset, height])
    image = render_image(p, 0.0, GRIPPER_OPEN, GOAL, 64)
    view = height + 0.02  # the camera sits 2 cm above the EE point
    expected = 32 + (GOAL[:2] - p[:2]) * 0.5 * 64 / view
    assert np.abs(np.array(red_centre(image)) - expected).max() <= 1.0


def test_the_marker_grows_as_the_ee_descends_and_turns_with_the_yaw():
    high = spread(render_image(GOAL + [0, 0, 0.08], 0.0, GRIPPER_OPEN, GOAL, 64))
    low = spread(render_image(GOAL + [0, 0, 0.02], 0.0, GRIPPER_OPEN, GOAL, 64))
    assert low[0] / high[0] == pytest.approx(0.10 / 0.04, rel=0.15)  # size ~ 1 / (height + 2 cm)
    assert low[0] / low[1] == pytest.approx(2.0, rel=0.15)  # twice as long as wide, along u at yaw 0
    turned = spread(render_image(GOAL + [0, 0, 0.02], np.pi / 2, GRIPPER_OPEN, GOAL, 64))
    assert turned[1] / turned[0] == pytest.approx(2.0, rel=0.15)


@pytest.mark.parametrize("width", [0.0, GRIPPER_OPEN / 2, GRIPPER_OPEN])
def test_the_finger_bars_open_with_the_gripper_and_the_background_is_fixed(width):
    image = render_image(GOAL + [0.03, 0.03, 0.1], 0.0, width, GOAL, 64).astype(int)
    bottom = image[1, 63]
    gap = int((bottom < 100).sum())  # columns between the two bars
    assert abs(gap - 2 * 64 * (0.1 + 0.35 * width / GRIPPER_OPEN)) <= 2
    assert (image[1, :51] == 51).all() and (image[1, 52:, 0] == 127).all()  # bars only below 0.8 * size
    v = np.arange(64)
    np.testing.assert_allclose(image[2, :, 5], np.floor((0.3 + 0.4 * v / 64) * 255), atol=1)
    assert image[0, 0, 0] == 51  # red background away from the marker


@pytest.mark.parametrize("width", [0.0, GRIPPER_OPEN])
def test_the_finger_bars_edges_lie_where_the_docstring_puts_them(width):
    """At 80 px the edges fall on whole pixels: bars in the rows below 0.8 S (row 64 is the
    last without), beyond S (0.1 + 0.35 w / 0.04) px from the centre column (at that distance: gap)."""
    image = render_image(GOAL + [0.03, 0.03, 0.1], 0.0, width, GOAL, 80).astype(int)
    bar = image[1] > 100  # (80, 80): the green of a finger bar
    assert not bar[:65].any() and bar[65:, 0].all()
    edge = round(80 * (0.1 + 0.35 * width / GRIPPER_OPEN))  # 8 px closed, 36 px open
    columns = np.flatnonzero(~bar[70])
    assert (columns.min(), columns.max()) == (40 - edge, 40 + edge)


def test_the_normal_force_is_zero_above_contact_and_saturates_with_depth():
    def total(height):
        return float(tactile_field(GOAL + [0, 0, height], np.zeros(3), GOAL, mirror=False)[0].sum())

    assert total(CONTACT_HEIGHT + 0.001) == 0.0 and total(0.1) == 0.0
    forces = [total(CONTACT_HEIGHT - d) for d in (0.001, 0.004, 0.008, 0.05)]
    assert forces == sorted(forces) and forces[0] > 0
    assert forces[1] == pytest.approx(10 * MAX_FORCE * (1 - np.exp(-1)), rel=1e-5)  # 4 mm depth scale
    assert forces[-1] == pytest.approx(10 * MAX_FORCE, rel=1e-4)
    assert MAX_FORCE == 20.0  # N at full depth, as its definition documents


def test_the_pressure_patch_follows_the_misalignment_and_shear_follows_the_motion():
    def centroid(dx, dy):
        field = tactile_field(GOAL + [dx, dy, 0.0], np.zeros(3), GOAL, mirror=False)[0]
        r, c = np.mgrid[0:10, 0:14]
        return (field * r).sum() / field.sum(), (field * c).sum() / field.sum()

    centre = centroid(0.0, 0.0)
    assert centre == pytest.approx((4.5, 6.5), abs=1e-6)
    right, left = centroid(0.01, 0.0), centroid(-0.01, 0.0)
    assert right[1] > centre[1] + 1 and right[1] - centre[1] == pytest.approx(centre[1] - left[1], abs=1e-6)
    assert centroid(0.0, 0.01)[0] > centre[0] + 1 and centroid(0.0, 0.01)[1] == pytest.approx(centre[1], abs=1e-5)

    velocity = np.array([MAX_STEP, -MAX_STEP / 2, 0.0])
    p = GOAL + [0.002, 0.0, 0.0]
    left_pad = tactile_field(p, velocity, GOAL, mirror=False)
    right_pad = tactile_field(p, velocity, GOAL, mirror=True)
    np.testing.assert_allclose(left_pad[1], 0.3 * left_pad[0], rtol=1e-6)
    np.testing.assert_allclose(left_pad[2], -0.15 * left_pad[0], rtol=1e-6)
    np.testing.assert_allclose(right_pad[1], -left_pad[1], rtol=1e-6)
    np.testing.assert_allclose(right_pad[2], left_pad[2], rtol=1e-6)


def test_the_expert_descends_in_free_air_then_presses_and_slides_with_the_gripper_closed():
    rng = np.random.default_rng(0)
    approach = GOAL + [0.01, 0.0, -0.01]
    p = approach + [-0.01, 0.01, 0.03]
    free = expert_action(p, 0.2, GOAL, approach, rng)
    np.testing.assert_allclose(free[:3], 0.3 * (approach - p), atol=0.002)
    assert free[3] == free[4] == 0.0 and free[5] == pytest.approx(-0.06) and free[6] == GRIPPER_OPEN
    far = expert_action(approach + [0.2, -0.2, 0.2], -1.0, GOAL, approach, rng)
    np.testing.assert_allclose(far[:3], [-MAX_STEP, MAX_STEP, -MAX_STEP])
    assert far[5] == pytest.approx(0.1)
    assert expert_action(p, 1.0, GOAL, approach, rng)[5] == pytest.approx(-0.1)  # clipped both ways
    pressing = GOAL + [0.004, -0.004, 0.0]
    touching = expert_action(pressing, 0.0, GOAL, approach, rng)
    np.testing.assert_allclose(touching[:3], 0.15 * (GOAL + [0, 0, -0.004] - pressing), atol=0.002)
    assert touching[6] == 0.0


def test_the_gripper_and_the_yaw_follow_their_commands(episode):
    proprio, action = episode["proprio"], episode["action"]
    width = proprio[:, 9]
    np.testing.assert_allclose(width[1:], width[:-1] + 0.5 * (action[:-1, 6] - width[:-1]), atol=1e-6)
    yaw = np.arctan2(proprio[:, 4], proprio[:, 3])
    np.testing.assert_allclose(yaw[1:], yaw[:-1] + action[:-1, 5], atol=1e-5)
    np.testing.assert_allclose(proprio[:, 5], 0.0)
    np.testing.assert_allclose(proprio[:, 8], 0.0)
    np.testing.assert_allclose(proprio[:, 6], -proprio[:, 4], atol=1e-6)
    np.testing.assert_allclose(proprio[:, 7], proprio[:, 3], atol=1e-6)


def test_a_leftover_of_an_interrupted_generation_is_discarded(tmp_path):
    config = load_config(
        overrides=["task.name=synthetic", "obs.image_size=16", "data.synthetic_episodes=2", "data.synthetic_steps=4"]
    )
    name = ensure_synthetic_store(config, tmp_path / "first").path.name
    leftover = tmp_path / "second" / f"{name}.tmp"
    leftover.mkdir(parents=True)
    (leftover / "half-written").write_text("")
    store = ensure_synthetic_store(config, tmp_path / "second")
    assert store.n_episodes == 2 and not leftover.exists()


def test_the_start_is_uniform_and_symmetric_about_the_goal():
    rng = np.random.default_rng(0)
    goal, approach, p, yaw = (np.array(x) for x in zip(*(initial_state(rng) for _ in range(4000))))

    def spans(values, lo, hi):  # inside [lo, hi] and reaching both ends
        margin = 0.02 * (hi - lo)
        return lo <= values.min() < lo + margin and hi - margin < values.max() <= hi

    assert spans(goal[:, :2], -0.03, 0.03) and (goal[:, 2] == 0.0).all()  # on the surface
    assert spans(approach[:, :2] - goal[:, :2], -0.02, 0.02)
    np.testing.assert_allclose(approach[:, 2] - goal[:, 2], -0.01, atol=1e-12)  # 1 cm below the surface
    assert spans(p[:, :2] - goal[:, :2], -0.06, 0.06) and spans(p[:, 2] - goal[:, 2], 0.08, 0.12)
    assert spans(yaw, -0.6, 0.6)
    for centred in (goal[:, :2], approach[:, :2] - goal[:, :2], p[:, :2] - goal[:, :2], yaw):
        assert np.abs(centred.mean(axis=0)).max() < 0.05 * centred.max()
    episode = synthetic_episode(np.random.default_rng(7), steps=1, image_size=8)
    _, _, p0, yaw0 = initial_state(np.random.default_rng(7))
    np.testing.assert_allclose(episode["proprio"][0, :3], p0, atol=1e-7)
    assert np.arctan2(episode["proprio"][0, 4], episode["proprio"][0, 3]) == pytest.approx(yaw0, abs=1e-6)
    assert episode["proprio"][0, 9] == GRIPPER_OPEN


def test_image_tactile_and_expert_depend_only_on_the_position_relative_to_the_goal():
    shift = np.array([-0.02, 0.01, 0.05])
    approach = GOAL + [0.01, 0.0, -0.01]
    for p in (GOAL + [0.01, 0.02, 0.06], GOAL + [0.003, -0.002, 0.005]):  # in free air, in contact
        here = render_image(p, 0.3, GRIPPER_OPEN, GOAL, 32).astype(int)
        there = render_image(p + shift, 0.3, GRIPPER_OPEN, GOAL + shift, 32).astype(int)
        assert np.abs(here - there).max() <= 1
        velocity = np.array([0.004, -0.002, 0.0])
        np.testing.assert_allclose(
            tactile_field(p + shift, velocity, GOAL + shift, mirror=False),
            tactile_field(p, velocity, GOAL, mirror=False),
            rtol=1e-5,
            atol=1e-5,
        )
        np.testing.assert_allclose(
            expert_action(p + shift, 0.3, GOAL + shift, approach + shift, np.random.default_rng(1)),
            expert_action(p, 0.3, GOAL, approach, np.random.default_rng(1)),
            atol=1e-9,
        )


def moments(image: np.ndarray) -> tuple[float, float, float]:
    """(std along the long axis px, std across px, angle of the long axis from u towards v rad)."""
    weight = np.clip(image[0].astype(np.float64) - 52, 0, None)
    v, u = np.mgrid[0 : image.shape[1], 0 : image.shape[2]]
    du, dv = u - (weight * u).sum() / weight.sum(), v - (weight * v).sum() / weight.sum()
    cov = np.array([[(weight * du * du).sum(), (weight * du * dv).sum()], [0.0, (weight * dv * dv).sum()]])
    cov[1, 0] = cov[0, 1]
    cov /= weight.sum()
    across, along = np.sqrt(np.linalg.eigvalsh(cov))
    return float(along), float(across), float(0.5 * np.arctan2(2 * cov[0, 1], cov[0, 0] - cov[1, 1]))


@pytest.mark.parametrize("height, yaw", [(0.08, 0.0), (0.08, 0.3), (0.04, -0.5), (0.04, 1.0)])
def test_the_marker_is_a_blob_of_fixed_size_law_whose_long_axis_follows_the_yaw(height, yaw):
    along, across, angle = moments(render_image(GOAL + [0, 0, height], yaw, GRIPPER_OPEN, GOAL, 64))
    std = 0.004 * 64 / (height + 0.02)  # px across; twice that along the yaw
    assert across == pytest.approx(std, rel=0.1) and along == pytest.approx(2 * std, rel=0.1)
    assert angle == pytest.approx(yaw, abs=0.02)


def test_the_pressure_patch_has_a_fixed_spread_and_reaches_the_pads_edge_at_2_cm():
    def field(dx, dy):
        return tactile_field(GOAL + [dx, dy, 0.0], np.zeros(3), GOAL, mirror=False)[0]

    centred = field(0.0, 0.0)
    r, c = np.mgrid[0:10, 0:14]
    std_r = np.sqrt((centred * (r - 4.5) ** 2).sum() / centred.sum())
    std_c = np.sqrt((centred * (c - 6.5) ** 2).sum() / centred.sum())
    assert std_r == pytest.approx(2.0, rel=0.1) and std_c == pytest.approx(2.5, rel=0.1)  # cut by the pad's rim

    def peak(dx, dy):
        return tuple(int(i) for i in np.unravel_index(np.argmax(field(dx, dy)), (10, 14)))

    # the centre moves linearly with the misalignment: half way to the edge at 1 cm, on it at 2 cm
    assert [peak(d, 0.0) for d in (-0.02, -0.01, 0.01, 0.02)] == [(4, 0), (4, 3), (4, 10), (4, 13)]
    assert [peak(0.0, d) for d in (-0.02, -0.01, 0.01, 0.02)] == [(0, 6), (2, 6), (7, 6), (9, 6)]
    for dx, dy in ((0.02, 0.0), (-0.02, 0.0), (0.0, 0.02), (0.0, -0.02)):  # and stays there beyond
        np.testing.assert_allclose(field(2 * dx, 2 * dy), field(dx, dy), rtol=1e-6)


def test_the_experts_steps_are_proportional_with_half_a_millimetre_of_noise():
    rng = np.random.default_rng(0)
    approach = GOAL + [0.01, 0.0, -0.01]
    free_air = approach + [0.005, -0.005, 0.025]  # 1.5 cm above the goal: no contact
    pressing = GOAL + [0.01, -0.01, 0.0]
    for p, expected in (
        (free_air, 0.3 * (approach - free_air)),
        (pressing, 0.15 * (GOAL + [0, 0, -0.004] - pressing)),  # press 4 mm below the goal
    ):
        moves = np.array([expert_action(p, 0.0, GOAL, approach, rng)[:3] for _ in range(2000)])
        np.testing.assert_allclose(moves.mean(axis=0), expected, atol=5e-5)
        np.testing.assert_allclose(moves.std(axis=0), 0.0005, rtol=0.1)


def test_the_expert_is_in_contact_from_a_normal_force_of_one_newton():
    approach = GOAL + [0.01, 0.0, -0.01]

    def height(force):  # above the goal, where the normal force is `force`
        return CONTACT_HEIGHT + 0.004 * np.log(1 - force / MAX_FORCE)

    for force, gripper in ((0.5, GRIPPER_OPEN), (1.5, 0.0)):
        p = GOAL + [0.0, 0.0, height(force)]
        total = tactile_field(p, np.zeros(3), GOAL, mirror=False)[0].sum()
        assert total == pytest.approx(10 * force, rel=1e-4)
        assert expert_action(p, 0.0, GOAL, approach, np.random.default_rng(0))[6] == gripper


def test_the_surface_stops_the_ee_5_mm_below_it():
    heights = np.concatenate(
        [synthetic_episode(np.random.default_rng(s), steps=60, image_size=8)["proprio"][:, 2] for s in range(6)]
    )  # the expert presses to 4 mm below the goal, its noise reaches the surface's stop at 5 mm
    assert heights.min() == np.float32(-0.005) and (heights == np.float32(-0.005)).sum() >= 3


def test_the_shear_is_the_pressure_times_the_motion_of_the_last_step(episode):
    pad, proprio = episode["tactile_left"].astype(np.float64), episode["proprio"].astype(np.float64)
    motion = np.diff(proprio[:, :2], axis=0) / MAX_STEP  # (T - 1, 2): what moved the EE to step t
    assert (pad[1:, 0].sum(axis=(1, 2)) > 0).sum() > 10
    for axis in (0, 1):
        np.testing.assert_allclose(pad[1:, 1 + axis], 0.3 * pad[1:, 0] * motion[:, axis, None, None], atol=1e-4)
    assert (pad[0, 1:] == 0).all()  # nothing moved before the first step
