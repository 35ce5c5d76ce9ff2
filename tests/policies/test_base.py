"""The shared parts of wam.policies.base: masked losses, eval mode, deployable state loading."""

from __future__ import annotations

import pytest
import torch

import wam.policies
from tests.policies.conftest import built_policy, observation
from wam.policies.base import Policy, eval_mode, masked_l1, masked_mean
from wam.policies.diffusion.base import masked_mse, with_time_axis


def test_masked_losses_average_the_valid_steps_only():
    pred = torch.ones(2, 3, 2)
    target = torch.tensor([[[2.0, 4.0], [3.0, 3.0], [9.0, 9.0]], [[2.0, 2.0], [9.0, 9.0], [9.0, 9.0]]])
    is_pad = torch.tensor([[False, False, True], [False, True, True]])
    # valid errors: 1, 3, 2, 2 and 1, 1: six values over 3 valid steps x 2 action dims
    assert float(masked_l1(pred, target, is_pad)) == pytest.approx(10 / 6)
    assert float(masked_mse(pred, target, is_pad)) == pytest.approx((1 + 9 + 4 + 4 + 1 + 1) / 6)
    assert float(masked_l1(pred, target, None)) == pytest.approx(float((target - 1).mean()))
    assert float(masked_mse(target, pred, None)) == pytest.approx(float(((target - 1) ** 2).mean()))


def test_a_chunk_of_padding_only_costs_nothing():
    err = torch.ones(1, 4, 3)
    assert float(masked_mean(err, torch.ones(1, 4, dtype=torch.bool))) == 0.0
    assert float(masked_mean(err, torch.zeros(1, 4, dtype=torch.bool))) == 1.0
    one_valid_value = torch.tensor([[[3.0], [7.0]]])  # (1, 2, 1): one action dim, the second step padded
    assert float(masked_mean(one_valid_value, torch.tensor([[False, True]]))) == 3.0


def test_time_axis_is_added_to_single_frames_only():
    assert with_time_axis(torch.zeros(2, 3, 8, 8), 3).shape == (2, 1, 3, 8, 8)
    assert with_time_axis(torch.zeros(2, 4, 3, 8, 8), 3).shape == (2, 4, 3, 8, 8)
    assert with_time_axis(torch.zeros(2, 10), 1).shape == (2, 1, 10)


def test_eval_mode_is_seeded_restores_the_mode_and_leaves_the_callers_rng_alone():
    policy, batch = built_policy("dp")  # a sampling policy: its chunk depends on the RNG
    obs = observation(batch)
    policy.train()
    torch.manual_seed(5)
    expected_next = torch.rand(3)
    torch.manual_seed(5)
    with eval_mode(policy, seed=0):
        assert not policy.training
        first = policy.predict_action_chunk(obs)
    assert policy.training
    torch.testing.assert_close(torch.rand(3), expected_next)  # the caller's stream went on untouched
    with eval_mode(policy, seed=0):
        again = policy.predict_action_chunk(obs)
    with eval_mode(policy, seed=1):
        other = policy.predict_action_chunk(obs)
    torch.testing.assert_close(first, again)
    assert not torch.allclose(first, other)
    policy.eval()
    with eval_mode(policy):
        pass
    assert not policy.training


def test_loading_refuses_unexpected_keys_alone():
    policy, _ = built_policy("agile_wam")
    state = policy.inference_state_dict()
    policy.load_inference_state_dict(state)
    with pytest.raises(RuntimeError, match=r"unexpected keys \['stray.weight'\]"):
        policy.load_inference_state_dict({**state, "stray.weight": torch.zeros(1)})
    name = next(iter(state))
    with pytest.raises(RuntimeError, match=rf"missing keys \['{name}'\]"):
        policy.load_inference_state_dict({k: v for k, v in state.items() if k != name})


def test_the_policy_base_class_is_importable_from_the_package():
    assert wam.policies.Policy is Policy
    with pytest.raises(AttributeError, match="no attribute 'Nope'"):
        _ = wam.policies.Nope
