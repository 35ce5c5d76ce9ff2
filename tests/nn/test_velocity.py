"""Velocity net: shapes, time embedding, dependence on tau once the adaLN layers are trained."""

import pytest
import torch

from wam.nn.flow import euler_integrate
from wam.nn.velocity import VelocityNet, sinusoidal_embedding


def test_sinusoidal_embedding_shape_and_distinct_times():
    emb = sinusoidal_embedding(torch.tensor([0.0, 0.5, 1.0]), 33)
    assert emb.shape == (3, 33)
    assert not torch.allclose(emb[0], emb[1]) and not torch.allclose(emb[1], emb[2])


def test_velocity_shape_and_time_dependence():
    net = VelocityNet(latent_dim=20, width=32, hidden=64, blocks=2)
    z = torch.randn(4, 20)
    assert net(z, torch.rand(4)).shape == (4, 20)
    for p in net.parameters():  # leave the zero-initialised adaLN start
        torch.nn.init.normal_(p, std=0.1)
    assert not torch.allclose(net(z, torch.zeros(4)), net(z, torch.ones(4)))


def test_blocks_start_as_identity():
    net = VelocityNet(latent_dim=20, width=32, hidden=64, blocks=3)
    x = torch.randn(4, 32)
    modulation = net.time_conditioning(torch.rand(4))[0]
    assert torch.equal(net.blocks[0](x, modulation), x)


def test_grid_velocity_is_the_same_function_with_one_conditioning_pass():
    net = VelocityNet(latent_dim=20, width=32, hidden=64, blocks=2)
    for p in net.parameters():
        torch.nn.init.normal_(p, std=0.1)
    z0 = torch.randn(3, 20, requires_grad=True)
    grid = net.on_grid(6)
    assert torch.allclose(euler_integrate(grid, z0, 6), euler_integrate(net, z0, 6), atol=1e-5)
    euler_integrate(grid, z0, 6).sum().backward()
    assert net.time[0].weight.grad.abs().sum() > 0 and z0.grad.abs().sum() > 0
    with pytest.raises(AssertionError, match="not on the Euler grid"):
        grid(z0, torch.full((3,), 0.5 / 6))
