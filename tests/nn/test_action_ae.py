"""Action autoencoder: (B, H, A) -> (B, d_a) -> (B, H, A)."""

import pytest
import torch

from wam.nn.action_ae import ActionAutoencoder, ActionDecoder

# VITA's published encoder (16 steps -> 8 -> 4 -> 2) and a four-layer decoder
VITA_LAYOUT = {"encoder_layers": 3, "kernel": 5, "stride": 2, "decoder_layers": 4}


def test_shapes_round_trip():
    ae = ActionAutoencoder(16, 7, 24, 32, **VITA_LAYOUT)
    a = torch.randn(3, 16, 7)
    assert ae.encode(a).shape == (3, 24)
    assert ae(a).shape == (3, 16, 7)


def test_wrong_chunk_shape_is_rejected():
    ae = ActionAutoencoder(16, 7, 24, 32, **VITA_LAYOUT)
    with pytest.raises(AssertionError, match=r"\(B, 16, 7\)"):
        ae.encode(torch.randn(3, 8, 7))


def test_the_decoder_is_an_mlp_of_its_layers_with_gelu_between():
    decoder = ActionDecoder(horizon=4, action_dim=3, latent_dim=5, hidden=16, layers=3)
    kinds = [type(m).__name__ for m in decoder.net]
    assert kinds == ["Linear", "GELU", "Linear", "GELU", "Linear"]
    assert [m.out_features for m in decoder.net if isinstance(m, torch.nn.Linear)] == [16, 16, 12]
    assert decoder(torch.randn(2, 5)).shape == (2, 4, 3)
