"""Action autoencoder: (B, H, A) -> (B, d_a) -> (B, H, A)."""

import pytest
import torch

from wam.nn.action_ae import ActionAutoencoder


def test_shapes_round_trip():
    ae = ActionAutoencoder(horizon=16, action_dim=7, latent_dim=24, hidden=32)
    a = torch.randn(3, 16, 7)
    assert ae.encode(a).shape == (3, 24)
    assert ae(a).shape == (3, 16, 7)


def test_wrong_chunk_shape_is_rejected():
    ae = ActionAutoencoder(horizon=16, action_dim=7, latent_dim=24, hidden=32)
    with pytest.raises(AssertionError, match=r"\(B, 16, 7\)"):
        ae.encode(torch.randn(3, 8, 7))
