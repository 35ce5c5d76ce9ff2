"""Flow matching: tau=0 is z0, tau=1 is z1; Euler step count; FM loss; minibatch OT pairing."""

import itertools

import pytest
import torch

from wam.nn.flow import (
    euler_integrate,
    euler_times,
    fm_loss,
    interpolate,
    minibatch_ot_permutation,
    target_velocity,
)


@pytest.fixture
def pair():
    g = torch.Generator().manual_seed(0)
    return torch.randn(5, 12, generator=g), torch.randn(5, 12, generator=g)


def test_time_convention(pair):
    z0, z1 = pair
    assert torch.equal(interpolate(z0, z1, torch.zeros(5)), z0)
    assert torch.allclose(interpolate(z0, z1, torch.ones(5)), z1)
    mid = interpolate(z0, z1, torch.full((5,), 0.25))
    assert torch.allclose(mid, 0.75 * z0 + 0.25 * z1)


def test_euler_with_the_true_velocity_reaches_z1_in_counted_steps(pair):
    z0, z1 = pair
    seen = []

    def velocity(z, tau):
        seen.append(float(tau[0]))
        return target_velocity(z0, z1)

    out = euler_integrate(velocity, z0, steps=6)
    assert torch.allclose(out, z1, atol=1e-5)
    assert seen == pytest.approx([k / 6 for k in range(6)])


def test_euler_rejects_zero_steps(pair):
    with pytest.raises(ValueError, match="steps"):
        euler_integrate(lambda z, t: z, pair[0], steps=0)


def test_fm_loss_is_zero_for_the_true_velocity_and_positive_otherwise(pair):
    z0, z1 = pair
    tau = torch.rand(5)
    assert fm_loss(lambda z, t: z1 - z0, z0, z1, tau).item() == pytest.approx(0.0, abs=1e-10)
    assert fm_loss(lambda z, t: torch.zeros_like(z), z0, z1, tau).item() == pytest.approx(
        ((z1 - z0) ** 2).mean().item()
    )


def test_minibatch_ot_recovers_a_shuffled_pairing():
    z0 = torch.randn(16, 8) * 10
    perm = torch.randperm(16)
    z1 = z0[perm] + 0.01 * torch.randn(16, 8)
    cols = minibatch_ot_permutation(z0, z1)
    assert torch.allclose(z1[cols], z0, atol=0.1)


def test_minibatch_ot_minimises_the_total_squared_distance():
    """Against every pairing of 6 points: the smallest sum of squared distances (on these draws
    the sum of distances picks another pairing 12 times, the sum of their cubes 4 times)."""
    g = torch.Generator().manual_seed(0)
    for _ in range(20):
        z0, z1 = torch.randn(6, 2, generator=g), torch.randn(6, 2, generator=g)
        cost = torch.cdist(z0, z1).pow(2)
        best = min(itertools.permutations(range(6)), key=lambda p: float(cost[range(6), list(p)].sum()))
        assert minibatch_ot_permutation(z0, z1).tolist() == list(best)


def test_one_euler_step_is_allowed_and_zero_is_not():
    assert euler_times(1) == [0.0] and euler_times(4) == [0.0, 0.25, 0.5, 0.75]
    with pytest.raises(ValueError, match="flow steps must be >= 1, got 0"):
        euler_times(0)
