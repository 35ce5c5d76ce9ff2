"""Agile-WAM's future targets (wam/policies/flow/model.py): L_vis and L_tac compare the
prediction with the FUTURE frame of the window (future_image, future_tactile), not the
current observation."""

from __future__ import annotations

import pytest
import torch

from tests.policies.conftest import make_batch, stats_for, tiny_config
from wam.policies import make_policy


def _terms(policy, batch):
    torch.manual_seed(1)  # L_FM draws tau; the other terms are deterministic
    return policy.compute_loss(batch)[1]


@pytest.mark.parametrize(
    "seg, future, current", [("vis", "future_image", "image"), ("tac", "future_tactile", "tactile")]
)
def test_only_the_future_frame_moves_the_world_model_loss(seg, future, current):
    """Same observations, two different future frames: the segment's loss changes and the
    action terms do not. Same future frame, a different current observation: the target
    latents stay the same (they encode the future, whatever is seen now)."""
    torch.set_num_threads(1)  # the machine is shared
    torch.manual_seed(0)
    config = tiny_config("agile_wam")
    policy = make_policy(config)
    batch = make_batch(config)
    policy.set_normalizer(stats_for(batch))
    still = {**batch, future: batch[current].clone()}  # the world does not move
    moved = {**batch, future: batch[current].roll(1, dims=0)}  # each window sees another frame
    a, b = _terms(policy, still), _terms(policy, moved)
    assert not torch.isclose(a[seg], b[seg], rtol=1e-3), (a[seg], b[seg])
    for name in ("ae", "act"):
        assert torch.equal(a[name], b[name]), name

    policy.eval()  # target normalisation from running statistics: a pure function of the frame
    looks_elsewhere = {**batch, current: batch[current].flip(0)}
    assert torch.allclose(policy.future_target(seg, batch), policy.future_target(seg, looks_elsewhere))
    assert not torch.allclose(policy.future_target(seg, batch), policy.future_target(seg, moved))
