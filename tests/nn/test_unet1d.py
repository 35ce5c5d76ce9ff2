"""The diffusion families' 1-D U-Net (wam/nn/unet1d.py): FiLM residual blocks and the
conditioning on the diffusion step and the observation."""

from __future__ import annotations

import torch

from wam.nn.unet1d import ConditionalUnet1D, FiLMResBlock


def test_a_film_block_scales_and_shifts_its_first_features_then_adds_the_residual():
    torch.manual_seed(0)
    for c_in, c_out in ((8, 8), (4, 8)):
        block = FiLMResBlock(c_in, c_out, cond_dim=5, kernel=3, groups=4)
        x, cond = torch.randn(2, c_in, 6), torch.randn(2, 5)
        film = block.film(cond)
        scale, bias = film[:, :c_out, None], film[:, c_out:, None]
        expected = block.second(scale * block.first(x) + bias) + block.residual(x)
        assert torch.allclose(block(x, cond), expected, atol=1e-5)
        if c_in == c_out:
            assert isinstance(block.residual, torch.nn.Identity)


def test_each_level_but_the_last_halves_the_chunk_with_diffusion_policys_strided_convolution():
    """Downsampling as Diffusion Policy's: Conv1d(width, width, kernel 3, stride 2, padding 1)
    after each encoder level but the last."""
    net = ConditionalUnet1D(action_dim=3, cond_dim=5, down_dims=(8, 16, 32), kernel=5, groups=8, step_embed_dim=16)
    downsampling = [level[2] for level in net.down]
    assert isinstance(downsampling[-1], torch.nn.Identity)
    for conv, width in zip(downsampling[:-1], (8, 16)):
        assert isinstance(conv, torch.nn.Conv1d)
        assert (conv.in_channels, conv.out_channels, conv.kernel_size, conv.stride, conv.padding) == (
            width,
            width,
            (3,),
            (2,),
            (1,),
        )


def test_the_unet_maps_a_chunk_to_a_chunk_and_listens_to_step_and_observation():
    torch.manual_seed(0)
    # three levels: 8 -> 4 -> 2 -> 4 -> 8
    net = ConditionalUnet1D(action_dim=3, cond_dim=5, down_dims=(8, 16, 32), kernel=5, groups=8, step_embed_dim=16)
    x, cond = torch.randn(2, 8, 3), torch.randn(2, 5)
    out = net(x, torch.tensor([10, 10]), cond)
    assert out.shape == (2, 8, 3)
    assert torch.allclose(net(x, torch.tensor(10), cond), out, atol=1e-6)  # a scalar step is every sample's
    assert not torch.allclose(net(x, torch.tensor([90, 90]), cond), out, atol=1e-4)
    assert not torch.allclose(net(x, torch.tensor([10, 10]), torch.randn(2, 5)), out, atol=1e-4)
