"""Agile-WAM / VITA / VITA-VT: loss bookkeeping, skipped terms, gradients through the unroll,
deterministic inference with a counted number of velocity calls, tactile (in)sensitivity,
overfitting a tiny batch."""

import pytest
import torch

from tests.policies.conftest import CallCounter, built_policy, observation, tiny_config
from wam.config import ConfigError
from wam.policies import make_policy

NAMES = ("fm", "ae", "act", "vis", "tac")


def _policy(name="agile_wam", *overrides):
    return built_policy(name, *overrides)


def _obs(batch):
    return observation(batch)


@pytest.mark.parametrize("zeroed", NAMES)
def test_total_is_the_weighted_sum_and_a_zero_weight_zeroes_its_term(zeroed):
    policy, batch = _policy("agile_wam", "loss.fm=1.5", "loss.vis=0.7", f"loss.{zeroed}=0")
    total, terms = policy.compute_loss(batch)
    assert terms[zeroed].item() == 0.0 and not terms[zeroed].requires_grad
    assert all(terms[n].item() > 0 for n in NAMES if n != zeroed)
    assert torch.allclose(total, sum(policy.weights[n] * terms[n] for n in NAMES))


def test_zero_vis_weight_with_zero_targets_never_runs_the_vis_target_encoder():
    policy, batch = _policy("agile_wam", "loss.vis=0", "model.unsupervised_future=zeros")
    vis, tac = CallCounter(policy.targets["vis"]), CallCounter(policy.targets["tac"])
    total, _ = policy.compute_loss(batch)
    total.backward()
    assert vis.calls == 0 and tac.calls == 1
    assert all(p.grad is None for p in policy.targets.parameters())
    assert "vis" in policy.segments  # the segment stays in z1: enlarged latent


def test_unsupervised_future_mode_still_encodes_the_future_for_fm():
    policy, batch = _policy("agile_wam", "loss.vis=0", "model.unsupervised_future=future")
    vis = CallCounter(policy.targets["vis"])
    policy.compute_loss(batch)
    assert vis.calls == 1


def test_without_act_vis_tac_the_unroll_is_skipped():
    policy, batch = _policy("agile_wam", "loss.act=0", "loss.vis=0", "loss.tac=0")
    velocity = CallCounter(policy.velocity)
    decoder = CallCounter(policy.action_ae.decoder)
    policy.compute_loss(batch)
    assert velocity.calls == 1 and decoder.calls == 1  # FM once, AE reconstruction once


def test_act_gradient_reaches_the_velocity_net_through_every_euler_step():
    policy, batch = _policy("agile_wam", "loss.fm=0", "loss.ae=0", "loss.vis=0", "loss.tac=0")
    grads = []

    def watch_output(module, args, out):
        out.register_hook(lambda g: grads.append(g.abs().sum()))

    hook = policy.velocity.register_forward_hook(watch_output)
    total, terms = policy.compute_loss(batch)
    total.backward()
    hook.remove()
    assert len(grads) == policy.config.model.flow_steps == 6
    assert all(g > 0 for g in grads)
    assert policy.velocity.inp.weight.grad.abs().sum() > 0
    assert policy.obs_encoder.fusion.weight.grad.abs().sum() > 0  # and on into z0


def test_fm_target_action_latent_is_detached_by_default():
    policy, batch = _policy("agile_wam", "loss.ae=0", "loss.act=0", "loss.vis=0", "loss.tac=0")
    policy.compute_loss(batch)[0].backward()
    assert all(p.grad is None for p in policy.action_ae.encoder.parameters())
    policy, batch = _policy(
        "agile_wam", "loss.ae=0", "loss.act=0", "loss.vis=0", "loss.tac=0", "model.detach_action_target=false"
    )
    policy.compute_loss(batch)[0].backward()
    assert policy.action_ae.encoder.out.weight.grad.abs().sum() > 0


@pytest.mark.parametrize("steps", [6, 3])
def test_inference_is_deterministic_and_calls_the_velocity_net_flow_steps_times(steps):
    policy, batch = _policy("agile_wam", f"model.flow_steps={steps}")
    policy.eval()
    counter = CallCounter(policy.velocity)
    first = policy.predict_action_chunk(_obs(batch))
    assert counter.calls == steps
    assert first.shape == (4, 16, 7)
    assert torch.equal(first, policy.predict_action_chunk(_obs(batch)))


@pytest.mark.parametrize("name, sensitive", [("vita", False), ("vita_vt", True), ("agile_wam", True)])
def test_tactile_input_matters_only_with_obs_tactile(name, sensitive):
    policy, batch = _policy(name, "model.tactile_encoder=resnet18")
    policy.eval()
    assert (policy.obs_encoder.tactile is not None) == sensitive
    obs = _obs(batch)
    pressed = dict(obs, tactile=obs["tactile"] + 5.0 * torch.randn_like(obs["tactile"]))
    changed = not torch.allclose(policy.predict_action_chunk(obs), policy.predict_action_chunk(pressed))
    assert changed == sensitive
    if not sensitive:
        del obs["tactile"]
        policy.predict_action_chunk(obs)  # no tactile key needed


def test_minibatch_ot_pairing_runs():
    policy, batch = _policy("agile_wam", "model.pairing=minibatch_ot")
    total, terms = policy.compute_loss(batch)
    assert torch.isfinite(total) and terms["fm"] > 0


@pytest.mark.parametrize(
    "overrides, match",
    [
        (("predict.vis=false",), "loss.vis"),
        (("horizon.obs=2",), "horizon.obs"),
        (("obs.tactile=false", "predict.tac=true"), "predict.tac"),
        (tuple(f"loss.{n}=0" for n in NAMES), "every loss weight is 0"),
    ],
)
def test_inconsistent_configs_are_rejected(overrides, match):
    with pytest.raises(ConfigError, match=match):
        make_policy(tiny_config("agile_wam", *overrides))


def test_overfits_a_tiny_fixed_batch():
    torch.set_num_threads(1)
    policy, batch = _policy(
        "agile_wam", "obs.image_size=16", "model.target_ema_decay=0.9", "model.visual_encoder=resnet18"
    )
    optimiser = torch.optim.Adam(policy.parameters(), lr=1e-3, fused=True)
    physical_error = lambda: (policy.predict_action_chunk(_obs(batch)) - batch["action"]).abs().mean().item()
    first_loss, first_error = policy.compute_loss(batch)[0].item(), physical_error()
    for _ in range(100):
        total, _ = policy.compute_loss(batch)
        optimiser.zero_grad()
        total.backward()
        optimiser.step()
        policy.on_train_step_end()
    assert total.item() < first_loss / 10
    assert physical_error() < first_error / 3
    future_vis = policy.future_target("vis", batch)
    assert future_vis.std(dim=0).mean() > 0.05  # targets still tell the samples apart
