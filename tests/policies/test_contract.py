"""Every registered policy honours the wam.policies.base interface."""

import pytest
import torch

from wam.policies import make_policy, registered_policies
from tests.policies.conftest import make_batch, stats_for, tiny_config


@pytest.fixture(params=registered_policies())
def setup(request):
    torch.manual_seed(0)
    config = tiny_config(request.param)
    policy = make_policy(config)
    batch = make_batch(config)
    policy.set_normalizer(stats_for(batch))
    return config, policy, batch


def test_loss_is_the_weighted_sum_of_named_terms(setup):
    config, policy, batch = setup
    total, terms = policy.compute_loss(batch)
    assert isinstance(policy.loss_names, tuple) and set(terms) == set(policy.loss_names)
    assert total.dim() == 0 and torch.isfinite(total)
    expected = sum(getattr(config.loss, n) * terms[n] for n in policy.loss_names)
    assert torch.allclose(total, expected)
    total.backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in policy.parameters())
    policy.on_train_step_end()


def test_predicts_a_physical_chunk_and_survives_a_state_dict_round_trip(setup):
    config, policy, batch = setup
    policy.eval()
    obs = {k: batch[k] for k in ("image", "tactile", "proprio")}
    chunk = policy.predict_action_chunk(obs)
    assert chunk.shape == (4, config.horizon.action, config.action.dim) and torch.isfinite(chunk).all()
    clone = make_policy(config)
    clone.load_state_dict(policy.state_dict())
    clone.eval()
    assert torch.allclose(clone.predict_action_chunk(obs), chunk, atol=1e-6)
