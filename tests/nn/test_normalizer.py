"""Normalizer: min-max to [-1, 1] or standardised actions, per-channel tactile standardisation,
buffers, clear errors."""

import pytest
import torch

from wam.nn.normalizer import Normalizer


def _stats(action, proprio, tactile):
    return {
        "action": {
            "min": action.amin(dim=(0, 1)),
            "max": action.amax(dim=(0, 1)),
            "mean": action.mean(dim=(0, 1)),
            "std": action.std(dim=(0, 1), correction=0),
        },
        "proprio": {"min": proprio.amin(0), "max": proprio.amax(0)},
        "tactile": {"mean": tactile.mean(dim=(0, 2, 3)), "std": tactile.std(dim=(0, 2, 3))},
    }


@pytest.fixture
def data():
    g = torch.Generator().manual_seed(0)
    action = torch.randn(20, 16, 7, generator=g) * 0.01 + 0.3
    action[..., 6] = 0.04  # a constant gripper channel
    proprio = torch.randn(20, 10, generator=g) * 3.0
    tactile = torch.randn(20, 3, 10, 14, generator=g) * torch.tensor([5.0, 0.5, 0.2]).view(1, 3, 1, 1) + 2.0
    return action, proprio, tactile


def test_minmax_maps_data_to_unit_interval_and_round_trips(data):
    action, proprio, tactile = data
    norm = Normalizer(7, 10)
    norm.load_stats(_stats(action, proprio, tactile))
    a = norm.normalize_action(action)
    assert a[..., :6].amin() == pytest.approx(-1.0, abs=1e-5) and a[..., :6].amax() == pytest.approx(1.0, abs=1e-5)
    assert torch.allclose(a[..., 6], torch.zeros(()), atol=1e-6)  # constant dim: centred, not blown up
    assert torch.allclose(norm.unnormalize_action(a), action, atol=1e-6)
    q = norm.normalize_proprio(proprio)
    assert q.amin() >= -1 - 1e-5 and q.amax() <= 1 + 1e-5


def test_a_range_below_the_documented_floor_is_only_centred_and_a_tiny_std_is_floored():
    """The floor is 1e-4 of the unit: a half-range of 1.5e-4 (m) is still scaled, one of 0.5e-4
    only centred; a tactile std of 0.5e-4 N becomes 1e-4 N."""
    norm = Normalizer(2, 1, tactile_channels=1)
    norm.load_stats(
        {
            "action": {"min": [0.0, 0.0], "max": [3e-4, 1e-4]},
            "proprio": {"min": [0.0], "max": [1.0]},
            "tactile": {"mean": [0.0], "std": [0.5e-4]},
        }
    )
    assert torch.allclose(norm.action_scale, torch.tensor([1.5e-4, 1.0]))
    assert torch.allclose(norm.tactile_std, torch.tensor([1e-4]))


def test_the_tactile_std_is_floored_at_the_force_the_policy_is_built_with():
    """A policy passes obs.tactile_floor_n: stds below it (free-air jitter of mN) become it,
    larger ones are kept."""
    norm = Normalizer(1, 1, tactile_channels=3, tactile_floor=0.01)
    norm.load_stats(
        {
            "action": {"min": [0.0], "max": [1.0]},
            "proprio": {"min": [0.0], "max": [1.0]},
            "tactile": {"mean": [0.0, 0.0, 0.0], "std": [0.0004, 0.02, 0.0099]},
        }
    )
    assert torch.allclose(norm.tactile_std, torch.tensor([0.01, 0.02, 0.01]))


def test_policies_standardise_touch_with_the_configured_floor():
    import wam

    for name in ("agile_wam", "dp"):
        config = wam.load_config("cpu_small", [f"policy.name={name}", "obs.tactile_floor_n=0.003"])
        assert wam.make_policy(config).normalizer.tactile_floor == 0.003


def test_tactile_is_standardised_per_channel(data):
    action, proprio, tactile = data
    norm = Normalizer(7, 10)
    norm.load_stats(_stats(action, proprio, tactile))
    t = norm.normalize_tactile(tactile)
    assert torch.allclose(t.mean(dim=(0, 2, 3)), torch.zeros(3), atol=1e-4)
    assert torch.allclose(t.std(dim=(0, 2, 3)), torch.ones(3), atol=1e-4)


def test_stats_are_buffers_in_the_state_dict(data):
    norm = Normalizer(7, 10)
    assert not bool(norm.fitted)
    norm.load_stats(_stats(*data))
    other = Normalizer(7, 10)
    other.load_state_dict(norm.state_dict())
    assert bool(other.fitted)
    assert torch.equal(other.action_scale, norm.action_scale)


def test_bad_stats_name_the_key(data):
    stats = _stats(*data)
    norm = Normalizer(7, 10)
    with pytest.raises(ValueError, match="'tactile'"):
        norm.load_stats({k: v for k, v in stats.items() if k != "tactile"})
    stats["proprio"]["min"] = torch.zeros(9)
    with pytest.raises(ValueError, match=r"proprio\.min.*expected \(10,\)"):
        norm.load_stats(stats)


def test_mean_std_standardises_actions_and_only_centres_a_constant_dimension(data):
    action, proprio, tactile = data
    norm = Normalizer(7, 10, action_normalization="mean_std")
    norm.load_stats(_stats(action, proprio, tactile))
    a = norm.normalize_action(action)
    assert torch.allclose(a[..., :6].mean(dim=(0, 1)), torch.zeros(6), atol=1e-4)
    assert torch.allclose(a[..., :6].std(dim=(0, 1), correction=0), torch.ones(6), atol=1e-4)
    assert torch.allclose(a[..., 6], torch.zeros(()), atol=1e-6)
    assert torch.allclose(norm.unnormalize_action(a), action, atol=1e-6)
    minmax = Normalizer(7, 10)
    minmax.load_stats(_stats(action, proprio, tactile))
    assert torch.equal(norm.proprio_scale, minmax.proprio_scale)  # proprio stays min-max


def test_mean_std_needs_the_action_mean_and_names_what_is_missing(data):
    stats = _stats(*data)
    del stats["action"]["mean"]
    Normalizer(7, 10).load_stats(stats)  # min-max reads only min and max
    with pytest.raises(ValueError, match=r"'action' lacks \['mean'\]"):
        Normalizer(7, 10, action_normalization="mean_std").load_stats(stats)
    with pytest.raises(ValueError, match="min_max.*mean_std.*'z'"):
        Normalizer(7, 10, action_normalization="z")


def test_policies_normalise_actions_as_configured():
    import wam

    for name, more in (("agile_wam", []), ("dp", ["diffusion.clip_sample=false"])):
        config = wam.load_config("cpu_small", [f"policy.name={name}", "action.normalization=mean_std", *more])
        assert wam.make_policy(config).normalizer.action_normalization == "mean_std"
