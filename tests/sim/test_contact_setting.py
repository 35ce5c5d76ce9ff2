"""The `contact` task setting: touch carries a rim contact's offset, and the expert corrects from
what a policy observes only (the force fields and proprioception), never from the target."""

from __future__ import annotations

import numpy as np
import pytest

import wam
from wam.sim import make_env, make_expert
from wam.sim.experts.insertion import BEFORE_CONTACT, SHIFT_LIFT, TouchInsertionExpert, felt_offset
from wam.sim.settings import SETTING_TASKS
from wam.sim.signals import CONTACT_N, contact_signal

from .simtools import IMAGE

CONTACT_TASKS = SETTING_TASKS["contact"]


@pytest.fixture
def contact_env():
    """make(name, *overrides) -> env of `name` on the contact setting; closed after the test."""
    made = []

    def make(name: str, *overrides: str):
        env = make_env(wam.load_config(None, [f"task.name={name}", "task.setting=contact", *overrides]).task, IMAGE)
        made.append(env)
        return env

    yield make
    for env in made:
        env.close()


def _run(env, seed: int, after_contact=None) -> tuple[list[np.ndarray], dict, set[str]]:
    """An expert episode: its actions, the last info and the phases; after_contact(env) runs
    once, right after the step on which the expert first left its approach phases."""
    obs, expert = env.reset(seed), make_expert(env)
    actions, phases, info = [], set(), {}
    for _ in range(env.time_limit):
        actions.append(expert.act(obs))
        phases.add(expert.phase)
        if after_contact is not None and expert.phase not in BEFORE_CONTACT:
            after_contact(env)
            after_contact = None
        obs, info = env.step(actions[-1])
        if info["done"]:
            break
    return actions, info, phases


def _corrupt_every_target(env) -> None:
    """Move every privileged target value an expert could read far off; the physical scene stays."""
    env.coarse_estimate = env.coarse_estimate + np.array([0.03, -0.02, 0.01])
    wrong = env.socket_position() + np.array([-0.02, 0.03, 0.0])
    env.socket_position = lambda: wrong.copy()
    env.socket_yaw = 0.7


@pytest.mark.parametrize(
    ("name", "overrides"),
    [*((name, ()) for name in CONTACT_TASKS), ("peg_insertion", ("task.touch_shift=true",))],
    ids=[*CONTACT_TASKS, "peg_insertion-shift"],
)
def test_the_touch_expert_acts_the_same_after_its_first_contact_when_every_target_value_is_wrong(
    contact_env, name, overrides
):
    env = contact_env(name, *overrides)
    clean, info, phases = _run(env, 5)
    corrupted, info_corrupted, _ = _run(env, 5, after_contact=_corrupt_every_target)
    assert info["success"] and phases & TouchInsertionExpert.correction_phases  # corrected by touch, went in
    assert len(corrupted) == len(clean)
    np.testing.assert_array_equal(np.array(corrupted), np.array(clean))
    assert info_corrupted["success"]


def test_corrupting_the_target_does_change_the_expert_before_its_first_contact(contact_env):
    """The check above can fail: the same corruption from the start sends the approach elsewhere."""
    env = contact_env("peg_insertion")
    clean, _, _ = _run(env, 3)
    obs, expert = env.reset(3), make_expert(env)
    _corrupt_every_target(env)
    assert np.abs(expert.act(obs) - clean[0]).max() > 1e-3


@pytest.mark.parametrize("name", ["peg_insertion", "usb_insertion"])
def test_the_first_rim_contact_shifts_the_expected_miss_toward_the_hole_over_consecutive_steps(contact_env, name):
    """The correction is in consecutive steps of one chunk: from the first felt contact the
    expert rises SHIFT_LIFT and moves the middle of task.offset_mm in one direction, toward the
    hole it cannot see (checked here against the privileged hole position). The setting's expert
    only slides; task.touch_shift=true gives it the shift (runs 7-10 of the validation)."""
    env = contact_env(name, "task.touch_shift=true")
    for seed in (3, 5):
        obs, expert = env.reset(seed), make_expert(env)
        shift: list[np.ndarray] = []
        while expert.phase in BEFORE_CONTACT or expert.phase == "shift":
            action = expert.act(obs)
            if expert.phase == "shift":
                if not shift:
                    to_hole = env.socket_position()[:2] - env.held_pose()[0][:2]
                shift.append(action[:3].astype(np.float64))
            obs, _ = env.step(action)
        moved = np.sum(shift, axis=0)
        assert 2 <= len(shift) <= 4
        lateral = [step[:2] / np.linalg.norm(step[:2]) for step in shift if np.linalg.norm(step[:2]) > 1e-4]
        assert len(lateral) >= 2 and min(float(a @ lateral[0]) for a in lateral) > 0.95  # one direction
        expected = np.mean(env.config.offset_mm) / 1000
        assert np.linalg.norm(moved[:2]) == pytest.approx(expected, abs=4e-4)
        assert moved[2] == pytest.approx(SHIFT_LIFT, abs=4e-4)
        assert float(moved[:2] @ to_hole) / (np.linalg.norm(moved[:2]) * np.linalg.norm(to_hole)) > 0.95


def test_exploration_noise_moves_the_approach_and_never_the_contact_phase(contact_env):
    """DART on `contact`: the executed action carries noise on the free-space approach and none
    once the part touches (noise on the press jams it on the rim)."""
    env = contact_env("peg_insertion")
    obs, expert = env.reset(3), make_expert(env, noise=0.002, rng=np.random.default_rng(1))
    noisy = {True: 0, False: 0}  # in the approach phases? -> steps whose executed action had noise
    for _ in range(env.time_limit):
        action = expert.act(obs)
        approach = expert.phase in BEFORE_CONTACT
        noisy[approach] += int(np.abs(action - expert.clean_action).max() > 0)
        if not approach:
            np.testing.assert_array_equal(action, expert.clean_action)
        obs, info = env.step(action)
        if info["done"]:
            break
    assert noisy[True] > 10 and noisy[False] == 0
    assert expert.phase not in BEFORE_CONTACT, "the episode reached the contact phase"


@pytest.mark.parametrize(("name", "slide_mm"), [("peg_insertion", 0.5), ("power_plug_insertion", 0.25)])
def test_each_slide_step_moves_task_slide_mm_away_from_the_rim(contact_env, name, slide_mm):
    env = contact_env(name, f"task.slide_mm={slide_mm}")
    obs, expert = env.reset(21), make_expert(env)
    slides = []
    for _ in range(env.time_limit):
        action = expert.act(obs)
        if expert.phase == "slide":
            slides.append(float(np.linalg.norm(action[:2])))
        obs, info = env.step(action)
        if info["done"]:
            break
    assert slides and np.allclose(slides, slide_mm / 1000), slides


@pytest.mark.parametrize("name", CONTACT_TASKS)
def test_every_contact_demonstration_touches_and_a_tenth_of_their_steps_are_in_contact(contact_env, name):
    """Every episode reaches the threshold, and four of them spend at least a tenth of their
    steps there (measured over 100 episodes: benchmarks/contact_setting.py, where the expert's
    success is measured too; a plug that finds its slots at once touches for 9 % of an
    episode); on the laptop setting no step is in contact."""
    env = contact_env(name)
    shares = []
    for seed in (21, 22, 23, 24):
        obs, expert = env.reset(seed), make_expert(env)
        touching, info = [], {}
        for _ in range(env.time_limit):
            obs, info = env.step(expert.act(obs))
            touching.append(contact_signal(obs) > CONTACT_N)
            if info["done"]:
                break
        shares.append(np.mean(touching))
    assert min(shares) > 0 and np.mean(shares) >= 0.1, (name, shares)


@pytest.mark.parametrize(
    ("name", "miss_mm", "within_deg"),
    [("peg_insertion", 3.0, 30), ("gear_assembly", 3.0, 30), ("power_plug_insertion", 2.0, 40)],
)
def test_the_pads_read_a_rim_contact_centre_on_the_side_the_part_overhangs(contact_env, name, miss_mm, within_deg):
    """Pressed straight down `miss_mm` off the axis along +x, +y, -x, -y in turn, the felt centre
    of pressure lies on the rim the part rests on: the offset's side for a peg (and the plug's
    grounding pin, which alone touches), the other for a gear. The pads' reading scatters by
    about 0.6 mm across the miss (the peg's too); the pin's rim patch lies only 1.6-2.2 mm off
    its axis, against the peg's 5-6 mm, hence its wider cone."""
    env = contact_env(name)
    sign = -1.0 if env.held_is_female else 1.0
    for offset in miss_mm * np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]]):
        obs = env.reset(5)
        above = env.socket_position() + np.r_[offset / 1000.0, 0.004]
        for _ in range(15):  # over the rim, then down onto it
            obs, _ = env.step(np.r_[np.clip(above - env.held_pose()[0], -0.01, 0.01), 0, 0, 0, 0])
        for _ in range(8):
            obs, _ = env.step(np.r_[0, 0, -0.001, 0, 0, 0, 0])
        force, centre = felt_offset(obs, env)
        assert force[2] > CONTACT_N
        cosine = centre @ (sign * offset) / (np.linalg.norm(centre) * np.linalg.norm(offset))
        assert cosine > np.cos(np.radians(within_deg)), (name, offset, centre)


def test_the_contact_setting_is_refused_for_a_task_it_was_not_built_for():
    with pytest.raises(wam.config.ConfigError, match="task.setting.*built for"):
        wam.load_config(None, ["task.name=bulb_screw", "task.setting=contact"])


def test_a_correction_by_touch_is_refused_when_the_config_is_built_for_a_task_without_one():
    with pytest.raises(wam.config.ConfigError, match="task.correction.*'touch'.*bulb_screw"):
        wam.load_config(None, ["task.name=bulb_screw", "task.correction=touch"])


def test_the_contact_plug_is_grounded_and_a_grounding_pin_is_refused_on_another_task():
    plug = wam.load_config(None, ["task.name=power_plug_insertion", "task.setting=contact"]).task
    assert plug.ground_pin and not wam.load_config(None, ["task.name=power_plug_insertion"]).task.ground_pin
    with pytest.raises(wam.config.ConfigError, match="task.ground_pin.*power_plug_insertion.*usb_insertion"):
        wam.load_config(None, ["task.name=usb_insertion", "task.ground_pin=true"])


def _image_after_moving_the_socket(env, seed: int, shift_m: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """The wrist image at the start of `seed`, and again with the socket (its holes or shaft)
    moved by shift_m (x, y) under the gripper, everything else as it was."""
    import pybullet as p

    before = env.reset(seed)["image"]
    position, orientation = p.getBasePositionAndOrientation(env.socket.uid, physicsClientId=env.client)
    moved = np.add(position, (*shift_m, 0.0))
    p.resetBasePositionAndOrientation(env.socket.uid, moved, orientation, physicsClientId=env.client)
    return before, env._observe()["image"]


@pytest.mark.parametrize("name", CONTACT_TASKS)
def test_on_the_contact_setting_the_camera_does_not_see_where_the_hole_is(contact_env, name):
    """Moving the hole 2 mm leaves every pixel as it was (the socket is drawn as a plain block with
    a mark at the coarse estimate); the control: drawn as built, the same move changes the image."""
    before, after = _image_after_moving_the_socket(contact_env(name), 3, (0.002, -0.0015))
    np.testing.assert_array_equal(before, after)
    built = make_env(
        wam.load_config(None, [f"task.name={name}", "task.setting=contact", "task.socket_view=geometry"]).task, IMAGE
    )
    try:
        before, after = _image_after_moving_the_socket(built, 3, (0.002, -0.0015))
    finally:
        built.close()
    assert (before != after).any()
