"""Fusion: one linear projection; the threaded (parallel) encoder path equals the sequential one."""

import torch

from wam.nn.encoders import SmallTactileCNN, VisualEncoder
from wam.nn.fusion import ObservationEncoder


def _inputs():
    g = torch.Generator().manual_seed(0)
    return (
        torch.rand(2, 3, 32, 32, generator=g),
        torch.randn(2, 3, 10, 14, generator=g),
        torch.randn(2, 10, generator=g),
    )


def test_fusion_is_one_linear_layer_to_the_latent_dim():
    enc = ObservationEncoder(VisualEncoder(), SmallTactileCNN(), proprio_dim=10, latent_dim=40).eval()
    assert isinstance(enc.fusion, torch.nn.Linear) and enc.fusion.in_features == 512 + 128 + 10
    assert enc(*_inputs()).shape == (2, 40)


def test_parallel_encoders_match_sequential_and_pass_gradients():
    enc = ObservationEncoder(VisualEncoder(), SmallTactileCNN(), proprio_dim=10, latent_dim=40).eval()
    image, tactile, proprio = _inputs()
    sequential = enc(image, tactile, proprio)
    enc.parallel = True
    parallel = enc(image, tactile, proprio)
    assert torch.allclose(parallel, sequential, atol=1e-6)
    parallel.sum().backward()
    assert enc.tactile.net[0].weight.grad is not None and enc.tactile.net[0].weight.grad.abs().sum() > 0


def test_without_tactile_encoder_the_force_field_is_ignored():
    enc = ObservationEncoder(VisualEncoder(), None, proprio_dim=10, latent_dim=40).eval()
    image, tactile, proprio = _inputs()
    assert torch.equal(enc(image, tactile, proprio), enc(image, None, proprio))
