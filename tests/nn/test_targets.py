"""Future targets: no gradients, normalised, EMA moves towards the online encoder."""

import torch

from wam.nn.encoders import SmallTactileCNN, TactileResNet18
from wam.nn.targets import FutureTargetEncoder


def test_targets_carry_no_gradient_and_are_normalised():
    online = SmallTactileCNN()
    for mode in ("ema", "stop_grad"):
        layer = FutureTargetEncoder(online, 16, mode, decay=0.9, norm="layer")
        z = layer(torch.randn(4, 3, 10, 14), online)
        assert z.shape == (4, 16) and not z.requires_grad
        assert torch.allclose(z.mean(-1), torch.zeros(4), atol=1e-5)  # per sample, over channels
        batch = FutureTargetEncoder(online, 16, mode, decay=0.9).train()
        x = torch.randn(8, 3, 10, 14)
        z = batch(x, online)
        assert torch.allclose(z.mean(0), torch.zeros(16), atol=1e-5)  # per channel, over samples
        variance = batch.projection(online(x)).var(0, unbiased=False)  # unit std up to batch norm's eps
        assert torch.allclose(z.std(0, unbiased=False), (variance / (variance + batch.norm.eps)).sqrt(), atol=1e-4)
        assert all(not p.requires_grad for p in list(layer.parameters()) + list(batch.parameters()))


def test_batch_norm_targets_keep_running_statistics_for_eval_and_single_samples():
    online = SmallTactileCNN()
    target = FutureTargetEncoder(online, 16, "ema", decay=0.9).train()
    x = torch.randn(16, 3, 10, 14) * 3 + 1
    for _ in range(600):  # momentum 0.01: the running mean has covered 1 - 0.99**600 = 99.8 % of the way
        target(x, online)
    target.eval()
    assert torch.allclose(target(x, online).mean(0), torch.zeros(16), atol=0.1)
    assert torch.allclose(target(x[:1], online), target(x, online)[:1], atol=1e-5)
    target.train()
    assert target(x[:1], online).shape == (1, 16)  # no batch statistics of one sample: running ones


def test_a_training_batch_of_two_is_normalised_by_its_own_statistics():
    online = SmallTactileCNN()
    target = FutureTargetEncoder(online, 16, "stop_grad", decay=0.9).train()
    z = target(torch.randn(2, 3, 10, 14) * 3 + 1, online)
    assert torch.allclose(z.mean(0), torch.zeros(16), atol=1e-4)  # batch statistics, not the running ones
    assert torch.equal(torch.sign(z[0]), -torch.sign(z[1]))  # two samples: one below, one above


class _Features(torch.nn.Module):
    """An 'encoder' whose features are its input (B, 32)."""

    out_dim = 32

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x


def test_batch_norm_running_statistics_move_one_percent_per_training_batch():
    """Momentum 0.01: after one training batch from the initial (0, 1) the running mean is 1% of
    the batch's mean and the running variance 99% of 1 plus 1% of the batch's (unbiased)."""
    online = _Features()
    target = FutureTargetEncoder(online, 16, "stop_grad", decay=0.9).train()
    x = torch.randn(8, 32) * 3 + 1
    features = target.projection(x)
    target(x, online)
    assert torch.allclose(target.norm.running_mean, 0.01 * features.mean(0), atol=1e-6)
    assert torch.allclose(target.norm.running_var, 0.99 + 0.01 * features.var(0), atol=1e-5)


def test_layer_normalised_targets_are_a_fixed_linear_projection_invariant_to_the_features_scale():
    online = _Features()
    target = FutureTargetEncoder(online, 16, "stop_grad", decay=0.9, norm="layer")
    x = torch.randn(4, 32)
    assert torch.allclose(target(5 * x, online), target(x, online), atol=1e-3)  # no bias in the projection


def test_ema_update_moves_towards_online_and_stop_grad_tracks_it():
    online = SmallTactileCNN()
    ema = FutureTargetEncoder(online, 16, "ema", decay=0.5)
    with torch.no_grad():
        for p in online.parameters():
            p.add_(1.0)
    before = ema.ema.net[0].weight.clone()
    ema.update(online)
    assert torch.allclose(ema.ema.net[0].weight, 0.5 * before + 0.5 * online.net[0].weight)
    ema.train()
    assert not ema.ema.training  # the EMA copy stays in eval mode
    x = torch.randn(2, 3, 10, 14)
    stop = FutureTargetEncoder(online, 16, "stop_grad", decay=0.5)
    stop.projection.weight.copy_(ema.projection.weight)
    assert not torch.allclose(stop(x, online), ema(x, online))  # ema lags, stop_grad is current


def test_an_ema_update_copies_the_online_encoders_batch_norm_statistics():
    online = TactileResNet18()
    target = FutureTargetEncoder(online, 16, "ema", decay=0.9)
    with torch.no_grad():
        online.backbone.bn1.running_mean.fill_(0.7)
    target.update(online)
    assert torch.equal(target.ema.backbone.bn1.running_mean, online.backbone.bn1.running_mean)
