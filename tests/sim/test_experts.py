"""Scripted experts: succeed on every task, correct after a contact, noise is seeded, one expert
serves many episodes, and the search, sorting and reorientation experts move as documented."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from wam.sim import TASKS, make_expert
from wam.sim.bodies import yaw_of
from wam.sim.experts.base import ARRIVED, PADS, align_yaw, upright, yaw_error
from wam.sim.experts.insertion import HOVER, LIFT
from wam.sim.experts.reorientation import EDGE_Z, PIVOT_STEP
from wam.sim.experts.search import CLEAR_COVER
from wam.sim.signals import CONTACT_N
from wam.sim.tasks.ball_sorting import BALL_R, BIN_H, BIN_WALL
from wam.sim.tasks.peg_reorientation import PEG_W

from .simtools import env_factory  # noqa: F401  (fixture)


def _episode(env, seed: int, expert):
    obs = env.reset(seed)
    phases = set()
    for _ in range(env.time_limit):
        obs, info = env.step(expert.act(obs))
        phases.add(expert.phase)
        if info["done"]:
            break
    return info, phases


@pytest.mark.parametrize("name", sorted(TASKS))
def test_expert_succeeds_after_touching(env_factory, name):
    """On seeds the experts were not tuned on (tuning used 200-215)."""
    env = env_factory(name)
    for seed in (11, 12):
        expert = make_expert(env)
        info, phases = _episode(env, seed, expert)
        assert info["success"], (name, seed, info)
        assert phases & expert.correction_phases  # it felt a contact and acted on it
        assert env.penetration < 0.0015


def test_noise_is_seeded_and_changes_the_actions(env_factory):
    env = env_factory("peg_insertion")
    actions = []
    for noise, rng_seed in ((0.0, 0), (0.002, 5), (0.002, 5), (0.002, 6)):
        obs = env.reset(4)
        expert = make_expert(env, noise=noise, rng=np.random.default_rng(rng_seed))
        actions.append([expert.act(obs)])
        for _ in range(3):
            obs, _ = env.step(actions[-1][-1])
            actions[-1].append(expert.act(obs))
    clean, noisy, again, other = (np.array(a) for a in actions)
    np.testing.assert_array_equal(noisy, again)
    assert np.abs(noisy - clean).max() > 1e-4
    assert np.abs(other - noisy).max() > 1e-4  # the noise is drawn from the RNG it is given
    obs = env.reset(4)
    default = make_expert(env, noise=0.002)  # no RNG given: one seeded 0, as documented
    seeded = make_expert(env, noise=0.002, rng=np.random.default_rng(0))
    np.testing.assert_array_equal(default.act(obs), seeded.act(obs))


def test_a_blind_sweep_does_not_find_the_hidden_object(env_factory):
    env = env_factory("object_search")
    obs = env.reset(5)
    start, end = env.slot_ends()
    expert = make_expert(env)
    while expert.phase in ("start", "enter"):
        obs, info = env.step(expert.act(obs))
    direction = (end - start) / np.linalg.norm(end - start)
    for _ in range(40):  # keep sweeping, never stop on contact
        obs, info = env.step(np.r_[0.004 * direction, 0, 0, 0, 0.0])
        assert not info["success"]


def test_the_reoriented_peg_turns_in_the_grasp_while_the_hand_stays_upright(env_factory):
    """Peg reorientation: the wall turns the peg 40-60 deg relative to the hand, the hand
    never tilts by more than the success allows."""
    env = env_factory("peg_reorientation")
    obs = env.reset(13)
    expert, start_tilt, hand_ok = make_expert(env), np.degrees(np.arccos(env.held_pose()[1][2, 2])), True
    for _ in range(env.time_limit):
        obs, info = env.step(expert.act(obs))
        hand_ok &= env.hand_upright()
        if info["done"]:
            break
    assert info["success"] and hand_ok and start_tilt > 35.0
    assert np.degrees(np.arccos(env.held_pose()[1][2, 2])) < 10.0


def _run(env, expert, obs, watch):
    """Step the expert until the episode ends; `watch(env, expert, obs)` sees each step after the
    expert chose its action (expert.phase: the phase that chose it) and before it is executed."""
    for _ in range(env.time_limit):
        action = expert.act(obs)
        watch(env, expert, obs)
        obs, info = env.step(action)
        if info["done"]:
            return info
    return info


def test_one_expert_serves_episode_after_episode(env_factory):
    """The loop of the wam.sim docstring reuses one expert: after env.reset it starts over from its first phase."""
    env = env_factory("peg_insertion")
    expert = make_expert(env)
    runs = {seed: [] for seed in (11, 12)}
    for seed, phases in runs.items():
        info = _run(env, expert, env.reset(seed), lambda e, x, o, phases=phases: phases.append(x.phase))
        assert info["success"], seed
    assert runs[11][:2] == runs[12][:2], (runs[11][:2], runs[12][:2])


def test_the_search_expert_backs_off_from_the_object_it_found(env_factory):
    """Once the probe has touched the hidden block it moves back and holds: it presses on the
    block less while holding than at the touch (pressing on would push the block away)."""
    env = env_factory("object_search")
    expert, pressing = make_expert(env), {}

    def watch(env, expert, obs):  # the block's contact force of the step before
        pressing.setdefault(expert.phase, []).append(getattr(env, "step_forces", {}).get(env.block.uid, 0.0))

    info = _run(env, expert, env.reset(11), watch)
    touch, *holding = pressing["hold"]
    assert info["success"] and touch > 3.0 and holding
    assert max(holding) < touch, (touch, holding)


def test_the_sorting_expert_lifts_only_a_ball_it_feels_in_a_grasp_that_has_closed(env_factory):
    env = env_factory("ball_sorting")
    expert, seen = make_expert(env), []

    def watch(env, expert, obs):
        pads = np.abs(obs["tactile_left"]).sum() + np.abs(obs["tactile_right"]).sum()
        seen.append((expert.phase, env.robot.opening(), float(pads)))

    info = _run(env, expert, env.reset(11), watch)
    assert info["success"]
    first_lift = next(i for i, (phase, _, _) in enumerate(seen) if phase == "lift")
    _, opening_before, _ = seen[first_lift - 1]
    _, opening_at_lift, felt_at_lift = seen[first_lift]
    assert abs(opening_at_lift - opening_before) < 0.0002 and felt_at_lift > 0.0


def test_the_sorting_expert_carries_high_lets_go_low_and_then_holds_still_and_open(env_factory):
    """As its docstring says: the ball's bottom 20 mm above the bins' rims while carried, 3 mm
    above the bin's floor when let go (each within the 1.5 mm the expert counts as arrived), the
    hand opened to the ball's diameter + 12 mm, and still, open, once the ball is let go."""
    env = env_factory("ball_sorting")
    expert, obs, heights = make_expert(env), env.reset(12), {}
    for _ in range(env.time_limit):
        action = expert.act(obs)
        heights.setdefault(expert.phase, []).append(env.held_pose()[0][2] - BALL_R)  # the ball's bottom
        obs, info = env.step(action)
        if info["done"]:
            break
    assert info["success"]
    assert abs(heights["carry"][0] - (BIN_H + 0.02)) < 0.0015, heights["carry"][0]
    [let_go] = heights["release"]
    assert abs(let_go - (BIN_WALL + 0.003)) < 0.0015, let_go
    assert action[6] == pytest.approx(2 * BALL_R + 0.012)
    after = expert.act(obs)  # asked again once the ball is in its bin
    assert expert.phase == "release" and not np.any(after[:6]) and after[6] == action[6]


def test_the_pivot_turns_the_peg_at_the_rate_it_asks_for(env_factory):
    """Pivoting, the hand moves on an arc about the wall contact that asks for PIVOT_STEP (5 deg)
    of turn per step; the wall turns the peg upright in about start tilt / 5 deg steps."""
    env = env_factory("peg_reorientation")
    for seed in (11, 12):
        expert, tilts = make_expert(env), []

        def watch(env, expert, obs, tilts=tilts):
            if expert.phase == "pivot":
                tilts.append(np.degrees(np.arccos(env.held_pose()[1][2, 2])))

        info = _run(env, expert, env.reset(seed), watch)
        assert info["success"] and tilts[0] > 35.0
        assert len(tilts) <= tilts[0] / np.degrees(PIVOT_STEP) + 4, (seed, len(tilts), tilts[0])


def test_the_search_expert_sweeps_inside_the_slot(env_factory):
    """The probe is lowered to the slot's start first and only then sweeps: every sweep step
    runs on the slot's line (within the 1.5 mm the expert counts as arrived), never above it."""
    env = env_factory("object_search")
    for seed in (5, 11, 12):
        expert, off_line, along = make_expert(env), [], {}

        def watch(env, expert, obs, off_line=off_line, along=along):
            start, end = env.slot_ends()
            direction = (end - start) / np.linalg.norm(end - start)
            if expert.phase == "sweep":
                rel = env.held_pose()[0] - start
                off_line.append(float(np.linalg.norm(rel - (rel @ direction) * direction)))
            if expert.phase in ("sweep", "hold"):
                along.setdefault(expert.phase, []).append(float(expert.clean_action[:3] @ direction))

        info = _run(env, expert, env.reset(seed), watch)
        assert info["success"] and off_line, seed
        assert max(off_line) < 0.0015, (seed, max(off_line))
        # after the step that arrives at the slot's start: 4 mm per step along it; on the touch
        # once 3 mm back, then still
        assert len(along["sweep"]) > 5 and len(along["hold"]) > 1, seed
        np.testing.assert_allclose(along["sweep"][1:], 0.004, atol=1e-6)
        np.testing.assert_allclose(along["hold"], [-0.003] + [0.0] * (len(along["hold"]) - 1), atol=1e-6)


def test_upright_turns_a_tilted_object_gain_of_the_way_back_to_vertical():
    def tilted(degrees: float) -> np.ndarray:
        return np.array([np.sin(np.radians(degrees)), 0.0, np.cos(np.radians(degrees))])

    np.testing.assert_allclose(upright(tilted(10.0)), [0.0, -0.8 * np.radians(10.0), 0.0], atol=1e-12)
    np.testing.assert_allclose(upright(tilted(1.5)), [0.0, -0.8 * np.radians(1.5), 0.0], atol=1e-12)
    assert np.array_equal(upright(tilted(0.9)), np.zeros(3))  # within 1 deg of vertical: no turn


def test_align_yaw_turns_the_part_gain_of_the_way_about_the_vertical_modulo_its_symmetry():
    def yawed(degrees: float) -> np.ndarray:
        c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    np.testing.assert_allclose(align_yaw(yawed(0.0), np.radians(0.7), 90.0), [0, 0, 0.8 * np.radians(0.7)])
    np.testing.assert_allclose(align_yaw(yawed(88.0), 0.0, 90.0), [0, 0, 0.8 * np.radians(2.0)])  # a square part
    assert not np.any(align_yaw(yawed(0.0), np.radians(0.4), 90.0))  # within 0.5 deg: no turn
    assert not np.any(align_yaw(yawed(30.0), 0.0, None))  # a round part is never turned


def test_the_insertion_expert_touches_lifts_straight_up_centres_on_the_hole_then_pushes_in(env_factory):
    """Its phases, in order: over the coarse estimate and turned to the socket's yaw (within
    1 deg), down until the pads feel the rim, LIFT straight up, centred on the true hole
    axis at that height (within 0.3 mm), then in; pushing, the EE target 2 mm below the EE."""
    env = env_factory("peg_insertion")
    expert = make_expert(env)
    obs, trace, yaw_off, lead = env.reset(11), [], [], []
    for _ in range(env.time_limit):
        tip, rot = (x.copy() for x in env.held_pose())  # what the expert plans from
        ee_z, before, action = obs["proprio"][2], expert.phase, expert.act(obs)
        trace.append((expert.phase, tip))
        yaw_off.append(abs(np.degrees(yaw_error(rot, env.socket_yaw, env.yaw_period_deg))))
        obs, info = env.step(action)
        if expert.phase == before and before in ("descend", "insert"):  # pushing: the target 2 mm below the EE
            lead.append(ee_z - env.target[2])
        if info["done"]:
            break
    assert info["success"] and len(lead) > 5
    np.testing.assert_allclose(lead, 0.002, atol=1e-6)
    phases = [phase for phase, _ in trace]
    assert [p for i, p in enumerate(phases) if i == 0 or phases[i - 1] != p] == [
        "approach",
        "descend",
        "lift",
        "align",
        "insert",
    ]
    hovered = trace[phases.index("descend")][1]
    assert yaw_off[phases.index("descend")] < 1.0 and yaw_off[0] > 1.0
    assert np.linalg.norm(hovered - (env.coarse_estimate + [0, 0, HOVER])) < ARRIVED  # it went down from there
    touched = trace[phases.index("lift")][1]  # where the rim was felt
    lifted = trace[phases.index("align")][1]
    assert abs(lifted[2] - touched[2] - LIFT) < 0.001 and np.linalg.norm(lifted[:2] - touched[:2]) < 0.0015
    centred = trace[phases.index("insert")][1]
    assert np.linalg.norm(centred[:2] - env.socket_position()[:2]) < 0.0003
    assert abs(centred[2] - lifted[2]) < 0.001  # centred at the lifted height, not while pushing


def _wall_edge(env) -> np.ndarray:
    """The held peg's tip-face edge nearest the wall (world, m): the tip face's centre plus half
    the peg's width along the peg's x axis, which the tilt about world y points at the wall."""
    tip, rot = env.held_pose()
    return tip + rot @ np.array([PEG_W / 2, 0.0, 0.0])


def test_the_reorientation_expert_brings_the_edge_straight_to_the_wall_before_pushing(env_factory):
    """Before it pushes, the tip's edge is lowered to 4 mm in front of the wall at the contact
    height (EDGE_Z); from the start until the pivot begins the edge never moves sideways (y)."""
    env = env_factory("peg_reorientation")
    for seed in (11, 12):
        expert, edges = make_expert(env), []

        def watch(env, expert, obs, edges=edges):
            edges.append((expert.phase, _wall_edge(env)))

        info = _run(env, expert, env.reset(seed), watch)
        assert info["success"], seed
        phases = [phase for phase, _ in edges]
        first_touch = edges[phases.index("touch")][1]
        assert abs(first_touch[0] - (env.wall_x - 0.004)) < 0.001, (seed, first_touch[0] - env.wall_x)
        assert abs(first_touch[2] - EDGE_Z) < 0.001, (seed, first_touch[2])
        sideways = [abs(edge[1] - edges[0][1][1]) for _, edge in edges[: phases.index("pivot") + 1]]
        assert max(sideways) < 0.0005, (seed, max(sideways))


def test_the_pivot_arc_keeps_the_hand_at_its_offset_from_the_wall_contact(env_factory):
    """The arc is a rotation about world y through the wall contact (expert.mark): the hand's
    target (EE + delta, less the PRESS into the wall) is as far from the contact as the hand is
    from the edge, its y offset is kept, and the lever turns by the asked-for tilt change."""
    env = env_factory("peg_reorientation")
    env.reset(11)
    expert = make_expert(env)
    ee = env.robot.ee_pose()[0]
    tilt = np.radians(50.0)
    rot = np.array([[np.cos(tilt), 0.0, -np.sin(tilt)], [0.0, 1.0, 0.0], [np.sin(tilt), 0.0, np.cos(tilt)]])
    edge = ee - rot @ np.array([0.004, 0.003, 0.05])  # the hand 4 / 3 / 50 mm from the edge, peg frame
    expert.mark = edge + np.array([0.0005, 0.0, 0.0])
    new_tilt = tilt - PIVOT_STEP
    target = ee + expert._arc(edge, rot, new_tilt) - [0.0005, 0.0, -0.0005]  # 0.5 mm into the wall, 0.5 down
    offset, lever = target - expert.mark, ee - edge
    assert np.isclose(np.linalg.norm(offset), np.linalg.norm(lever), atol=1e-9)
    assert np.isclose(offset[1], lever[1], atol=1e-9)
    turned = np.arctan2(offset[0], offset[2]) - np.arctan2(lever[0], lever[2])
    assert np.isclose(turned, PIVOT_STEP, atol=1e-9), np.degrees(turned)


def test_after_the_pivot_the_peg_lifts_only_where_it_touched_the_holder(env_factory):
    """The pivot leaves an imprint in the pads (~20 N of change since the episode start); the
    descent onto the holder measures touch from where it began, so the peg goes down from the
    hover height and lifts only at the holder's top, where it felt the rim."""
    env = env_factory("peg_reorientation")
    for seed in (11, 12):
        expert, heights = make_expert(env), []

        def watch(env, expert, obs, heights=heights):
            tip, rot = env.held_pose()
            heights.append((expert.phase, tip[2] - env.socket_position()[2], np.degrees(np.arccos(rot[2, 2]))))

        info = _run(env, expert, env.reset(seed), watch)
        phases = [phase for phase, _, _ in heights]
        assert info["success"] and phases.index("lift") > phases.index("descend") + 2, seed
        assert abs(heights[phases.index("lift")][1]) < 0.0015, (seed, heights[phases.index("lift")])
        assert heights[phases.index("raise")][2] < 2.0, (seed, heights[phases.index("raise")])  # upright
        assert abs(heights[phases.index("approach")][1] - 0.02) < 0.0015, (seed, heights[phases.index("approach")])


@pytest.mark.parametrize(("name", "quiet"), [("object_search", "hold"), ("ball_sorting", "release")])
def test_a_noisy_expert_is_exact_in_its_quiet_phase_and_its_noise_is_zero_mean(env_factory, name, quiet):
    """Noise is added to the position delta in every phase but the quiet one (standing next to
    the found block, letting go of a ball); it is zero-mean with the standard deviation asked for
    (1 mm: with 2 mm the search expert never gets its probe within 1.5 mm of the slot's start)."""
    env, noise = env_factory(name), 0.001
    expert, added = make_expert(env, noise=noise, rng=np.random.default_rng(3)), {True: [], False: []}
    obs = env.reset(11)
    for _ in range(env.time_limit):
        action = expert.act(obs)
        added[expert.phase == quiet].append(action - expert.clean_action)
        obs, info = env.step(action)
        if info["done"]:
            break
    in_quiet, elsewhere = np.array(added[True]), np.array(added[False])
    assert len(in_quiet) and not np.any(in_quiet), name
    assert np.all(elsewhere[:, 3:] == 0)  # only the position delta is noisy
    drawn = elsewhere[:, :3].ravel()
    assert abs(drawn.mean()) < 4 * noise / np.sqrt(drawn.size), drawn.mean()
    assert 0.6 * noise < drawn.std() < 1.4 * noise, drawn.std()


@pytest.mark.parametrize("lowered", [0, 3], ids=["from_its_start", "from_lower"])
def test_the_search_probe_crosses_to_the_slot_high_and_only_then_goes_down(env_factory, lowered):
    """The probe moves over the slot's start at CLEAR_COVER above it or higher (69 mm at its
    start; climbing back up if it was lowered first, here by 3 steps down) and descends into
    the slot only once it is over the start (within 1.5 mm)."""
    env = env_factory("object_search")
    obs = env.reset(11)
    for _ in range(lowered):
        obs, _ = env.step(np.r_[0.0, 0.0, -0.01, 0.0, 0.0, 0.0, 0.0])
    expert, start = make_expert(env), env.slot_ends()[0]
    trace = []  # (horizontal distance to the start, height above it) before each expert step
    for _ in range(12):
        tip = env.held_pose()[0]
        trace.append((np.linalg.norm(tip[:2] - start[:2]), tip[2] - start[2]))
        obs, _ = env.step(expert.act(obs))
    arrived = next(i for i, (off, _) in enumerate(trace) if off <= 0.0015)
    crossing = [height for _, height in trace[:arrived]]
    assert len(crossing) >= 2 and crossing[0] < CLEAR_COVER + 0.005
    assert all(b >= a - 0.0002 for a, b in zip(crossing, crossing[1:])), crossing  # never down while crossing
    assert trace[arrived][1] > CLEAR_COVER - 0.001, (trace[arrived], crossing)
    assert trace[-1][1] < 0.01  # then down into the slot


@pytest.mark.parametrize("name", ["nut_bolt_threading", "bulb_screw"])
def test_the_thread_expert_screws_clockwise_at_full_rate_and_follows_the_thread_down(env_factory, name):
    """Once engaged, the expert turns the part about the vertical only (clockwise seen from above,
    at task.max_delta_rad per step; the rest is the upright correction) and lowers the hand by
    what the turn advances the thread: pitch x turn / 2 pi (the hand also takes up the grasp's
    give, ~10% more)."""
    env = env_factory(name)
    expert, screwing = make_expert(env), []

    def watch(env, expert, obs):
        if expert.phase == "screw":
            screwing.append((env.robot.ee_pose()[0][2], yaw_of(env.held_pose()[1]), expert.clean_action.copy()))

    info = _run(env, expert, env.reset(11), watch)
    assert info["success"] and len(screwing) > 10
    heights, yaws, actions = (np.array(x) for x in zip(*screwing))
    turns = np.diff(np.unwrap(yaws))
    np.testing.assert_array_equal(actions[:, 5], np.float32(-env.config.max_delta_rad))
    assert np.abs(actions[:, 3:5]).max() < 0.05
    assert np.all(turns < 0) and abs(turns.mean() + env.config.max_delta_rad) < 0.01
    advance = env.pitch * (yaws[0] - np.unwrap(yaws)[-1]) / (2 * np.pi)
    assert 0.9 < (heights[0] - heights[-1]) / advance < 1.35, (heights[0] - heights[-1], advance)


def _pose_held(env, tilt_about_y_deg: float = 0.0, yaw_deg: float = 0.0) -> None:
    """Put the held part at its pose turned to world yaw `yaw_deg` and tilted about world y
    (no stepping: what the experts read from pybullet now)."""
    pos, _ = p.getBasePositionAndOrientation(env.scene.held.uid, physicsClientId=env.client)
    orn = p.getQuaternionFromEuler([0.0, np.radians(tilt_about_y_deg), np.radians(yaw_deg)])
    p.resetBasePositionAndOrientation(env.scene.held.uid, pos, orn, physicsClientId=env.client)


@pytest.mark.parametrize(("off_mm", "centred"), [(0.25, True), (0.35, False)])
def test_the_insertion_expert_goes_in_once_within_0_3_mm_of_the_hole_axis(env_factory, off_mm, centred):
    env = env_factory("peg_insertion")
    obs, expert = env.reset(11), make_expert(env)
    axis = env.socket_position()
    expert.phase, expert.mark = "align", axis + [0.0, 0.0, 0.01]
    expert._plan(obs, axis + [off_mm / 1000 * np.cos(0.7), off_mm / 1000 * np.sin(0.7), 0.01])
    assert expert.phase == ("insert" if centred else "align")


@pytest.mark.parametrize(("off_deg", "ready"), [(0.8, True), (1.2, False)])
def test_the_insertion_expert_descends_only_once_turned_within_1_deg_of_the_socket(env_factory, off_deg, ready):
    env = env_factory("peg_insertion")
    env.reset(11)
    for sign in (1, -1):
        _pose_held(env, yaw_deg=np.degrees(env.socket_yaw) + sign * off_deg)
        assert make_expert(env)._yaw_ready() == ready


@pytest.mark.parametrize(("tilt_deg", "upright_now"), [(1.5, True), (2.5, False)])
def test_the_reorientation_expert_stops_pivoting_within_2_deg_of_upright(env_factory, tilt_deg, upright_now):
    env = env_factory("peg_reorientation")
    obs, expert = env.reset(11), make_expert(env)
    expert.phase, expert.mark = "pivot", np.array([env.wall_x, 0.0, EDGE_Z])
    _pose_held(env, tilt_about_y_deg=tilt_deg)
    expert._plan(obs, env.held_pose()[0])
    assert expert.phase == ("raise" if upright_now else "pivot")


def test_an_edge_that_passes_the_wall_unfelt_starts_the_pivot_there(env_factory):
    """Pushing towards the wall, an edge already past the wall's face with nothing felt (a
    contact the pads missed) starts the pivot about the point on the wall at the edge's y."""
    env = env_factory("peg_reorientation")
    obs, expert = env.reset(11), make_expert(env)
    expert._rebase(obs)
    assert expert._felt(obs) <= CONTACT_N  # nothing felt
    expert.phase = "touch"
    tip, rot = env.held_pose()
    edge = tip + rot @ np.array([env.prongs[0][2] / 2, 0.0, 0.0])
    past = tip + [env.wall_x + 0.0005 - edge[0], 0.0, 0.0]  # the tip moved so its edge is 0.5 mm past the face
    expert._plan(obs, past)
    assert expert.phase in ("pivot", "raise")
    np.testing.assert_allclose(expert.mark, [env.wall_x, edge[1], EDGE_Z], atol=1e-9)


@pytest.mark.parametrize(("change_mm", "closed"), [(0.15, True), (0.25, False)])
def test_the_sorting_grasp_has_closed_once_the_opening_changes_less_than_0_2_mm_a_step(env_factory, change_mm, closed):
    """Feeling the ball, the expert lifts only once the gripper's opening changed by less than
    0.2 mm since the last step (the fingers have stopped on the ball)."""
    env = env_factory("ball_sorting")
    obs, expert = env.reset(11), make_expert(env)
    expert.baseline = {pad: np.asarray(obs[pad]) - 1.0 for pad in PADS}
    assert expert._felt(obs) > CONTACT_N  # the ball is felt
    expert.phase, expert.mark = "close", env.robot.opening() + change_mm / 1000
    expert._plan(obs, env.held_pose()[0])
    assert expert.phase == ("lift" if closed else "close")
