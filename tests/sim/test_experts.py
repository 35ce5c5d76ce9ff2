"""Scripted experts: succeed on every task, correct after a contact, noise is seeded."""

from __future__ import annotations

import numpy as np
import pytest

from wam.sim import TASKS, make_expert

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
    for noise, rng_seed in ((0.0, 0), (0.002, 5), (0.002, 5)):
        obs = env.reset(4)
        expert = make_expert(env, noise=noise, rng=np.random.default_rng(rng_seed))
        actions.append([expert.act(obs)])
        for _ in range(3):
            obs, _ = env.step(actions[-1][-1])
            actions[-1].append(expert.act(obs))
    clean, noisy, again = (np.array(a) for a in actions)
    np.testing.assert_array_equal(noisy, again)
    assert np.abs(noisy - clean).max() > 1e-4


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
