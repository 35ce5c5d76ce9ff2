"""Velocity net: shapes, time embedding, dependence on tau once the adaLN layers are trained."""

import math

import pytest
import torch

from wam.nn.flow import euler_integrate
from wam.nn.velocity import VelocityNet, sinusoidal_embedding


def test_sinusoidal_embedding_shape_and_distinct_times():
    emb = sinusoidal_embedding(torch.tensor([0.0, 0.5, 1.0]), 33)
    assert emb.shape == (3, 33)
    assert not torch.allclose(emb[0], emb[1]) and not torch.allclose(emb[1], emb[2])


def test_tau_is_embedded_as_dits_timestep_one_thousand_times_tau():
    """DiT's scaling: the flow time tau in [0, 1] enters the time MLP as the sinusoidal
    embedding of the diffusion timestep 1000 * tau."""
    torch.manual_seed(0)
    net = VelocityNet(latent_dim=8, width=16, hidden=32, blocks=1)
    for block in net.blocks:
        torch.nn.init.normal_(block.modulation.weight)  # zero-initialised: make the conditioning visible
    tau = torch.tensor([0.0, 0.25, 1.0])
    emb = torch.nn.functional.silu(net.time(sinusoidal_embedding(1000 * tau, 16)))
    assert torch.allclose(net.time_conditioning(tau)[0], net.blocks[0].modulation(emb), atol=1e-6)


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
    one = z0[:1].detach()  # closed-loop control integrates one observation at a time
    assert torch.allclose(euler_integrate(grid, one, 6), euler_integrate(net, one, 6), atol=1e-5)


def test_the_sinusoidal_embedding_is_the_dit_one():
    positions = torch.tensor([0.0, 3.0, 250.0])
    emb = sinusoidal_embedding(positions, 9)  # odd: the last column is padding
    half = 4
    freqs = torch.tensor([math.exp(-math.log(10_000.0) * i / half) for i in range(half)])
    angles = positions[:, None] * freqs[None]
    expected = torch.cat([torch.cos(angles), torch.sin(angles), torch.zeros(3, 1)], dim=-1)
    assert torch.allclose(emb, expected, atol=1e-5)


def randomised(net: VelocityNet) -> VelocityNet:
    torch.manual_seed(0)
    for p in net.parameters():  # leave the zero-initialised adaLN start
        torch.nn.init.normal_(p, std=0.3)
    return net


def test_a_block_is_the_adaln_residual_of_its_docstring():
    block = randomised(VelocityNet(latent_dim=6, width=8, hidden=16, blocks=1)).blocks[0]
    x, modulation = torch.randn(3, 8), torch.randn(3, 24)
    shift, scale, gate = modulation[:, :8], modulation[:, 8:16], modulation[:, 16:]
    normed = torch.nn.functional.layer_norm(x, (8,))
    assert torch.allclose(block(x, modulation), x + gate * block.mlp(normed * (1 + scale) + shift), atol=1e-5)


def test_the_net_is_linear_in_then_blocks_then_a_modulated_norm_and_linear_out():
    net = randomised(VelocityNet(latent_dim=6, width=8, hidden=16, blocks=2))
    z, tau = torch.randn(3, 6), torch.rand(3)
    mods = net.time_conditioning(tau)
    x = net.inp(z)
    for block, modulation in zip(net.blocks, mods):
        x = block(x, modulation)
    shift, scale = mods[-1][:, :8], mods[-1][:, 8:]
    expected = net.out(torch.nn.functional.layer_norm(x, (8,)) * (1 + scale) + shift)
    assert torch.allclose(net(z, tau), expected, atol=1e-5)
    assert not [n for n in dict(net.named_parameters()) if "norm" in n], "adaLN norms have no parameters of their own"


def test_at_initialisation_the_velocity_does_not_depend_on_tau():
    net = VelocityNet(latent_dim=6, width=8, hidden=16, blocks=2)
    z = torch.randn(3, 6)
    assert torch.allclose(net(z, torch.zeros(3)), net(z, torch.ones(3)))
    # every modulation starts at zero: identity blocks and an unmodulated head
    assert torch.allclose(net(z, torch.rand(3)), net.out(torch.nn.functional.layer_norm(net.inp(z), (8,))), atol=1e-6)
