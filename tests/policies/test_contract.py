"""Every registered policy honours the wam.policies.base interface (parametrised over the
registry, so a new family is tested without being listed here)."""

import pytest
import torch

from tests.policies.conftest import make_batch, stats_for, tiny_config
from wam.checkpoint import load_policy, save_checkpoint
from wam.configure import load_config
from wam.policies import family_of, make_policy, model_modules, registered_policies
from wam.policies.base import OBS_KEYS


@pytest.fixture(params=registered_policies())
def setup(request):
    torch.manual_seed(0)
    config = tiny_config(request.param)
    policy = make_policy(config)
    batch = make_batch(config)
    policy.set_normalizer(stats_for(batch))
    return config, policy, batch


@pytest.mark.parametrize("name", [n for n in registered_policies() if tiny_config(n).obs.tactile])
def test_a_touch_policy_reads_both_pads_when_told(name):
    """obs.tactile_pad=both: a (6, 10, 14) input, the right pad's channels (3-5) change the chunk."""
    torch.manual_seed(0)
    config = tiny_config(name, "obs.tactile_pad=both")
    policy = make_policy(config)
    batch = make_batch(config)
    policy.set_normalizer(stats_for(batch))
    assert torch.isfinite(policy.compute_loss(batch)[0])
    policy.eval()
    obs = {k: batch[k] for k in OBS_KEYS}
    other = {**obs, "tactile": obs["tactile"].clone()}
    other["tactile"][..., 3:, :, :] += 5.0
    assert not torch.allclose(seeded_chunk(policy, obs), seeded_chunk(policy, other))


def seeded_chunk(policy, obs, seed=0):
    """predict_action_chunk with the global RNG seeded (diffusion policies sample noise)."""
    torch.manual_seed(seed)
    return policy.predict_action_chunk(obs)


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


def test_a_few_training_steps_lower_the_loss(setup):
    _, policy, batch = setup
    optimiser = torch.optim.Adam([p for p in policy.parameters() if p.requires_grad], lr=1e-3)

    def loss(seed=0):
        torch.manual_seed(seed)  # the same noise and diffusion steps for the before / after comparison
        return policy.compute_loss(batch)[0]

    before = loss().item()
    for step in range(40):
        total = loss(step + 1)
        optimiser.zero_grad()
        total.backward()
        optimiser.step()
        policy.on_train_step_end()
    assert loss().item() < 0.85 * before


def test_predicts_a_physical_chunk_and_survives_a_checkpoint_round_trip(setup, tmp_path):
    config, policy, batch = setup
    policy.eval()
    obs = {k: batch[k] for k in OBS_KEYS}
    chunk = seeded_chunk(policy, obs)
    assert chunk.shape == (4, config.horizon.action, config.action.dim) and torch.isfinite(chunk).all()
    assert chunk.abs().max() < 10 * batch["action"].abs().max()  # physical units, not normalised ones
    assert torch.equal(seeded_chunk(policy, obs), chunk)  # a fixed RNG gives a fixed chunk
    path = save_checkpoint(
        tmp_path / "best.pt", {"config": config.to_dict(), "step": 0, "policy": policy.inference_state_dict()}
    )
    clone = load_policy(path)
    assert not clone.training and type(clone) is type(policy)
    assert torch.allclose(seeded_chunk(clone, obs), chunk, atol=1e-6)


def test_each_sample_is_predicted_from_its_own_observation_alone(setup):
    """With the same noise, changing the observations of samples 1.. leaves sample 0's chunk as
    it was: nothing in a prediction mixes the samples of a batch (a head that read the wrong
    axis of its tokens would)."""
    _, policy, batch = setup
    policy.eval()
    obs = {k: batch[k] for k in OBS_KEYS}
    others = {k: torch.cat([v[:1], v[1:] + torch.randn_like(v[1:])]) for k, v in obs.items()}
    with torch.no_grad():
        chunk, changed = seeded_chunk(policy, obs), seeded_chunk(policy, others)
    assert torch.allclose(changed[0], chunk[0], atol=1e-5)
    assert not torch.allclose(changed[1:], chunk[1:], atol=1e-3)


@pytest.mark.parametrize("name", registered_policies())
def test_selectable_from_yaml(name, tmp_path):
    path = tmp_path / "policy.yaml"
    path.write_text(f"policy:\n  name: {name}\nmeta:\n  preset: tiny\nobs:\n  image_size: 32\n")
    config = load_config(path)
    assert isinstance(config, family_of(name).config) and config.policy.name == name
    assert type(make_policy(config)).__name__ == family_of(name).model.split(":")[1]


def test_the_normaliser_statistics_are_part_of_the_policy(setup):
    """set_normalizer stores the statistics in the policy's state (its checkpoint), and the
    chunk is in the units those statistics define."""
    _, policy, batch = setup
    policy.eval()
    obs = {k: batch[k] for k in OBS_KEYS}
    chunk = seeded_chunk(policy, obs)
    wider = stats_for({**batch, "action": batch["action"] * 3.0})
    policy.set_normalizer(wider)
    assert torch.allclose(seeded_chunk(policy, obs), 3.0 * chunk, rtol=1e-4, atol=1e-6)


def test_evaluation_workers_can_preload_every_model_module():
    import importlib

    for module in model_modules():
        importlib.import_module(module)
    for name in registered_policies():
        family = family_of(name)
        assert hasattr(importlib.import_module(family.module), family.model.partition(":")[2])


def test_every_policy_has_a_label_and_every_role_is_played_once():
    """The registry is where reports, latency tables and defaults learn a policy's display label
    and which policy is the main method or a baseline: every role names one registered policy of
    the family that declares it, and no role is declared twice."""
    from wam.policies.family import MAIN, ROLES
    from wam.policies.registry import FAMILIES, labels, with_role

    assert set(labels()) == set(registered_policies()) and all(labels()[n] != n for n in registered_policies())
    declared = [role for family in FAMILIES for role in family.roles]
    assert sorted(declared) == sorted(ROLES)
    for family in FAMILIES:
        assert set(family.roles.values()) <= set(family.policies) and set(family.labels) <= set(family.policies)
    assert load_config(None).policy.name == with_role(MAIN)  # the default policy is the main method
    with pytest.raises(ValueError, match="no policy plays the role 'nope'"):
        with_role("nope")
